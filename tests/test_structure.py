"""The import direction stays pure math -> scene -> loop -> CLI, and the rooms stay small."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "lapservo"

#: Pure-numpy math: no MuJoCo, no Rerun, nothing of the scene, loop or CLI.
MATH = ["camera.py", "geometry.py", "features", "control", "trajectory.py", "trocar.py",
        "schema.py", "plugins.py", "errors.py"]
SCENE = ["scene", "render.py", "tracking", "ik"]
LOOP = ["loop", "recording.py", "metrics.py", "summary.py", "provenance.py"]


def _files(entries):
    for e in entries:
        p = SRC / e
        yield from ([p] if p.is_file() else sorted(p.rglob("*.py")))


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def _bad(entries, forbidden):
    bad = []
    for f in _files(entries):
        for mod in _imports(f):
            if any(mod == x or mod.startswith(x + ".") for x in forbidden):
                bad.append(f"{f.relative_to(SRC)} imports {mod}")
    return bad


def test_pure_math_imports_no_mujoco_rerun_scene_loop_or_cli():
    assert not _bad(MATH, ["mujoco", "rerun", "dm_control", "mink", "lapservo.scene",
                           "lapservo.render", "lapservo.loop", "lapservo.cli",
                           "lapservo.recording"])


def test_scene_layer_does_not_import_the_loop_or_cli():
    assert not _bad(SCENE, ["lapservo.loop", "lapservo.cli", "lapservo.recording"])


def test_loop_does_not_import_the_cli():
    assert not _bad(LOOP, ["lapservo.cli"])


@pytest.mark.parametrize("room", ["loop", "tracking/klt", "ik"])
def test_no_function_over_100_lines_in_the_loop_the_tracker_or_the_ik(room):
    long = []
    for f in sorted((SRC / room).rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 100:
                    long.append(f"{f.relative_to(SRC)}:{node.name} ({n} lines)")
    assert not long, long


def test_docs_and_docstrings_cite_only_files_inside_the_repository():
    root = SRC.parents[1]
    files = [*SRC.rglob("*.py"), *(root / "docs").rglob("*.md"), root / "README.md",
             *(root / "scripts").glob("*.py")]
    bad = [str(f.relative_to(root)) for f in files if "../shared" in f.read_text()]
    assert not bad, bad
