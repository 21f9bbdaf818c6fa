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


@pytest.mark.slow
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


@pytest.mark.slow
def test_custom_controller_and_tracker_through_the_api_and_the_cli(tmp_path):
    """A controller and a tracker written outside the package run with no change to lapservo:
    as objects through the Python API, and as import paths from the CLI (run from scripts/)."""
    out = run([str(ROOT / "scripts/example_custom_controller.py"), "--seconds", "1"], ROOT)
    assert "controller point_ibvs" in out
    out = run([str(ROOT / "scripts/example_custom_tracker.py"), "--seconds", "1"], ROOT)
    assert "tracker plain_lk" in out
    cli = [
        "-m", "lapservo.cli", "run", "breathing",
        "--controller", "example_custom_controller:PointIBVS",
        "--tracker", "example_custom_tracker:PlainLK",
        "--seconds", "1", "--no-record", "--quiet", "--out", str(tmp_path),
    ]
    run(cli, ROOT / "scripts")
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["completed"] and m["controller"] == "point_ibvs" and m["tracker"] == "plain_lk"
    assert m["config"]["controller"]["name"] == "example_custom_controller:PointIBVS"
    assert m["rcm_error_mm"]["max"] < 1.0
    # the plain LK tracker follows the breathing liver to about a pixel
    assert m["tracker_error_px"]["mean"] < 2.0 and m["roi_view_error_px"]["mean"] < 8.0


@pytest.mark.slow
def test_cli_refuses_bad_options_and_values(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "lapservo.cli", *args], cwd=tmp_path,
                              env=ENV, capture_output=True, text=True, timeout=300)

    p = cli("compare", "breathing", "--controller", "thesis")
    assert p.returncode == 2 and "unrecognized arguments: --controller" in p.stderr
    p = cli("run", "breathing", "--set", "controller.gain=-1", "--out", "x")
    assert p.returncode == 2 and "controller.gain" in p.stderr and "[0.0, 50.0]" in p.stderr
    p = cli("run", "breathing", "--seconds", "0", "--out", "x")
    assert p.returncode == 2 and "run.seconds" in p.stderr
    p = cli("run", "nope_scene", "--out", "x")
    assert p.returncode == 2 and "breathing" in p.stderr  # lists the packaged scenes
    p = cli("run", "breathing", "--controller", "no_such_mod:X", "--seconds", "0.1", "--out", "x")
    assert p.returncode == 2 and "cannot import module 'no_such_mod'" in p.stderr
    p = cli("config", "combined", "--set", "ik.rcm_cost=50")
    assert p.returncode == 0 and "rcm_cost = 50.0" in p.stdout and "[tracker.klt]" in p.stdout
    p = cli("--version")
    assert p.returncode == 0 and p.stdout.startswith("lapservo ")


@pytest.mark.slow
def test_soak_handful_of_faulty_episodes(tmp_path):
    """CI's handful of the soak: faults drawn across scenes and controllers, no crash, no NaN,
    RCM < 1 mm, every episode that went badly flagged."""
    out = tmp_path / "soak.json"
    run([str(ROOT / "scripts/soak.py"), "--episodes", "4", "--seconds", "0.8", "--seed", "3",
         "--out", str(out)], ROOT)
    s = json.loads(out.read_text())["summary"]
    assert s["episodes"] == 4 and s["crashes"] == 0 and s["nan_episodes"] == 0
    assert s["rcm_violations"] == 0 and s["bad_but_not_flagged"] == 0


def test_loop_benchmark_plots_earlier_results(tmp_path):
    """bench_loop --from JSON --plot PNG draws a shipped result without running anything."""
    png = tmp_path / "speed.png"
    out = run([str(ROOT / "scripts/bench_loop.py"), "--from",
               str(ROOT / "docs/data/bench_loop_a332dda_combined_serial.json") + "=serial",
               "--plot", str(png)], ROOT)
    assert "wrote" in out and png.stat().st_size > 10_000
    p = subprocess.run([sys.executable, str(ROOT / "scripts/bench_loop.py"), "--from",
                        str(tmp_path / "missing.json"), "--plot", str(png)], cwd=ROOT, env=ENV,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "missing.json: no such file" in p.stderr
