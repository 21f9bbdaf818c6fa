"""``controller.feedforward = "prediction"``: the camera twist that cancels the ROI motion the
surface estimate predicts (lapservo.loop.prediction; issue 20, item 4)."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.camera import world_to_camera
from lapservo.errors import ConfigError
from lapservo.geometry import integrate_twist, look_at, so3_exp
from lapservo.loop import ClosedLoop, run_closed_loop
from lapservo.loop.prediction import prediction_twist
from lapservo.trocar import rcm_twist_basis
from tests.loop.conftest import make_cfg

DT = 1 / 30


def _scene(seed: int = 0):
    rng = np.random.default_rng(seed)
    V = rng.uniform(-0.03, 0.03, (60, 3)) * [1, 1, 0.3] + [0, 0, 0.0]
    T = look_at(np.array([0.01, -0.02, 0.12]), np.zeros(3), up=np.array([0.0, 1.0, 0.0]))
    return V, T


def _image_motion(V, V_next, T, T_next):
    """RMS motion (normalized units) of the points from (V, T) to (V_next, T_next)."""
    P, Pn = world_to_camera(T, V), world_to_camera(T_next, V_next)
    d = Pn[:, :2] / Pn[:, 2:] - P[:, :2] / P[:, 2:]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


@pytest.mark.parametrize("rcm", [False, True])
def test_the_feed_forward_cancels_the_predicted_image_motion(rcm):
    """A moving organ (8 mm/s translation and 5 deg/s rotation about its centre) watched by a
    camera that moves by the feed-forward twist over the frame: the points stay still in the
    image to second order (a twist from the 4 trocar-feasible ones: 3-D translation of the
    surface is followed, the rest is least squares)."""
    V, T = _scene()
    R = so3_exp(np.radians([1.0, -3.0, 4.0]) * DT)
    V_next = (V - V.mean(0)) @ R.T + V.mean(0) + np.array([0.008, -0.004, 0.005]) * DT
    idx = np.arange(len(V))
    B = rcm_twist_basis(T, np.array([0.0, 0.0, 0.3]), T[:3, 2]) if rcm else None
    v = prediction_twist(V, V_next, idx, T, B, DT)
    still = _image_motion(V, V_next, T, T)
    moved = _image_motion(V, V_next, T, integrate_twist(T, v, DT))
    assert still > 1e-4
    assert moved < (0.01 if not rcm else 0.1) * still, (moved, still)
    if B is not None:  # within the feasible twists
        a = np.linalg.lstsq(B, v, rcond=None)[0]
        np.testing.assert_allclose(B @ a, v, atol=1e-12)


def test_no_prediction_or_too_few_points_gives_no_feed_forward():
    V, T = _scene()
    assert not prediction_twist(V, None, np.arange(60), T, None, DT).any()
    assert not prediction_twist(V, V + 1e-3, np.arange(3), T, None, DT).any()


def test_the_prediction_feed_forward_needs_an_estimator():
    with pytest.raises(ConfigError, match=r"controller\.feedforward.*estimator\.name"):
        ClosedLoop(make_cfg(0.2, "controller.feedforward='prediction'"))


def _roi_err(*sets: str) -> float:
    cfg = make_cfg(3.0, "tracker.kind='truth'", "estimator.name='deform'",
                   "breathing.amplitude_m=0.015", "breathing.rate_hz=0.3", *sets)
    s = run_closed_loop(cfg, None).series
    return float(np.nanmean(s["roi_view_error_px"][30:]))


@pytest.mark.slow
def test_the_prediction_feed_forward_lowers_the_roi_error_under_fast_breathing():
    """Same scene and seed, with and without the feed-forward (thesis controller, tracked
    features): the prediction removes most of the lag behind 15 mm, 0.3 Hz breathing."""
    without = _roi_err()
    with_ff = _roi_err("controller.feedforward='prediction'")
    assert with_ff < 0.6 * without, (with_ff, without)
