"""A run's recording read back as a reviewer's viewer gets it (``rerun.chunk.RrdReader``): the
demo's instrument, events at the scenario's times, the scenario's and the tracker's series, the
summary document, one unit per plot entity; the estimate beside the truth with its error
colours and projected ROI; ``lapservo compare`` writing every controller's series into one
recording."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lapservo.recording_blueprint import PANELS
from lapservo.recording_read import read_component, read_entities, read_rows, read_static

ENV = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
RERUN = Path(sys.executable).with_name("rerun")


def cli(*args, cwd):
    p = subprocess.run([sys.executable, "-m", "lapservo.cli", *args, "--quiet"], cwd=cwd,
                       env=ENV, capture_output=True, text=True, timeout=900)
    assert p.returncode in (0, 3), p.stdout[-2000:] + p.stderr[-3000:]
    return p


def _verify(path: Path) -> None:
    v = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True,
                       timeout=300)
    assert v.returncode == 0, v.stdout + v.stderr


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The demo as it is: 10 s, the retraction's onset at 2.0 s, its end at 7.0 s."""
    tmp = tmp_path_factory.mktemp("demo")
    cli("demo", "--out", "r", cwd=tmp)
    out = tmp / "r"
    return out / "recording.rrd", json.loads((out / "metrics.json").read_text())


def _texts(path):
    return [(f, t[0] if isinstance(t, list) else t)
            for f, t in read_component(path, "/events", "TextLog:text")]


@pytest.mark.slow
def test_the_demo_recording_has_the_paddle_the_events_and_the_scenario(demo):
    path, m = demo
    _verify(path)
    n = m["frames"]
    # the paddle's pose every frame: parked (shrunk) before the onset at 2.0 s, shown after
    scale = [np.ravel(v)[0] for _f, v in
             read_component(path, "/world/instruments/probe", "Transform3D:scale")]
    assert len(scale) == n
    t = np.asarray(m["series"]["t_s"])
    onset = int(np.argmax(t >= 2.0 - 1e-9))  # the first frame at the onset (2.0 s)
    end = int(np.argmax(t > 7.0 + 1e-9))  # the first frame after the release ends (7.0 s)
    assert max(scale[:onset]) < 1e-3 and min(scale[onset:end]) == 1.0
    assert max(scale[end:]) < 1e-3
    assert "/world/instruments/probe/probe_tip" in read_entities(path)  # its geometry
    # the event log: the retraction's onset at the scenario's time, the run's end
    ev = _texts(path)
    first = {text.split(":")[0]: f for f, text in reversed(ev)}
    assert first["retraction onset"] == first["instrument probe enters"] == onset
    assert first["instrument probe leaves"] == end
    assert abs(t[onset] - 2.0) < t[1] - t[0]
    assert any(t.startswith(f"run ended: status {m['status']}") for _f, t in ev)
    # the scenario's series (mm): no push before the onset, then up to the 22 mm
    sc = np.array([np.ravel(v) for _f, v in read_component(path, "/plots/scenario_mm",
                                                          "Scalars:scalars")])
    assert sc.shape == (n, 2)
    assert np.all(sc[:onset, 0] == 0) and abs(sc[:, 0].max() - 22.0) < 1e-6  # the hold
    assert sc[-1, 0] == 0  # released
    assert sc[:, 1].max() > 0.5  # breathing moves the liver's base (mm)
    # the tracker's error series is metrics.json's
    te = [np.ravel(v)[0] for _f, v in read_component(path, "/plots/tracker_error_px",
                                                     "Scalars:scalars")]
    want = [x for x in m["series"]["tracker_error_px"] if x is not None and np.isfinite(x)]
    np.testing.assert_allclose(te, want)


@pytest.mark.slow
def test_the_demo_recording_has_its_summary_and_one_unit_per_plot(demo):
    path, m = demo
    text = read_static(path, "/run/summary", "TextDocument:text")
    assert text, "no summary document"
    doc = text[-1][0] if isinstance(text[-1], list) else text[-1]
    assert f"**status: {m['status']}**" in doc and "## Scenario" in doc
    assert f"| roi_view_error_px [px] | {m['roi_view_error_px']['mean']:.3g} |" in doc
    for key in ("/run/config", "/run/provenance", "/world/liver/points",
                "/world/camera/image/roi", "/world/camera/image/roi_error", "/world/trocar",
                "/world/abdominal_wall"):
        assert key in read_entities(path), key
    # every plot entity sits under one panel whose origin names its unit
    origins = {"/" + o: unit for _tab, o, _t, unit in PANELS}
    plots = [e for e in read_rows(path) if e.startswith("/plots/")]
    assert len(plots) >= 14
    for e in plots:
        under = [o for o in origins if e == o or e.startswith(o + "/")]
        assert len(under) == 1, (e, under)
    shown = {o for e in plots for o in origins if e == o or e.startswith(o + "/")}
    assert shown == set(origins) - {"/plots/estimate_error_mm"}  # no estimator in the demo
    # the health bounds as constant lines, at their configured values
    rcm = [np.ravel(v)[0] for _f, v in read_component(path, "/plots/rcm_error_mm/health_bound",
                                                      "Scalars:scalars")]
    assert rcm == [m["config"]["health"]["max_rcm_error_mm"]] * 2


@pytest.mark.slow
def test_the_estimate_is_drawn_beside_the_truth_with_its_error(tmp_path):
    """occlusion with --estimator deform: the estimated surface with per-vertex error colours,
    its projected ROI in the scope image, its error series; the occluder's pose."""
    cli("run", "occlusion", "--estimator", "deform", "--seconds", "2.2", "--set",
        "recording.mesh_every=10", "--out", "r", cwd=tmp_path)
    path = tmp_path / "r" / "recording.rrd"
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    _verify(path)
    pos = read_component(path, "/world/estimate", "Points3D:positions")
    col = read_component(path, "/world/estimate", "Points3D:colors")
    n = m["frames"]
    assert [f for f, _ in pos] == list(range(0, n, 10)) == [f for f, _ in col]  # mesh_every
    V = np.array(pos[-1][1], float).reshape(-1, 3)
    assert np.isfinite(V).all() and len(V) == len(col[-1][1]) > 1000  # every surface vertex
    # the colours grade each vertex's error (white 0 mm, blue 5 mm, red 10 mm): the green
    # channel falls from 235 to 90 to 30; read back, they give metrics.json's RMS error
    err_rms = np.asarray(m["series"]["estimate_error_mm"])
    for f, c in col:
        green = ((np.array(c, np.uint64) >> 16) & 0xFF).astype(float)
        below = green > 30  # not saturated (10 mm and more)
        g = green[below]
        err = np.where(g >= 90, 5.0 * (235 - g) / 145, 5.0 + 5.0 * (90 - g) / 60)
        if below.all():
            np.testing.assert_allclose(np.sqrt(np.mean(err**2)), err_rms[f], rtol=0.03,
                                       atol=0.02)
        else:  # the saturated ones are larger
            assert np.sqrt(np.mean(err**2)) <= err_rms[f] + 0.02
    assert green.min() < green.max()  # the last: errors differ over the surface
    est_uv = read_component(path, "/world/camera/image/estimate_roi", "Points2D:positions")
    assert len(est_uv) == len(range(0, n, 3)) and max(len(v) for _f, v in est_uv) > 20
    err = [np.ravel(v)[0] for _f, v in read_component(path, "/plots/estimate_error_mm/all",
                                                      "Scalars:scalars")]
    np.testing.assert_allclose(err, m["series"]["estimate_error_mm"])
    assert 0 < np.median(err) < 20  # mm: an estimate, not noise
    # the occluder enters the view at 2.0 s: its pose is there, shown from then on
    scale = [np.ravel(v)[0] for _f, v in
             read_component(path, "/world/instruments/occluder_0", "Transform3D:scale")]
    t = np.asarray(m["series"]["t_s"])
    assert len(scale) == n and scale[int(np.argmax(t >= 2.0))] == 1.0 and scale[0] < 1e-3


@pytest.mark.slow
def test_compare_writes_every_controllers_series_into_one_recording(tmp_path):
    p = cli("compare", "breathing", "--controllers", "open_loop,thesis", "--seconds", "1",
            "--out", "c", cwd=tmp_path)
    out = tmp_path / "c"
    assert "comparison.rrd" in p.stdout
    path = out / "comparison.rrd"
    _verify(path)
    rows = read_rows(path)
    for name in ("open_loop", "thesis"):
        n = json.loads((out / name / "metrics.json").read_text())["frames"]
        # every metric's panel holds this controller's series under its name
        for e in ("/plots/view_error_px", "/plots/rcm_error_mm", "/plots/tracker_error_px",
                  "/plots/twist_mm_s", "/plots/pose_deviation_deg"):
            assert rows.get(f"{e}/{name}") == n, (e, name, rows.get(f"{e}/{name}"))
        assert rows.get(f"/scope/{name}") == n  # its scope image, a tab of its own
        assert rows.get(f"/scope/{name}/tracked")
        # the values are the run's own recording's, copied
        own = read_component(out / name / "recording.rrd", "/plots/rcm_error_mm",
                             "Scalars:scalars")
        assert read_component(path, f"/plots/rcm_error_mm/{name}", "Scalars:scalars") == own
        names = read_static(path, f"/plots/twist_mm_s/{name}", "SeriesLines:names")
        assert names and names[-1] == [f"{name} vx", f"{name} vy", f"{name} vz"]
    # the controllers' lines differ (open loop does not servo)
    a, b = (np.array([v for _f, v in read_component(path, f"/plots/view_error_px/{c}",
                                                    "Scalars:scalars")], float)[:, 0]
            for c in ("open_loop", "thesis"))
    assert not np.allclose(a, b)
    assert rows.get("/plots/rcm_error_mm/health_bound") == 2  # the bound once


@pytest.mark.slow
def test_the_scope_images_marks_stay_inside_the_image(demo):
    """Out-of-image marks would be drawn in the panel's margin, beside the picture: points are
    dropped, outlines, triangles and arrows cut at the border. The reference and the truth
    then hold fewer points than the tracker tracks where the view has lost part of the ROI."""
    path, m = demo
    w, h = m["resolution"]
    img = "/world/camera/image"
    for entity, comp in (("tracked", "Points2D:positions"), ("reference", "Points2D:positions"),
                         ("truth", "Points2D:positions"), ("triangles", "LineStrips2D:strips"),
                         ("roi", "LineStrips2D:strips"), ("roi_error", "Arrows2D:origins")):
        rows = read_component(path, f"{img}/{entity}", comp)
        assert rows, entity
        for _f, v in rows:
            P = np.array([p for s in v for p in s] if entity in ("triangles", "roi") else v,
                         float).reshape(-1, 2)
            assert P.size and (P >= -1e-3).all(), entity
            assert (P[:, 0] <= w + 1e-3).all() and (P[:, 1] <= h + 1e-3).all(), entity
    origins = read_component(path, f"{img}/roi_error", "Arrows2D:origins")
    vectors = read_component(path, f"{img}/roi_error", "Arrows2D:vectors")
    for (_f, o), (_g, v) in zip(origins, vectors, strict=True):
        tip = np.array(o, float).reshape(-1, 2) + np.array(v, float).reshape(-1, 2)
        assert (tip >= -1e-3).all() and (tip[:, 0] <= w + 1e-3).all()
        assert (tip[:, 1] <= h + 1e-3).all()
    # the demo's reference leaves the image in part (its ROI visible fraction < 1)
    n_ref = [len(v) for _f, v in read_component(path, f"{img}/reference", "Points2D:positions")]
    n_trk = [len(v) for _f, v in read_component(path, f"{img}/tracked", "Points2D:positions")]
    assert min(n_ref) < max(n_ref) and max(n_trk) <= m["n_tracked"]


@pytest.mark.slow
def test_the_plots_keys_match_their_colours_and_ranges_their_data(demo):
    """No legend over the data: each panel's title names its series' colours, which are the
    recording's; the layout written when the run closes fits each panel's range to its data
    and bound, with ends the viewer labels."""
    from lapservo.recording_blueprint import blueprint_of_layout, nice_range  # noqa: F401
    from lapservo.recording_style import BOUND_RGB, SERIES_RGB, series_key

    path, m = demo
    rgb_name = {rgb: name for name, rgb in SERIES_RGB.items()}
    for panel in ("twist_mm_s", "view_error_px", "scenario_mm", "joints_rad"):
        names = read_static(path, f"/plots/{panel}", "SeriesLines:names")[-1]
        colors = read_static(path, f"/plots/{panel}", "SeriesLines:colors")[-1]
        rgbs = [((c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255) for c in colors]
        key = series_key(panel)
        assert len(names) == len(rgbs) > 1
        for name, rgb in zip(names, rgbs, strict=True):
            assert f"{rgb_name[rgb]}: {name}" in key, (panel, key)
    bound = read_static(path, "/plots/rcm_error_mm/health_bound", "SeriesLines:colors")[-1][0]
    assert ((bound >> 24) & 255, (bound >> 16) & 255, (bound >> 8) & 255) == BOUND_RGB
    docs = read_static(path, "/run/layout", "TextDocument:text")
    layout = json.loads(docs[-1][0] if isinstance(docs[-1], list) else docs[-1])
    ranges = layout["y_ranges"]
    deg = np.array([np.ravel(v)[0] for _f, v in
                    read_component(path, "/plots/pose_deviation_deg", "Scalars:scalars")])
    lo, hi = ranges["plots/pose_deviation_deg"]
    assert lo < 0 <= deg.min() and deg.max() < 10 < hi  # 8.2 deg: labelled 0 and 10
    lo, hi = ranges["plots/rcm_error_mm"]
    assert hi > m["config"]["health"]["max_rcm_error_mm"]  # the bound in view
    q = np.array([np.ravel(v) for _f, v in read_component(path, "/plots/joints_rad",
                                                         "Scalars:scalars")])
    lo, hi = ranges["plots/joints_rad"]
    assert lo < q.min() and q.max() < hi
    blueprint_of_layout(layout)  # a layout the viewer's blueprint is made of


@pytest.mark.slow
def test_the_demo_recording_stays_under_5_mb(demo):
    path, m = demo
    assert m["sim_time_s"] > 9.9  # the demo as it is, 10 s
    assert path.stat().st_size <= 5.0e6, path.stat().st_size  # 4.98 MB (docs/recording.md)


@pytest.mark.slow
def test_the_screenshot_script_draws_the_recording_in_the_real_viewer(demo, tmp_path):
    import shutil

    if shutil.which("Xvfb") is None and not os.environ.get("DISPLAY"):
        pytest.skip("no display server: apt-get install -y xvfb mesa-vulkan-drivers")
    path, _m = demo
    script = Path(__file__).resolve().parents[2] / "scripts" / "screenshot_recording.py"
    p = subprocess.run([sys.executable, str(script), str(path), "--out", str(tmp_path),
                        "--time", "4.5", "--settle", "3"], env=ENV, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr[-3000:]
    from PIL import Image

    shots = sorted(tmp_path.glob("recording_*.png"))
    assert [s.name for s in shots] == ["recording_close.png", "recording_diagnostics.png",
                                       "recording_overview.png", "recording_scenario.png"]
    pixels = [np.asarray(Image.open(s).convert("RGB"), float) for s in shots]
    for px in pixels:
        assert px.shape[1] >= 1200 and px.std() > 20  # a drawn layout, not a blank window
    assert np.abs(pixels[0] - pixels[1]).mean() > 1.0  # other tabs shown: other pictures
