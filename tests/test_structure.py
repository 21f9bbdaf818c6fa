"""The import direction stays pure math -> scene -> loop -> CLI, and the rooms stay small."""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "lapservo"

#: Pure-numpy math: no MuJoCo, no Rerun, nothing of the scene, loop or CLI.
MATH = ["camera.py", "geometry.py", "features", "control", "trajectory.py", "trocar.py",
        "schema.py", "plugins.py", "errors.py"]
SCENE = ["scene", "render.py", "tracking", "ik"]
LOOP = ["loop", "recording.py", "metrics.py", "summary.py", "provenance.py"]
#: The configuration tree's own modules: read without the simulator, the tracker or the loop.
CONFIG = ["config.py", "config_toml.py", "scenario.py", "run_config.py", "occluder_config.py",
          "scene/config.py"]
#: What the configuration layer may import from lapservo: the schema and errors, the pure math,
#: the other sections' config modules and the scene's name-only modules.
CONFIG_ALLOWED = ["lapservo.schema", "lapservo.errors", "lapservo.plugins", "lapservo.camera",
                  "lapservo.geometry", "lapservo.trocar", "lapservo.trajectory",
                  "lapservo.config", "lapservo.config_toml", "lapservo.scenario",
                  "lapservo.run_config", "lapservo.control.config", "lapservo.ik.config",
                  "lapservo.tracking.config", "lapservo.scene.arm_config", "lapservo.scene.config",
                  "lapservo.scene.regions", "lapservo.occluder_config",
                  "lapservo.estimation.config"]
#: Heavy dependencies: importing one at module level makes a light module heavy.
HEAVY = ["cv2", "mujoco", "rerun", "dm_control", "mink", "trimesh", "matplotlib", "ray",
         "scipy", "gymnasium", "networkx", "fast_simplification", "qpsolvers", "torch",
         "stable_baselines3"]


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


def _under(mod: str, prefixes) -> bool:
    return any(mod == x or mod.startswith(x + ".") for x in prefixes)


def _bad(entries, forbidden):
    bad = []
    for f in _files(entries):
        for mod in _imports(f):
            if _under(mod, forbidden):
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


def test_the_configuration_layer_imports_only_schema_errors_math_and_config_modules():
    bad = _bad(CONFIG, HEAVY)
    for f in _files(CONFIG):
        for mod in _imports(f):
            if mod.startswith("lapservo") and not _under(mod, CONFIG_ALLOWED):
                bad.append(f"{f.relative_to(SRC)} imports {mod}")
    assert not bad, bad


def _heavy_loaded(code: str) -> list[str]:
    """Run ``code`` in a fresh interpreter; the HEAVY modules it left in sys.modules."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, cwd=SRC.parents[1])
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_lapservo_config_loads_neither_opencv_nor_mujoco_nor_scipy():
    # gymnasium only: `import lapservo` registers the environment
    assert _heavy_loaded("import lapservo.config") == ["gymnasium"]


def test_import_lapservo_registers_the_env_with_gymnasium_only():
    # gymnasium: the environment registers on import (gymnasium 1.4 reads no entry points)
    assert _heavy_loaded("import lapservo") == ["gymnasium"]


def test_the_loop_and_its_observers_load_rerun_only_for_a_recording():
    """A run with ``--no-record`` (the CLI's tests, a sweep's workers) never pays for Rerun's
    import (about 0.45 s): the recording observer imports it when it opens a recording."""
    assert "rerun" not in _heavy_loaded("import lapservo.loop.run, lapservo.loop.observers")


def test_every_packaged_scene_config_loads_without_the_simulator_the_tracker_or_rerun():
    code = ("from lapservo.config import load_scene_config\n"
            "from lapservo.resources import packaged_scenes, scene_path\n"
            "for name in packaged_scenes(): load_scene_config(scene_path(name))\n")
    # scipy comes with qpsolvers, which IKConfig asks whether its solver is installed
    loaded = set(_heavy_loaded(code)) - {"gymnasium", "qpsolvers", "scipy"}
    assert not loaded, loaded


# --------------------------------------------------------------------------- lazy package faces

#: Light modules a face may import eagerly (numpy and the standard library only).
FACE_LIGHT = ["lapservo._lazy", "lapservo.ik.config", "lapservo.ik.regions", "lapservo.ik.result",
              "lapservo.trocar", "lapservo.env.registration"]


def _faces():
    return sorted(SRC.rglob("__init__.py"))


def test_package_faces_are_lazy():
    eager = []
    for f in _faces():
        rel = str(f.relative_to(SRC))
        tree = ast.parse(f.read_text())
        mods = {n.module for n in tree.body if isinstance(n, ast.ImportFrom) and n.module}
        mods |= {a.name for n in tree.body if isinstance(n, ast.Import) for a in n.names}
        heavy = sorted(m for m in mods if _under(m, HEAVY) or (
            m.startswith("lapservo") and not _under(m, FACE_LIGHT)))
        if heavy:
            eager.append(f"{rel} imports {heavy} at import time")
    assert not eager, eager


def test_importing_every_lazy_face_loads_no_heavy_dependency():
    faces = [".".join(("lapservo", *f.relative_to(SRC).parent.parts)) for f in _faces()]
    loaded = _heavy_loaded("\n".join(f"import {m}" for m in faces))
    assert loaded == ["gymnasium"], loaded  # gymnasium: `import lapservo` registers the env


@pytest.mark.parametrize("face", ["tracking", "tracking.klt", "features", "control", "kinematic",
                                  "sweep", "ik.limits", "ik.tasks", "scene", "loop", "env"])
def test_every_name_of_a_lazy_face_resolves(face):
    import importlib

    mod = importlib.import_module(f"lapservo.{face}")
    assert mod.__all__, face
    for name in mod.__all__:
        assert getattr(mod, name) is not None, f"lapservo.{face}.{name}"
        assert name in dir(mod)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        mod.nope  # noqa: B018


# --------------------------------------------------------------------- imports inside functions

#: An import inside a function must defer a heavy optional dependency and say which in a comment
#: on its line or the line above.
DEFERRED = re.compile(r"ray|opencv|cv2|mujoco|matplotlib|rerun|dm_control|mink|trimesh|scipy|"
                      r"qpsolvers|gymnasium|networkx|fast_simplification|tqdm|torch|"
                      r"stable_baselines3", re.IGNORECASE)
#: Single imports kept inside a function for a reason other than a heavy dependency.
FUNCTION_IMPORTS_KEPT = {
    # an import cycle: control/controllers.py (the registry) imports ControllerConfig from here
    ("control/config.py", "lapservo.control.controllers"),
    # the same between the estimator's config (it checks names) and its registry
    ("estimation/config.py", "lapservo.estimation.registry"),
    ("estimation/config.py", "lapservo.plugins"),
    ("estimation/registry.py", "lapservo.estimation.config"),
}


def _uncommented_function_imports(path: Path) -> list[tuple[int, str]]:
    text = path.read_text()
    lines = text.splitlines()
    out = []
    for fn in ast.walk(ast.parse(text)):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for node in ast.walk(fn):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                mod = node.module if isinstance(node, ast.ImportFrom) else node.names[0].name
                said = " ".join(lines[node.lineno - 2: node.end_lineno])
                comments = " ".join(s.split("#", 1)[1] for s in said.splitlines() if "#" in s)
                if "#" in lines[node.lineno - 2]:
                    comments += lines[node.lineno - 2]
                if not DEFERRED.search(comments):
                    out.append((node.lineno, mod))
    return sorted(set(out))


def test_imports_inside_functions_only_defer_heavy_dependencies_and_say_which():
    bad = []
    for f in sorted(SRC.rglob("*.py")):
        rel = str(f.relative_to(SRC))
        found = [(n, m) for n, m in _uncommented_function_imports(f)
                 if (rel, m) not in FUNCTION_IMPORTS_KEPT]
        bad += [f"{rel}:{n} imports {m} inside a function without saying which heavy "
                "dependency it defers" for n, m in found]
    assert not bad, bad


# ------------------------------------------------------------------------------- short units

MAX_FUNCTION_LINES = 100
MAX_FILE_LINES = 400


def _over_caps(path: Path) -> list[str]:
    text = path.read_text()
    out = []
    n_lines = len(text.splitlines())
    if n_lines > MAX_FILE_LINES:
        out.append(f"{n_lines} lines")
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            n = node.end_lineno - node.lineno + 1
            if n > MAX_FUNCTION_LINES:
                out.append(f"{node.name} ({n} lines)")
    return out


def test_no_function_over_100_lines_and_no_file_over_400_lines_in_src():
    long = []
    for f in sorted(SRC.rglob("*.py")):
        over = _over_caps(f)
        if over:
            long.append(f"{f.relative_to(SRC)}: {', '.join(over)}")
    assert not long, long


def test_docs_and_docstrings_cite_only_files_inside_the_repository():
    root = SRC.parents[1]
    files = [*SRC.rglob("*.py"), *(root / "docs").rglob("*.md"), root / "README.md",
             *(root / "scripts").glob("*.py")]
    bad = [str(f.relative_to(root)) for f in files if "../shared" in f.read_text()]
    assert not bad, bad


def test_ci_runs_the_readmes_test_command_with_every_test():
    root = SRC.parents[1]
    readme = (root / "README.md").read_text()
    ci = (root / ".ci" / "run").read_text()
    setup = next(line for line in readme.splitlines() if 'pip install -e ".[dev]"' in line)
    want = setup.split("-m pytest", 1)[1].strip()
    got = [line.split("-m pytest", 1)[1].strip() for line in ci.splitlines()
           if line.startswith(".venv/bin/python -m pytest")]
    assert got == [want], (got, want)
    assert "not slow" not in want  # the fast tier is for the edit-test loop, not for CI
