"""The files tests/conftest.py hands out first under --dist loadfile exist (a renamed file
would silently fall back to the collection order)."""

from pathlib import Path

from tests.conftest import LONGEST_FILES_FIRST

ROOT = Path(__file__).resolve().parents[1]


def test_the_longest_files_listed_first_exist():
    missing = [p for p in LONGEST_FILES_FIRST if not (ROOT / p).is_file()]
    assert not missing, f"tests/conftest.py LONGEST_FILES_FIRST lists missing files: {missing}"
    assert len(set(LONGEST_FILES_FIRST)) == len(LONGEST_FILES_FIRST)
