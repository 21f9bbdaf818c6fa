"""Behaviours of the frame metrics, the health check, the scenario draw and the noise model
that hand-made mutations of the code showed no test pinned (issue 21, "tests that do not catch
real bugs"). Each test names the slip it catches."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lapservo.loop.frame_metrics import tracked_metrics, view_metrics
from lapservo.loop.health import assess
from lapservo.run_config import HealthSection
from lapservo.tracking.base import TrackResult
from lapservo.tracking.noise import NoiseConfig, NoisyTracker, inject_noise


def _track_case():
    """8 tracked vertices: 0-3 in the ROI, 4-7 outside. Vertex 2 (ROI) is not seen now, vertex 3
    (ROI) not from the reference; vertex 5 is reported invalid, vertex 6 valid but hidden."""
    uv_ref = np.zeros((8, 2))
    uv_true = np.array([[3.0, 0], [0, 3.0], [100, 0], [0, 200], [10, 0], [0, 10], [10, 0], [0, 10]])
    vis_true = np.array([1, 1, 0, 1, 1, 1, 0, 1], bool)
    vis_ref = np.array([1, 1, 1, 0, 1, 1, 1, 1], bool)
    roi = np.array([1, 1, 1, 1, 0, 0, 0, 0], bool)
    valid = np.array([1, 1, 1, 1, 1, 0, 1, 1], bool)
    uv_tracked = uv_true + np.array([[1.0, 0]] * 8)
    uv_tracked[5] += 50.0  # an invalid point far off
    uv_tracked[6] += 70.0  # a valid point on a hidden vertex
    return uv_tracked, valid, uv_true, vis_true, uv_ref, vis_true & vis_ref, roi


def test_the_tracked_roi_error_covers_exactly_the_tracked_roi_vertices_seen_both_ways():
    """Slips caught: the ROI mask or the seen-both mask dropped, or 'or' for 'and'."""
    uv_tr, valid, uv_true, vis_true, uv_ref, both, roi = _track_case()
    m = tracked_metrics(uv_tr, valid, uv_true, vis_true, uv_ref, both, roi)
    assert m["roi_tracked_view_error_px"] == pytest.approx(3.0)  # vertices 0 and 1 only


def test_the_tracker_error_covers_valid_visible_points_and_the_valid_share_all_points():
    uv_tr, valid, uv_true, vis_true, uv_ref, both, roi = _track_case()
    m = tracked_metrics(uv_tr, valid, uv_true, vis_true, uv_ref, both, roi)
    assert m["tracker_error_px"] == pytest.approx(1.0)  # not 5 (invalid) nor 6 (hidden)
    assert m["tracker_valid_fraction"] == pytest.approx(7 / 8)


def test_the_view_errors_cover_the_vertices_seen_both_ways_and_the_roi_its_part():
    uv_true = np.array([[3.0, 0], [0, 4.0], [30, 40], [0, 0]])
    uv_ref = np.zeros((4, 2))
    vis_true = np.array([1, 1, 1, 0], bool)
    vis_ref = np.array([1, 1, 0, 1], bool)
    roi = np.array([1, 0, 1, 1], bool)
    v = view_metrics(uv_true, vis_true, uv_ref, vis_ref, roi)
    assert v["view_error_px"] == pytest.approx(np.sqrt((9 + 16) / 2))
    assert v["roi_view_error_px"] == pytest.approx(3.0)


def _series(n=300, **over):
    s = {"t_s": list(np.arange(n) / 30.0)}
    for k in ("rcm_error_mm", "pose_deviation_mm", "roi_view_error_px", "joint_limit_violation",
              "controller_fallback"):
        s[k] = [0.0] * n
    s["roi_visible_fraction"] = [1.0] * n
    s["tracker_valid_fraction"] = [1.0] * n
    for k in ("fb_vx_mm_s", "fb_vy_mm_s", "fb_vz_mm_s", "fb_wx_deg_s", "fb_wy_deg_s",
              "fb_wz_deg_s"):
        s[k] = [0.0] * n
    s.update(over)
    return s


def _burst(n, start, stop, amp=30.0):
    x = np.zeros(n)
    k = np.arange(start, stop)
    x[start:stop] = amp * np.sin(2 * np.pi * 3.0 * k / 30.0)
    return list(x)


def test_the_settle_window_ignores_a_start_transient_and_not_an_oscillation_after_it():
    """Slips caught: the settle window not applied, applied from the end, or in seconds for
    frames."""
    h, dt, n = HealthSection(settle_s=1.0), 1 / 30, 300
    # a large transient in the first second only: not an oscillation
    assert assess(_series(n, fb_vy_mm_s=_burst(n, 0, 30, amp=60.0)), dt, h) == []
    # the same oscillation after the window, for the rest of the run: flagged
    w = assess(_series(n, fb_vy_mm_s=_burst(n, 30, n)), dt, h)
    assert len(w) == 1 and "oscillation" in w[0] and "vy" in w[0]
    # a window of 0 s counts the start transient too (42 mm/s RMS over 30 of 300 frames: 13)
    w0 = assess(_series(n, fb_vy_mm_s=_burst(n, 0, 30, amp=60.0)), dt,
                dataclasses.replace(h, settle_s=0.0))
    assert len(w0) == 1 and "oscillation" in w0[0]
    # the angular bound is its own: 8 deg/s after the window breaks the 6 deg/s bound
    wa = assess(_series(n, fb_wz_deg_s=_burst(n, 30, n, amp=8.0 * np.sqrt(2))), dt, h)
    assert len(wa) == 1 and "wz" in wa[0] and "deg/s" in wa[0]


def test_dropout_without_pixel_noise_drops_points_and_leaves_the_others_exact():
    """Slips caught: the noise model applied only when sigma > 0, or dropout tied to noise."""
    uv = np.random.default_rng(1).uniform(0, 300, (400, 2))
    res = TrackResult(uv_px=uv, valid=np.ones(400, bool), confidence=np.ones(400),
                      vertex_ids=np.arange(400))
    out = inject_noise(res, NoiseConfig(sigma_px=0.0, dropout_prob=0.25, seed=0),
                       np.random.default_rng(0))
    assert 0.18 < 1.0 - out.valid.mean() < 0.32
    np.testing.assert_array_equal(out.uv_px, uv)  # no pixel moved
    assert (out.confidence[~out.valid] == 0).all() and (out.confidence[out.valid] == 1).all()


def test_a_tracker_section_with_dropout_only_is_wrapped_in_the_noise_model():
    from lapservo.tracking.config import TrackerConfig
    from lapservo.tracking.registry import make_tracker

    class Fixed:
        def register(self, frame, vertex_ids, uv0_px, mesh_faces=None, **kw):
            self.uv = np.asarray(uv0_px, float)

        def update(self, frame):
            n = len(self.uv)
            return TrackResult(self.uv.copy(), np.ones(n, bool), np.ones(n), np.arange(n))

    tr = make_tracker(Fixed(), dataclasses.replace(TrackerConfig(), dropout=0.5, pixel_noise_px=0.0))
    assert isinstance(tr, NoisyTracker)
    assert tr.config.dropout_prob == 0.5 and tr.config.sigma_px == 0.0
    uv0 = np.arange(200.0).reshape(100, 2)
    tr.register(None, np.arange(100), uv0)
    out = tr.update(None)
    assert 0.3 < out.valid.mean() < 0.7
    np.testing.assert_array_equal(out.uv_px, uv0)


def test_the_start_offsets_are_drawn_from_their_own_ranges():
    """Slips caught: one start range used for another (roll from tilt's, insertion from pan's)."""
    from lapservo.scenario import draw
    from tests.loop.conftest import make_cfg

    cfg = make_cfg(1.0)
    ranges = {"start_pan_deg": (1.0, 2.0), "start_tilt_deg": (3.0, 4.0),
              "start_roll_deg": (5.0, 6.0), "start_insertion_mm": (7.0, 8.0)}
    rnd = dataclasses.replace(cfg.randomize, enabled=True, **ranges)
    for seed in range(20):
        sc = draw(rnd, cfg, seed)
        for key, (lo, hi) in ranges.items():
            assert lo <= getattr(sc, key) <= hi, (seed, key, getattr(sc, key))
        pan, tilt, roll, ins = sc.start_offset
        assert (pan, tilt, roll, ins) == (sc.start_pan_deg, sc.start_tilt_deg,
                                          sc.start_roll_deg, sc.start_insertion_mm)
