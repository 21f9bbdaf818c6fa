"""The exit-code and health contract of ``lapservo run`` (README, "Exit codes"), output safety
and interruption: every case a new user hits, as the user hits it (a subprocess)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from lapservo.loop.health import assess, status_of
from lapservo.metrics import atomic_write_text
from lapservo.run_config import HealthSection

ENV = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
RERUN = Path(sys.executable).parent / "rerun"


def cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "lapservo.cli", *args], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_healthy_run_exits_0_with_status_ok(tmp_path):
    p = cli("run", "breathing", "--seconds", "1", "--no-record", "--quiet", "--out", "r",
            cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["status"] == "ok" and m["warnings"] == [] and m["completed"]
    assert "status: ok" in p.stdout
    assert m["roi_view_error_px"]["n"] == m["frames"]  # coverage per metric


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--set", "controller.gain=-1"], "controller.gain"),
        (["--seconds", "nan"], "run.seconds"),
        (["--seconds", "-1"], "run.seconds"),
        (["--set", "plan.kind='sweep'", "--set", "plan.amplitude_m=0.09"], "infeasible plan"),
        (["--controller", "nomod:X"], "cannot import module 'nomod'"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_folder(tmp_path, args, needle):
    p = cli("run", "breathing", *args, "--out", "r", cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert p.stderr.startswith("lapservo: error: ")
    assert not (tmp_path / "r").exists()


def test_bad_files_and_output_paths_exit_2(tmp_path):
    (tmp_path / "empty.toml").write_text("")
    p = cli("run", "empty.toml", "--out", "r", cwd=tmp_path)
    assert p.returncode == 2 and "the file is empty" in p.stderr
    (tmp_path / "bad.toml").write_text('name = "../../x"\n')
    p = cli("run", "bad.toml", "--out", "r", cwd=tmp_path)
    assert p.returncode == 2 and "key 'name'" in p.stderr
    (tmp_path / "afile").write_text("x")
    p = cli("run", "breathing", "--out", "afile", cwd=tmp_path)
    assert p.returncode == 2 and "not a folder" in p.stderr
    p = cli("run", "breathing", "--out", "/dev/null/x", cwd=tmp_path)
    assert p.returncode == 2 and "cannot write there" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.slow
def test_reused_output_folder_is_refused_and_overwrite_clears_the_old_run(tmp_path):
    p = cli("run", "breathing", "--seconds", "0.3", "--quiet", "--out", "r", cwd=tmp_path)
    assert p.returncode == 0 and (tmp_path / "r" / "recording.rrd").exists()
    p = cli("run", "breathing", "--seconds", "0.3", "--no-record", "--out", "r", cwd=tmp_path)
    assert p.returncode == 2 and "not empty" in p.stderr and "--overwrite" in p.stderr
    p = cli("run", "breathing", "--seconds", "0.3", "--no-record", "--quiet", "--overwrite",
            "--out", "r", cwd=tmp_path)
    assert p.returncode == 0
    assert not (tmp_path / "r" / "recording.rrd").exists()  # no stale recording beside it
    assert not list((tmp_path / "r").glob("*.tmp")) and not list((tmp_path / "r").glob(".*tmp"))


_LOST = """name = "lost"
[breathing]
enabled = true
[plan]
kind = "hold"
[[forces]]
region = "superior_medial"
force_n = [0.0, 100.0, 0.0]
frame = "world"
start_s = 0.3
end_s = 3.0
"""


@pytest.mark.slow
def test_a_run_that_loses_the_liver_exits_3_degraded_and_says_why(tmp_path):
    (tmp_path / "lost.toml").write_text(_LOST)
    p = cli("run", "lost.toml", "--seconds", "2.5", "--no-record", "--quiet", "--out", "r",
            cwd=tmp_path)
    assert p.returncode == 3, p.stderr[-2000:]
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["status"] == "degraded" and m["completed"]
    assert any("view of the ROI lost" in w for w in m["warnings"])
    assert any("controller fell back" in w for w in m["warnings"])
    assert m["roi_view_error_px"]["n"] < m["frames"] / 2
    assert "frames)" in p.stdout and "warning: view of the ROI lost" in p.stdout


@pytest.mark.slow
def test_sigterm_finalises_the_recording_and_marks_the_metrics_interrupted(tmp_path):
    proc = subprocess.Popen(
        [sys.executable, "-m", "lapservo.cli", "run", "breathing", "--seconds", "60", "--quiet",
         "--set", "run.metrics_every_s=0.2", "--out", "r"],
        cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    mj = tmp_path / "r" / "metrics.json"
    deadline = time.time() + 180
    while time.time() < deadline:
        if mj.exists() and json.loads(mj.read_text()).get("frames", 0) >= 10:
            break
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert "interrupted by SIGTERM" in err and "Traceback" not in err
    m = json.loads(mj.read_text())
    assert m["status"] == "interrupted" and m["signal"] == "SIGTERM" and m["frames"] >= 10
    assert len(m["series"]["t_s"]) == m["frames"]
    v = subprocess.run([str(RERUN), "rrd", "verify", str(tmp_path / "r" / "recording.rrd")],
                       capture_output=True, text=True, timeout=120)
    assert v.returncode == 0, v.stdout + v.stderr


def test_metrics_survive_a_failing_recording(monkeypatch, tmp_path):
    from lapservo.config import config_from_dict
    from lapservo.loop import run_closed_loop
    from lapservo.recording import RunRecorder

    def broken(self, *a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(RunRecorder, "log_frame", broken)
    cfg = config_from_dict({"name": "rec_fail", "breathing": {"enabled": True},
                            "plan": {"kind": "hold"}, "run": {"seconds": 0.3}})
    res = run_closed_loop(cfg, tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert res.completed and m["frames"] == res.frames > 5
    assert any("recording.rrd: logging frame 0 failed" in w for w in m["warnings"])
    assert m["status"] == "degraded"


def test_atomic_writes_from_two_writers_never_leave_a_partial_file(tmp_path):
    path = tmp_path / "metrics.json"
    errors = []

    def writer(tag):
        try:
            for i in range(40):
                atomic_write_text(path, json.dumps({"writer": tag, "i": i, "pad": "x" * 5000}))
        except Exception as e:  # noqa: BLE001
            errors.append(e)

    ts = [threading.Thread(target=writer, args=(t,)) for t in ("a", "b")]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert not errors
    assert json.loads(path.read_text())["i"] == 39
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def _series(n=100, **over):
    s = {
        "t_s": list(np.arange(n) / 30), "rcm_error_mm": [0.05] * n,
        "roi_visible_fraction": [0.9] * n, "roi_view_error_px": [3.0] * n,
        "tracker_valid_fraction": [0.95] * n, "controller_fallback": [0.0] * n,
        "pose_deviation_mm": [2.0] * n, "joint_limit_violation": [0.0] * n,
        **{k: list(np.sin(np.arange(n) / 10)) for k in (
            "fb_vx_mm_s", "fb_vy_mm_s", "fb_vz_mm_s", "fb_wx_deg_s", "fb_wy_deg_s", "fb_wz_deg_s")},
    }
    s.update(over)
    return s


def test_health_bounds_each_give_their_warning():
    h, dt = HealthSection(), 1 / 30
    assert assess(_series(), dt, h) == []
    cases = {
        "RCM": {"rcm_error_mm": [0.05] * 99 + [1.5]},
        "view of the ROI lost": {"roi_visible_fraction": [0.9] * 70 + [0.0] * 30},
        "tracker reported only": {"tracker_valid_fraction": [0.3] * 100},
        "fell back": {"controller_fallback": [1.0] * 20 + [0.0] * 80},
        "deviated": {"pose_deviation_mm": [2.0] * 99 + [40.0]},
        "ROI view error p95": {"roi_view_error_px": [60.0] * 100},
        "oscillation": {"fb_wx_deg_s": list(12 * np.sin(np.arange(100) / 2))},
        "joint was outside": {"joint_limit_violation": [1.0] + [0.0] * 99},
    }
    for needle, over in cases.items():
        w = assess(_series(**over), dt, h)
        assert len(w) == 1 and needle in w[0], (needle, w)
    assert status_of(True, None, []) == "ok" and status_of(True, None, ["x"]) == "degraded"
    assert status_of(False, RuntimeError("x"), []) == "failed"
    assert status_of(False, KeyboardInterrupt(), []) == "interrupted"


# ----------------------------------------------------------------------------- inputs (issue 21)

_PLUGINS = '''
import numpy as np

class Boom:
    def __init__(self):
        raise RuntimeError("boom in the constructor")

class MyTracker:
    def register(self, frame, ids, uv, **kw):
        pass
    def update(self, frame):
        raise AssertionError("never called")

class MyController:
    def reset(self):
        pass
    def compute(self, m):
        return np.zeros(6)

class NaNController(MyController):
    def compute(self, m):
        return np.full(6, np.nan)

class BoomTracker(MyTracker):
    def __init__(self):
        raise RuntimeError("boom in the constructor")

class ShapeBugTracker(MyTracker):
    def register(self, frame, ids, uv, **kw):
        np.zeros(3) @ np.zeros(4)  # a numpy shape error: a bug, not bad input
'''


@pytest.mark.parametrize("args,needles", [
    (["--controller", "plug:Boom"], ["plug:Boom", "constructor raised RuntimeError: boom"]),
    (["--tracker", "plug:BoomTracker"], ["plug:BoomTracker", "constructor raised RuntimeError"]),
    (["--tracker", "plug:Boom"], ["plug:Boom is not a tracker", "register(), update()"]),
    (["--controller", "plug:MyTracker"], ["plug:MyTracker is not a controller", "compute()"]),
    (["--tracker", "plug:MyController"], ["plug:MyController is not a tracker", "update()"]),
    (["--set", "render.width=16", "--set", "render.height=16"], ["trackable in the home view"]),
    (["--controller", "plugbad:X"], ["importing module 'plugbad' raised RuntimeError: at import"]),
])
def test_bad_plugins_and_a_tiny_render_exit_2_with_one_line_and_no_folder(tmp_path, args, needles):
    (tmp_path / "plug.py").write_text(_PLUGINS)
    (tmp_path / "plugbad.py").write_text('raise RuntimeError("at import")\n')
    p = cli("run", "breathing", "--seconds", "0.3", "--no-record", *args, "--out", "r",
            cwd=tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert p.stderr.startswith("lapservo: error: ") and p.stderr.count("\n") == 1, p.stderr
    for n in needles:
        assert n in p.stderr, p.stderr
    assert not (tmp_path / "r").exists()


def test_a_plugin_bug_at_reset_is_a_failure_not_bad_input(tmp_path):
    (tmp_path / "plug.py").write_text(_PLUGINS)
    p = cli("run", "breathing", "--seconds", "0.3", "--no-record", "--tracker",
            "plug:ShapeBugTracker", "--out", "r", cwd=tmp_path)
    assert p.returncode == 1, (p.returncode, p.stderr[-2000:])
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["status"] == "failed" and m["frames"] == 0 and "matmul" in m["error"]
    tb = (tmp_path / "r" / "traceback.txt").read_text()
    assert 'plug.py", line' in tb and "in register" in tb  # the plug-in's own line


def test_a_controller_returning_nan_fails_the_run_with_one_line(tmp_path):
    (tmp_path / "plug.py").write_text(_PLUGINS)
    p = cli("run", "breathing", "--seconds", "0.3", "--no-record", "--quiet", "--controller",
            "plug:NaNController", "--out", "r", cwd=tmp_path)
    assert p.returncode == 1, (p.returncode, p.stderr[-2000:])
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["status"] == "failed" and not m["completed"]
    assert "nan" in m["error"] and m["frames"] == 0
    line = "lapservo: error: the run failed after 0 frames: "
    assert p.stderr.startswith(line) and p.stderr.count("\n") == 1, p.stderr
    assert m["error"] in p.stderr  # the error type and message, as metrics.json has them
    # (the loop's ControllerOutputError naming the class, issue 19, is tested with the loop)


def test_an_empty_out_is_refused(tmp_path):
    p = cli("run", "breathing", "--out", "", cwd=tmp_path)
    assert p.returncode == 2 and "argument --out" in p.stderr and "is not a folder" in p.stderr
    assert list(tmp_path.iterdir()) == []


def test_replicate_parses_like_the_other_subcommands(tmp_path):
    from lapservo.cli import build_parser

    p = cli("replicate", "--help", cwd=tmp_path)
    assert p.returncode == 0 and "--out OUT" in p.stdout and "--quick" in p.stdout
    for argv in (["replicate", "--out", "x", "--quick", "ch2", "ch3"],
                 ["replicate", "ch2", "ch3", "--out", "x", "--quick"]):
        ns = build_parser().parse_args(argv)
        assert ns.chapters == ["ch2", "ch3"] and ns.out == Path("x") and ns.quick
    p = cli("replicate", "ch9", "--out", "x", cwd=tmp_path)
    assert p.returncode == 2 and "invalid choice: 'ch9'" in p.stderr


@pytest.mark.slow
def test_a_clamped_tracked_subset_is_a_note_not_a_degradation(tmp_path):
    p = cli("run", "breathing", "--seconds", "0.3", "--no-record", "--quiet", "--set",
            "tracker.n_vertices=5000", "--out", "r", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    n = m["n_tracked"]
    assert 6 <= n < 5000 and m["status"] == "ok"
    note = f"tracker.n_vertices = 5000 asked, {n} tracked"
    assert any(note in x for x in m["notes"]) and f"note: {note}" in p.stdout


@pytest.mark.slow
def test_files_are_written_with_the_users_umask(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "lapservo.cli", "run", "breathing", "--seconds", "0.3", "--quiet",
         "--out", "r"], cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=600,
        preexec_fn=lambda: os.umask(0o027))
    assert run.returncode == 0, run.stderr[-2000:]
    modes = {f.name: f.stat().st_mode & 0o777 for f in (tmp_path / "r").iterdir()}
    assert modes == {"metrics.json": 0o640, "summary.png": 0o640, "recording.rrd": 0o640}, modes


def test_compare_table_has_a_status_column(tmp_path):
    from lapservo.cli import write_comparison

    ok = {"status": "ok", "controller_fallbacks": 0, "roi_view_error_px": {"mean": 1.0, "p95": 2.0}}
    write_comparison(tmp_path, {"thesis": ok, "mine": {"status": "failed", "error": "x"}})
    head, rule, *rows = (tmp_path / "comparison.md").read_text().splitlines()
    assert head.startswith("| controller | status |") and rule.count("|---") == head.count("|") - 1
    assert rows[0].startswith("| thesis | ok | 1.00 / 2.00 | n/a |") and rows[0].endswith("| 0 |")
    assert rows[1].startswith("| mine | failed |")
    assert json.loads((tmp_path / "comparison.json").read_text())["controllers"]["mine"]["status"] == "failed"


def test_liver_source_from_set_resolves_against_the_current_directory(tmp_path, monkeypatch):
    from lapservo.cli import load_cli_config

    (tmp_path / "my.obj").write_text("v 0 0 0\n")
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "here.obj").write_text("v 0 0 0\n")
    (tmp_path / "scenes" / "s.toml").write_text('name = "s"\n[liver]\nsource = "here.obj"\n')
    monkeypatch.chdir(tmp_path)
    cfg = load_cli_config("breathing", ["liver.source='my.obj'"])
    assert cfg.liver.source == str(tmp_path / "my.obj")
    cfg = load_cli_config("scenes/s.toml", [])  # a file's path: against the file's folder
    assert cfg.liver.source == str(tmp_path / "scenes" / "here.obj")
    cfg = load_cli_config("scenes/s.toml", ["liver.source='my.obj'"])
    assert cfg.liver.source == str(tmp_path / "my.obj")


def test_stability_advice_names_only_settings_that_pass():
    import re

    from lapservo.config import config_from_dict
    from lapservo.errors import SoftBodyError
    from lapservo.scene import build_scene

    data = {"name": "stiff", "physics": {"timestep_s": 0.005}, "liver": {"young_pa": 100000.0}}
    with pytest.raises(SoftBodyError) as e:
        build_scene(config_from_dict(data))
    advice = re.findall(r"(physics\.timestep_s|liver\.damping|liver\.young_pa) <= ([0-9.e+-]+)",
                        str(e.value))
    assert {k for k, _ in advice} >= {"physics.timestep_s", "liver.young_pa"}, str(e.value)
    assert "liver.damping <= 0," not in str(e.value)
    for key, value in advice:  # each, applied alone, compiles a soft body the step integrates
        build_scene(config_from_dict(data, overrides=[f"{key}={value}"]))
