"""Closed loop on the real simulation: arm + scope through the trocar, breathing liver, tracker."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lapservo.config import ConfigError, load_config
from lapservo.loop import ClosedLoop, PlanError, run_closed_loop
from lapservo.metrics import REQUIRED
from lapservo.recording import read_entities
from tests.loop.conftest import make_cfg


def test_closed_loop_smoke_klt(tmp_path):
    cfg = make_cfg(1.5, "run.metrics_every_s=0.5", "recording.enabled=true")
    res = run_closed_loop(cfg, tmp_path)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert res.completed and m["completed"] and m["error"] is None
    for k in REQUIRED:
        assert set(m[k]) >= {"mean", "p95", "max"} and m[k]["mean"] is not None, k
    assert m["rcm_error_mm"]["max"] < 1.0
    assert m["joint_limit_violations"] == 0
    assert m["tracker_error_px"]["p95"] < 3.0
    assert all(np.isfinite(v) for v in res.series["pose_deviation_mm"])
    # provenance: the resolved configuration, versions and the commit travel with the run
    assert m["config"]["controller"]["name"] == "thesis" and m["config"]["run"]["seconds"] == 1.5
    assert m["versions"]["mujoco"] and m["versions"]["mink"] and m["versions"]["rerun-sdk"]
    assert "git_commit" in m
    ents = read_entities(tmp_path / "recording.rrd")
    for e in (
        "/world/liver",
        "/world/camera",
        "/world/camera/image",
        "/world/camera/image/tracked",
        "/plots/rcm_error_mm",
        "/run/config",
        "/run/provenance",
    ):
        assert e in ents, (e, sorted(ents))
    assert (tmp_path / "summary.png").stat().st_size > 10_000


def test_servoing_with_truth_tracking_beats_open_loop_under_breathing():
    open_ = run_closed_loop(make_cfg(3.0, "tracker.kind='truth'", "controller.name='open_loop'"))
    thesis = run_closed_loop(make_cfg(3.0, "tracker.kind='truth'"))
    e_open = open_.metrics["roi_view_error_px"]["mean"]
    e_th = thesis.metrics["roi_view_error_px"]["mean"]
    assert e_open > 5.0  # breathing really moves the view
    assert e_th < 0.5 * e_open, (e_open, e_th)
    assert thesis.metrics["rcm_error_mm"]["max"] < 1.0


@pytest.mark.slow
def test_same_seed_same_numbers_and_reset_repeats_the_episode():
    cfg = make_cfg(0.5)
    a = run_closed_loop(cfg)
    with ClosedLoop(cfg) as loop:
        b = run_closed_loop(cfg, loop=loop)
        t0 = time.perf_counter()
        c = run_closed_loop(cfg, loop=loop)  # reset, not rebuilt: the same episode again
        assert time.perf_counter() - t0 < 60
    for k in ("roi_view_error_px", "rcm_error_mm", "tracker_error_px", "twist_lin_mm_s"):
        assert a.series[k] == b.series[k] == c.series[k], k


_KILL_SCRIPT = """
import sys
from pathlib import Path
from lapservo.config import config_from_dict
from lapservo.loop import run_closed_loop
cfg = config_from_dict({"name": "killed", "breathing": {"enabled": True},
                        "plan": {"kind": "hold", "duration_s": 5.0},
                        "run": {"seconds": 60.0, "metrics_every_s": 0.2}})
run_closed_loop(cfg, Path(sys.argv[1]))
"""


def test_recording_and_metrics_survive_a_killed_process(tmp_path):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    p = subprocess.Popen([sys.executable, "-c", _KILL_SCRIPT, str(tmp_path)], env=env)
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            mj = tmp_path / "metrics.json"
            if mj.exists() and json.loads(mj.read_text()).get("frames", 0) >= 12:
                break
            assert p.poll() is None, "the run ended before it could be killed"
            time.sleep(0.2)
        else:
            pytest.fail("run did not reach 12 frames in time")
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["completed"] is False and m["frames"] >= 12
    assert m["rcm_error_mm"]["n"] >= 12
    ents = read_entities(tmp_path / "recording.rrd")
    assert ents.get("/world/camera/image", 0) >= 12 and "/world/liver" in ents


@pytest.mark.slow
def test_bad_scene_files_and_infeasible_plans(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[breathing]\nenabled = true\namplitude_m = 0.5\n")
    with pytest.raises(ConfigError, match=r"bad.toml.*breathing.amplitude_m"):
        load_config(bad)
    bad.write_text("[controller]\nname = 'magic'\n")
    with pytest.raises(ConfigError, match=r"bad.toml.*\[controller\].*'magic'"):
        load_config(bad)
    deep = make_cfg(
        1.0, plan={"kind": "waypoints", "duration_s": 2.0,
                   "waypoints": [[0, 0, 0, 0, 70], [2, 0, 0, 0, 200]]}
    )
    with pytest.raises(PlanError, match="insertion depth"):
        run_closed_loop(deep)
    far = make_cfg(1.0, plan={"kind": "sweep", "duration_s": 20.0, "amplitude_m": 0.06})
    with pytest.raises(PlanError, match="leaves the view"):
        run_closed_loop(far)


def test_scene_files_in_repo_load():
    for p in sorted(Path(__file__).resolve().parents[2].glob("scenes/*.toml")):
        load_config(p)


@pytest.mark.slow
def test_cli_compare_writes_comparison_table(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(
        'name = "cmp"\n[breathing]\nenabled = true\n[plan]\nkind = "hold"\n'
        "[recording]\nenabled = false\n"
    )
    from lapservo.cli import main

    out = str(tmp_path / "out")
    args = ["compare", str(scene), "--controllers", "open_loop,thesis", "--seconds", "0.4"]
    assert main([*args, "--out", out, "--quiet", "--no-record"]) == 0
    doc = json.loads((tmp_path / "out" / "comparison.json").read_text())
    assert set(doc["controllers"]) == {"open_loop", "thesis"}
    for m in doc["controllers"].values():
        for k in REQUIRED:
            assert set(m[k]) >= {"mean", "p95", "max"}
    assert "| thesis |" in (tmp_path / "out" / "comparison.md").read_text()
    assert main(["compare", str(scene), "--controllers", "nope", "--out", out]) == 2


def test_latency_noise_and_depth_image_options_run():
    cfg = make_cfg(
        0.5,
        "controller.latency_s=0.1",
        "tracker.pixel_noise_px=1.0",
        "controller.depth='image'",
        "controller.interaction='mean'",
    )
    res = run_closed_loop(cfg)
    assert res.completed and res.metrics["rcm_error_mm"]["max"] < 1.0
    # 1 px of injected noise shows in the tracker error against ground truth.
    assert res.metrics["tracker_error_px"]["mean"] > 0.5
