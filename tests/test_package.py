"""Packaging: models and scenes resolve through lapservo.resources; the wheel ships them.

The top-level ``models/`` and ``scenes/`` of the checkout are the packaged data
(``lapservo.models``, ``lapservo.scenes``; package-dir in pyproject.toml, package list in setup.py).
"""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from lapservo.config import load_scene_config
from lapservo.resources import model_path, packaged_scenes, scene_path

ROOT = Path(__file__).resolve().parents[1]
CHECKOUT_MODELS = sorted(
    p.relative_to(ROOT / "models").as_posix()
    for p in (ROOT / "models").rglob("*")
    if p.is_file() and p.suffix in (".xml", ".obj", ".stl", ".png")
)
CHECKOUT_SCENES = sorted(p.stem for p in (ROOT / "scenes").glob("*.toml"))


def test_checkout_has_the_expected_data():
    for f in (
        "arena.xml",
        "liver_flex.xml",
        "arm/laparoscope.xml",
        "assets/liver_coarse.obj",
        "assets/liver_texture.png",
    ):
        assert f in CHECKOUT_MODELS
    assert "combined" in CHECKOUT_SCENES


@pytest.mark.parametrize("rel", CHECKOUT_MODELS)
def test_model_files_resolve_to_the_checkout_files(rel):
    p = model_path(*rel.split("/"))
    assert p.is_file()
    assert p.read_bytes() == (ROOT / "models" / rel).read_bytes()


def test_model_path_root_and_missing_file():
    assert (model_path() / "arena.xml").is_file()
    with pytest.raises(FileNotFoundError, match="no packaged model file 'arm/nope.xml'"):
        model_path("arm", "nope.xml")


def test_every_packaged_scene_loads():
    assert packaged_scenes() == CHECKOUT_SCENES
    for name in packaged_scenes():
        p = scene_path(name)
        assert p.is_file() and p.name == f"{name}.toml"
        assert scene_path(f"{name}.toml") == p
        assert (ROOT / "scenes" / p.name).read_bytes() == p.read_bytes()
        load_scene_config(p)


def test_existing_file_is_returned_as_given(tmp_path, monkeypatch):
    f = tmp_path / "combined.toml"  # same name as a packaged scene: the file wins
    f.write_text('name = "mine"\n')
    assert scene_path(f) == f
    assert scene_path(str(f)) == f
    monkeypatch.chdir(tmp_path)
    assert scene_path("combined.toml") == Path("combined.toml")


def test_unknown_scene_lists_the_packaged_ones(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    listing = ", ".join(CHECKOUT_SCENES)
    with pytest.raises(
        FileNotFoundError, match=f"no packaged scene 'nope'; packaged scenes: {listing}$"
    ):
        scene_path("nope")
    with pytest.raises(FileNotFoundError, match="no packaged scene 'nope'"):
        scene_path("nope.toml")
    # A path with a folder part that does not exist is not replaced by a packaged scene.
    with pytest.raises(
        FileNotFoundError,
        match=f"no scene file 'scenes/combined.toml'; packaged scenes: {listing}$",
    ):
        scene_path("scenes/combined.toml")


def test_resources_resolve_from_another_directory(tmp_path):
    """The install (editable or not) finds the data without the checkout as working directory."""
    code = (
        "from lapservo.resources import model_path, scene_path; "
        "print(model_path('arena.xml')); print(scene_path('combined'))"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    arena, combined = (Path(s) for s in r.stdout.split())
    assert arena.is_file() and combined.is_file() and combined.name == "combined.toml"


def test_wheel_ships_models_textures_and_scenes(tmp_path):
    """Build the wheel from a clean copy of the tree (a stale build/ cannot leak in), offline."""
    import setuptools

    if int(setuptools.__version__.split(".")[0]) < 77:
        pytest.fail(
            f"setuptools {setuptools.__version__} < 77 (SPDX license): "
            "pip install -c constraints.txt -e '.[dev]'"
        )
    tree = tmp_path / "tree"
    tree.mkdir()
    for f in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy2(ROOT / f, tree / f)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for d in ("src", "models", "scenes"):
        shutil.copytree(ROOT / d, tree / d, ignore=ignore)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-q",
            str(tree),
            "-w",
            str(tmp_path / "dist"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    (whl,) = (tmp_path / "dist").glob("lapservo-*.whl")
    with zipfile.ZipFile(whl) as z:
        names = set(z.namelist())
        meta = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
        top = z.read(next(n for n in names if n.endswith(".dist-info/top_level.txt"))).decode()
    for rel in CHECKOUT_MODELS:
        assert f"lapservo/models/{rel}" in names
    for name in CHECKOUT_SCENES:
        assert f"lapservo/scenes/{name}.toml" in names
    assert {
        "lapservo/models/__init__.py",
        "lapservo/scenes/__init__.py",
        "lapservo/resources.py",
        "lapservo/py.typed",
    } <= names
    # Every module of src/lapservo, namespace subpackages included, and nothing else on top.
    src_modules = {
        p.relative_to(ROOT / "src").as_posix()
        for p in (ROOT / "src" / "lapservo").rglob("*.py")
        if "__pycache__" not in p.parts
    }
    assert src_modules - names == set()
    assert {n.split("/")[0] for n in names} == {
        "lapservo",
        whl.name.split("-py3")[0] + ".dist-info",
    }
    assert top.split() == ["lapservo"]
    assert "License-Expression: MIT" in meta
