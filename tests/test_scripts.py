"""Every script in scripts/ runs briefly (CI runs each of them)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))


def run(args, cwd):
    p = subprocess.run(
        [sys.executable, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=600
    )
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-4000:]
    return p.stdout


def test_example_free_camera():
    out = run([str(ROOT / "scripts/example_free_camera.py"), "--steps", "20"], ROOT)
    assert "full_column" in out


def test_example_run_writes_recording_and_metrics(tmp_path):
    run([str(ROOT / "scripts/example_run.py"), "--seconds", "0.5", "--out", str(tmp_path)], ROOT)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["completed"] and m["rcm_error_mm"]["max"] < 1.0
    assert (tmp_path / "recording.rrd").stat().st_size > 0


def test_controller_benchmark_writes_json(tmp_path):
    out = tmp_path / "b.json"
    run(
        [
            str(ROOT / "scripts/bench_controller.py"),
            "--out",
            str(out),
            "--repeats",
            "2",
            "--sizes",
            "1k",
        ],
        ROOT,
    )
    rows = json.loads(out.read_text())["rows"]
    assert rows[0]["max_abs_diff_vs_stacked"] < 1e-9


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "scripts").glob("*.py")))
def test_every_script_has_a_help(name):
    run([str(ROOT / "scripts" / name), "--help"], ROOT)
