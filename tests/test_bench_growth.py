"""scripts/bench_growth.py: the sweep points, the slopes, and a tiny real sweep (2 points)."""

from __future__ import annotations

import importlib.util
import json
import math
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="module")
def bg():
    spec = importlib.util.spec_from_file_location("bench_growth", ROOT / "scripts/bench_growth.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_reachable_from_the_cli():
    from lapservo import cli

    assert (cli._SCRIPTS / cli._BENCHES["growth"]).name == "bench_growth.py"


def test_points_one_factor_around_the_default(bg):
    pts = bg.make_points(decoupled=False)
    by = {s: [p for p in pts if p["sweep"] == s] for s in ("tracked", "mesh", "resolution")}
    assert [p["x_set"] for p in by["tracked"]] == [100, 200, 300, 500, 1000]
    assert all("liver.target_vertices=12226" in p["overrides"] for p in by["tracked"])
    assert [p["x_set"] for p in by["mesh"]] == [600, 1500, 3000, 6000, 12226, 25000, 50000]
    assert [p["label"] for p in by["resolution"]] == ["320x240", "640x480", "960x720", "1280x960"]
    res = by["resolution"][0]["overrides"]
    assert "tracker.n_vertices=120" in res and "liver.target_vertices=1500" in res
    assert not any("physics_vertices" in o for p in pts for o in p["overrides"])
    # decoupled: a second mesh curve from the physics surface's size up
    pts = bg.make_points(sweeps=("mesh",), mesh=(600, 1500, 3000), decoupled=True)
    dec = [p for p in pts if p["curve"].startswith("decoupled")]
    assert [p["x_set"] for p in dec] == [1500, 3000]
    assert "liver.physics_vertices=0" in dec[0]["overrides"]
    assert "liver.physics_vertices=1500" in dec[1]["overrides"]


def test_slopes(bg):
    xs = [1.0, 10.0, 100.0]
    assert bg.local_slopes(xs, [1.0, 10.0, 1000.0]) == pytest.approx([1.0, 2.0])
    assert bg.fit_slope(xs, [3.0, 30.0, 300.0]) == pytest.approx(1.0)
    assert math.isnan(bg.local_slopes([1.0, 1.0], [1.0, 2.0])[0])


@pytest.mark.slow
def test_tiny_resolution_sweep(bg, tmp_path):
    pts = bg.make_points(sweeps=("resolution",), resolutions=("320x240", "960x720"),
                         decoupled=False)
    out, md, fig = tmp_path / "g.json", tmp_path / "g.md", tmp_path / "g.png"
    doc = bg.run_benchmark(pts, seconds=0.3, repeats=1, out=out, md=md, fig=fig)
    saved = json.loads(out.read_text())
    assert saved["benchmark"] == "cost_growth" and len(saved["rows"]) == 2
    assert md.read_text() == doc["markdown"] and "| 960x720 |" in doc["markdown"]
    assert fig.stat().st_size > 10_000
    small, big = saved["rows"]
    for r in (small, big):
        assert r["runs"] == 1 and r["error"] is None and r["frames"] >= 8
        for st in ("render", "physics", "track", "control", "ik", "metrics"):
            assert r["stages_ms"][st] > 0 and r["stages_mean_ms"][st] > 0
        # the stages account for the frame's wall time (the rest: the loop's own code); the
        # metrics are computed on the observer thread while the next frame steps, so only the
        # other stages (one thread, one after the other) must fit in the frame
        s = sum(r["stages_mean_ms"].values())
        chain = s - r["stages_mean_ms"]["metrics"]
        assert 0.7 * r["wall_ms"] < s and chain <= 1.05 * r["wall_ms"] + 1.0
        assert 0.5 * s < r["total_ms"] < 1.5 * s + 1.0  # median frame vs mean frame
        assert r["rtf"] == pytest.approx(1000.0 / 30.0 / r["wall_ms"], rel=0.05)
        assert r["cpu_ms"] > 0
    # 9x the pixels: rendering, and with it the frame, costs more (generous margin)
    assert big["stages_ms"]["render"] > 1.5 * small["stages_ms"]["render"]
    assert big["total_ms"] > small["total_ms"]
    assert big["slope_total"] > 0 and saved["fitted_slopes"]["resolution/default"]["total"] > 0
