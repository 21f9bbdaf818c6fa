"""The recording's pure parts: the event log's timing and transitions, the ROI's outline on a
mesh, the projection of the outline, the error arrows, the summary document, the layout's
one unit per plot."""

from __future__ import annotations

import numpy as np

from lapservo.camera import PinholeCamera
from lapservo.recording_blueprint import PANELS
from lapservo.recording_events import EventLog, summary_markdown
from lapservo.recording_overlays import boundary_loops, error_arrows, project_px, strips_of
from lapservo.run_config import HealthSection

DT = 1 / 30


def _metrics(vis=0.9, rcm=0.1, pose=1.0):
    return {"roi_visible_fraction": vis, "rcm_error_mm": rcm, "pose_deviation_mm": pose}


def _run(log, frames):
    """frame index -> events, for frames of (metrics, case)."""
    return {k: log.frame(k * DT, m, case, "no triangles") for k, (m, case) in enumerate(frames)}


def test_scheduled_events_fire_at_the_first_frame_at_their_time():
    log = EventLog([(2.0, "onset"), (3.5, "hold")], HealthSection(), DT)
    ev = _run(log, [(_metrics(), "ok")] * 120)
    at = {text: k for k, e in ev.items() for _lvl, text in e}
    assert at == {"onset": 60, "hold": 105}  # 2.0 s and 3.5 s at 30 fps


def test_view_lost_and_regained_and_the_health_bound_once():
    h = HealthSection(min_roi_visible_fraction=0.3, max_view_lost_s=0.5)
    log = EventLog([], h, DT)
    frames = [(_metrics(0.9), "ok")] * 10 + [(_metrics(0.1), "ok")] * 20 + [(_metrics(0.8), "ok")]
    ev = _run(log, frames)
    texts = [(k, lvl, t) for k, e in ev.items() for lvl, t in e]
    assert texts[0][:2] == (10, "WARN") and "view of the ROI lost" in texts[0][2]
    # lost for more than 0.5 s after 16 frames: once
    bound = [k for k, _lvl, t in texts if "health.max_view_lost_s" in t]
    assert bound == [25]
    assert texts[-1][0] == 30 and "regained" in texts[-1][2]
    # NaN visibility (no ROI in view) counts as lost
    log2 = EventLog([], h, DT)
    assert "lost" in log2.frame(0.0, _metrics(float("nan")), "ok", None)[0][1]


def test_fallbacks_and_bound_excursions_are_logged_per_excursion():
    h = HealthSection(max_rcm_error_mm=1.0)
    log = EventLog([], h, DT)
    frames = [(_metrics(rcm=0.2), "ok"), (_metrics(rcm=1.5), "fallback"),
              (_metrics(rcm=1.6), "fallback"), (_metrics(rcm=0.5), "ok"), (_metrics(rcm=2.0), "ok")]
    ev = _run(log, frames)
    assert ev[0] == []
    assert ("WARN", "controller fallback (no feedback): no triangles") in ev[1]
    assert any("rcm_error_mm 1.50 mm > health.max_rcm_error_mm = 1.0 mm" in t for _l, t in ev[1])
    assert ev[2] == []  # the same excursion: nothing new
    assert ("INFO", "controller feedback resumed") in ev[3]
    assert any("back under" in t for _l, t in ev[3])
    assert any("rcm_error_mm 2.00" in t for _l, t in ev[4])  # a second excursion


def test_instruments_entering_and_leaving():
    log = EventLog([], HealthSection(), DT)
    seq = [False, True, True, False]
    ev = [log.frame(k * DT, _metrics(), "ok", None, {"probe": s}) for k, s in enumerate(seq)]
    assert ev[0] == [] and ev[1] == [("INFO", "instrument probe enters")]
    assert ev[2] == [] and ev[3] == [("INFO", "instrument probe leaves")]


def _grid(n=6):
    """An n x n vertex grid in the z = 0 plane (1 cm spacing), two triangles a cell."""
    x, y = np.meshgrid(np.arange(n) * 0.01, np.arange(n) * 0.01)
    V = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    F = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
            F += [[a, b, d], [a, d, c]]
    return V, np.array(F)


def test_the_roi_outline_is_the_closed_boundary_of_its_triangles():
    V, F = _grid(6)
    ij = np.c_[np.arange(36) // 6, np.arange(36) % 6]
    roi = ((ij >= 1) & (ij <= 4)).all(axis=1)  # a 4 x 4 block of vertices: 3 x 3 cells
    loops = boundary_loops(F, roi)
    assert len(loops) == 1
    loop = loops[0]
    assert loop[0] == loop[-1] and len(loop) == 12 + 1  # the 12 vertices round a 4 x 4 block
    ring = set(loop[:-1].tolist())
    inner = {i * 6 + j for i in (2, 3) for j in (2, 3)}
    assert ring == set(np.flatnonzero(roi).tolist()) - inner
    steps = np.linalg.norm(np.diff(V[loop], axis=0), axis=1)
    assert np.allclose(steps, 0.01)  # neighbours along the outline, no jump across
    assert boundary_loops(F, np.zeros(36, bool)) == []


def test_projection_matches_the_camera_and_cuts_behind_it():
    cam = PinholeCamera.from_focal(320, 240, 300.0)
    T = np.eye(4)
    T[:3, 3] = [0.01, -0.02, -0.1]
    rng = np.random.default_rng(0)
    P = rng.uniform(-0.03, 0.03, (20, 3))  # 7-13 cm in front of the camera
    uv = project_px(P, T, cam.fx, cam.fy, cam.cx, cam.cy)
    np.testing.assert_allclose(uv, cam.project(P - T[:3, 3]), atol=1e-9)
    P[5, 2] = -0.2  # behind the camera: the strip breaks there
    uv = project_px(P, T, cam.fx, cam.fy, cam.cx, cam.cy)
    assert np.isnan(uv[5]).all()
    strips = strips_of(uv)
    assert [len(s) for s in strips] == [5, 14]


def test_error_arrows_go_from_tracked_to_reference_of_the_kept_vertices():
    a = np.array([[10.0, 10.0], [20.0, 20.0], [np.nan, 1.0], [5.0, 5.0]])
    b = np.array([[12.0, 9.0], [20.0, 25.0], [3.0, 3.0], [6.0, 6.0]])
    o, v = error_arrows(a, b, np.array([True, True, True, False]))
    np.testing.assert_allclose(o, [[10, 10], [20, 20]])
    np.testing.assert_allclose(v, [[2, -1], [0, 5]])


def test_summary_names_the_status_warnings_metrics_and_scenario():
    doc = {"scene": "demo", "controller": "thesis", "tracker": "klt", "status": "degraded",
           "warnings": ["RCM (trocar) error reached 1.2 mm"], "frames": 300, "seed": 0,
           "roi_view_error_px": {"mean": 3.25, "p95": 7.5, "max": 9.0, "n": 300}}
    md = summary_markdown(doc, {"retraction": "22 mm at 2.0 s"}, {"max_rcm_error_mm": 1.0})
    assert "**status: degraded**" in md and "- RCM (trocar) error reached 1.2 mm" in md
    assert "| roi_view_error_px [px] | 3.25 | 7.5 | 9 | 300 |" in md
    assert "- retraction: 22 mm at 2.0 s" in md and "- max_rcm_error_mm = 1" in md


def test_every_plot_panel_names_its_one_unit():
    origins = [o for _tab, o, _title, _unit in PANELS]
    assert len(set(origins)) == len(origins)
    for _tab, origin, title, unit in PANELS:
        assert origin.endswith("_" + unit), (origin, unit)
        shown = {"mm_s": "mm/s", "deg_s": "deg/s", "fraction": "1", "flag": "0/1"}.get(unit, unit)
        assert title.endswith(f"[{shown}]"), (title, unit)


def test_the_screenshot_script_skips_where_no_display_can_start(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "scripts" / "screenshot_recording.py"
    rrd = tmp_path / "r.rrd"
    rrd.write_bytes(b"")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["PATH"] = str(tmp_path)  # no Xvfb on it
    p = subprocess.run([sys.executable, str(script), str(rrd), "--out", str(tmp_path / "img")],
                       env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("screenshot_recording: skipped: no $DISPLAY and no Xvfb")
    assert not (tmp_path / "img").exists()


def _tiny_recording(path, k_offset: float) -> None:
    """A small recording as RunRecorder writes one: a series, an image's marks, events."""
    from lapservo.recording import RunRecorder

    rec = RunRecorder(path, path.stem, flush_every_s=0.5)
    F = np.array([[0, 1, 2]], np.uint32)
    rec.log_static(F, np.zeros(3), np.zeros((3, 3)), 64, 48, 50.0)
    rec.log_series_names({"twist_mm_s": ["vx", "vy", "vz"]})
    rec.log_constants("plots/rcm_error_mm/health_bound", 1.0, 20, DT, "bound")
    uv = np.arange(10.0).reshape(5, 2)
    for k in range(20):
        rec.log_frame(k, k * DT, None, np.eye(4), None, uv, np.ones(5, bool), uv + 1, uv, None,
                      None, {"rcm_error_mm": k + k_offset, "twist_mm_s": [k, 0.0, -k]})
        rec.log_events([("INFO", f"frame {k}")] if k == 7 else [])
    rec.close()


def test_merge_recordings_overlays_every_run_under_its_name(tmp_path):
    import csv

    from lapservo.recording_compare import merge_recordings, sweep_recordings
    from lapservo.recording_read import read_component, read_rows, read_static

    for i, name in enumerate(("r0", "r1")):
        (tmp_path / "runs" / name).mkdir(parents=True)
        _tiny_recording(tmp_path / "runs" / name / "recording.rrd", 100.0 * i)
    with open(tmp_path / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["scene", "controller", "seed", "variant", "run_id", "run_dir"])
        w.writeheader()
        w.writerow(dict(scene="s", controller="thesis", seed=3, variant="none", run_id="r0",
                        run_dir="elsewhere/r0"))
        w.writerow(dict(scene="s", controller="stacked", seed=3, variant="none", run_id="r1",
                        run_dir="elsewhere/r1"))
        w.writerow(dict(scene="s", controller="thesis", seed=4, variant="none", run_id="rX",
                        run_dir="x"))
    runs = sweep_recordings(tmp_path, seed=3)
    assert runs == {"thesis": tmp_path / "runs/r0/recording.rrd",
                    "stacked": tmp_path / "runs/r1/recording.rrd"}
    out = tmp_path / "cmp.rrd"
    copied = merge_recordings(runs, out, image_size=(64, 48))
    assert set(copied) == {"thesis", "stacked"} and not list(tmp_path.glob(".cmp.rrd.tmp-*"))
    rows = read_rows(out)
    for name, off in (("thesis", 0.0), ("stacked", 100.0)):
        vals = [np.ravel(v)[0] for _f, v in read_component(out, f"/plots/rcm_error_mm/{name}",
                                                            "Scalars:scalars")]
        assert vals == [k + off for k in range(20)]
        assert read_static(out, f"/plots/rcm_error_mm/{name}", "SeriesLines:names")[-1] == [name]
        assert read_static(out, f"/plots/twist_mm_s/{name}", "SeriesLines:names")[-1] == [
            f"{name} vx", f"{name} vy", f"{name} vz"]
        assert rows[f"/scope/{name}/tracked"] == 20 and rows[f"/events/{name}"] == 1
    assert rows["/plots/rcm_error_mm/health_bound"] == 2  # once, from the first run
    assert "/plots/rcm_error_mm/health_bound/stacked" not in rows


def test_error_colours_run_white_blue_red():
    from lapservo.recording_style import error_colors

    c = error_colors(np.array([0.0, 2.5, 5.0, 7.5, 10.0, 30.0, np.nan]))
    assert c[0].tolist() == [235, 235, 245] and c[2].tolist() == [40, 90, 255]
    assert c[4].tolist() == c[5].tolist() == c[6].tolist() == [230, 30, 30]
    assert c[1, 1] == round((235 + 90) / 2) and c[3, 1] == round((90 + 30) / 2)
    assert np.all(np.diff(error_colors(np.linspace(0, 10, 50))[:, 1].astype(int)) <= 0)


def test_segments_are_cut_at_the_image_border():
    from lapservo.recording_overlays import clip_segments

    size = (100, 80)
    a = np.array([[-10, 40], [50, 40], [-5, -5], [20, 90], [10, 10], [0, -20], [np.nan, 1]])
    b = np.array([[50, 40], [60, 50], [-1, -1], [30, 100], [120, 60], [0, 100], [5, 5]])
    a2, b2, keep = clip_segments(a, b, size)
    assert keep.tolist() == [True, True, False, False, True, True, False]
    np.testing.assert_allclose(np.r_[a2[0], b2[0]], [0, 40, 50, 40])
    np.testing.assert_allclose(np.r_[a2[1], b2[1]], [50, 40, 60, 50])  # inside: as it was
    np.testing.assert_allclose(b2[4], [100, 10 + 50 * 90 / 110])  # on the line, at x = W
    np.testing.assert_allclose(np.r_[a2[5], b2[5]], [0, 0, 0, 80])  # along the border
    # every kept end is inside, on the original segment
    for i in np.flatnonzero(keep):
        for p in (a2[i], b2[i]):
            assert 0 <= p[0] <= 100 and 0 <= p[1] <= 80
            d, e = b[i] - a[i], p - a[i]
            assert abs(d[0] * e[1] - d[1] * e[0]) < 1e-6


def test_strips_triangles_and_arrows_are_cut_to_the_image():
    from lapservo.recording_overlays import clip_arrows, clip_strip, clip_triangles, inside_image

    size = (100, 80)
    strips = clip_strip(np.array([[-10, 40], [50, 40], [60, 50], [150, 50], [150, 60],
                                  [50, 60]]), size)  # leaves at x = 100, comes back
    assert len(strips) == 2
    np.testing.assert_allclose(strips[0], [[0, 40], [50, 40], [60, 50], [100, 50]])
    np.testing.assert_allclose(strips[1], [[100, 60], [50, 60]])
    assert clip_strip(np.array([[200, 10], [300, 10]]), size) == []
    tri = np.array([[[10, 10], [20, 10], [10, 20]], [[90, 10], [120, 10], [90, 20]],
                    [[200, 10], [220, 10], [200, 20]]], float)
    col = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]], np.uint8)
    s, c = clip_triangles(tri, col, size)
    assert s.shape[1:] == (4, 2) and s.dtype == np.float32  # one array: the fast path
    np.testing.assert_allclose(s[0], [[10, 10], [20, 10], [10, 20], [10, 10]])  # inside: whole
    assert c.tolist()[0] == [1, 2, 3] and all(x == [4, 5, 6] for x in c.tolist()[1:])
    assert inside_image(s.reshape(-1, 2), size).all()  # the outside triangle is gone
    o, v = clip_arrows(np.array([[10, 10], [-1, 5], [90, 10]]),
                       np.array([[5, 5], [3, 3], [20, 0]]), size)
    np.testing.assert_allclose(o, [[10, 10], [90, 10]])  # an origin outside: no arrow
    np.testing.assert_allclose(v, [[5, 5], [10, 0]])  # the tip cut at x = 100


def test_a_plots_range_ends_on_ticks_the_viewer_labels():
    from lapservo.recording_blueprint import nice_range

    def ticks(r):  # the multiples of the range's power of ten inside it
        lo, hi = r
        d = 10.0 ** np.floor(np.log10(max(-lo, hi)))
        return [k * d for k in range(int(np.ceil(lo / d)), int(np.floor(hi / d)) + 1)]

    for lo, hi in ((0, 8.2), (0, 40), (0, 0.48), (0, 197), (0, 1), (-5, 22), (-2.5, 2.4),
                   (0.1, 0.13), (0, 300), (-15.2, 9.1)):
        r = nice_range(lo, hi)
        assert r[0] < min(lo, 0) and r[1] > hi  # the data and 0 inside, with room
        t = ticks(r)
        assert len(t) >= 2  # at least two labelled ticks
        # few enough to be far apart: up to 4 steps a side (the joints' -3 ... 4 in a tall plot)
        assert len(t) <= (5 if lo >= 0 else 9), (lo, hi, t)
        assert (r[1] - r[0]) <= 1.2 * 10.0 ** np.ceil(np.log10(max(-lo, hi))) * 2
    assert nice_range(0, 0) is None and nice_range(0, np.inf) is None


def test_each_plots_title_keys_its_series_colours():
    import rerun.blueprint as rrb  # noqa: F401 - the blueprint's titles

    from lapservo.recording_blueprint import plot_tabs
    from lapservo.recording_style import (
        SERIES,
        SERIES_RGB,
        run_colors,
        run_key,
        series_colors,
        series_key,
    )

    assert series_key("twist_mm_s") == "blue: vx, orange: vy, green: vz"
    assert series_key("pose_deviation_mm") == "red: health bound (max)"  # one series: its bound
    assert series_key("pose_deviation_deg") == ""
    # a panel's child entities take the next colours: all, ROI, ROI untracked
    assert [series_colors(f"estimate_error_mm/{k}")[0] for k in ("all", "roi", "roi_untracked")
            ] == [SERIES_RGB["blue"], SERIES_RGB["orange"], SERIES_RGB["green"]]
    assert all(len(series_colors(k)) == len(v) for k, v in SERIES.items())
    assert plot_tabs(False) is not None and plot_tabs(True, runs=["a", "b"]) is not None
    assert run_key("rcm_error_mm", ["a", "b"]) == "blue: a, orange: b; red: health bound (max)"
    assert run_key("twist_mm_s", ["a"], ["vx", "vy"]) == "blue: a; dark to light: vx, vy"
    assert run_colors(1, 2)[0] == SERIES_RGB["orange"] and run_colors(1, 2)[1] != SERIES_RGB["orange"]
