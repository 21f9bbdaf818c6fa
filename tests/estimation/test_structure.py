"""The estimation package reads only what a robot has: it imports nothing of the simulator."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "src" / "lapservo" / "estimation"

#: The simulator, its state and the layers above the math (scene, renderer, tracking, loop).
FORBIDDEN = ("mujoco", "dm_control", "mink", "rerun", "lapservo.scene", "lapservo.loop",
             "lapservo.render", "lapservo.tracking", "lapservo.recording", "lapservo.cli",
             "lapservo.env", "lapservo.sweep", "lapservo.config", "lapservo.run_config",
             "lapservo.scenario", "lapservo.ik", "lapservo.kinematic", "lapservo.replicate")
#: What it may import: the standard library, numpy, scipy and lapservo's pure-math modules.
ALLOWED_THIRD_PARTY = ("numpy", "scipy")
ALLOWED_LAPSERVO = ("lapservo._lazy", "lapservo.camera", "lapservo.geometry", "lapservo.errors", "lapservo.plugins",
                    "lapservo.schema", "lapservo.estimation")


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # a relative import stays inside the package
                out.add("lapservo.estimation")
            elif node.module:
                out.add(node.module)
    return out


def _files():
    files = sorted(PKG.rglob("*.py"))
    assert len(files) >= 6, files  # the test reads the package, not an empty folder
    return files


def test_estimation_imports_nothing_of_the_simulator():
    bad = [f"{f.name} imports {m}" for f in _files() for m in _imports(f)
           if any(m == x or m.startswith(x + ".") for x in FORBIDDEN)]
    assert not bad, bad


def test_estimation_imports_only_numpy_scipy_and_pure_math():
    import sys

    std = set(sys.stdlib_module_names) | {"__future__"}
    bad = []
    for f in _files():
        for m in _imports(f):
            top = m.split(".")[0]
            if top in std or top in ALLOWED_THIRD_PARTY:
                continue
            if not any(m == x or m.startswith(x + ".") for x in ALLOWED_LAPSERVO):
                bad.append(f"{f.name} imports {m}")
    assert not bad, bad


def test_the_structure_check_catches_a_forbidden_import(tmp_path):
    p = tmp_path / "bad.py"
    p.write_text("import numpy as np\nfrom lapservo.scene.liver import vertex_normals\n")
    assert "lapservo.scene.liver" in _imports(p)


def test_files_and_functions_stay_small():
    long = []
    for f in _files():
        text = f.read_text()
        if text.count("\n") > 400:
            long.append(f"{f.name}: {text.count(chr(10))} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 100:
                    long.append(f"{f.name}:{node.name} ({n} lines)")
    assert not long, long
