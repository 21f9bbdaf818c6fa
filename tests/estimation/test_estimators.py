"""Each estimator recovers a known synthetic deformation of the project's liver mesh.

The cases (tests/estimation/estimation_cases.py): the generated 1,500-vertex liver, a camera 120 mm from
the region of interest at 320x240 (fovy 45 deg), 80 tracked visible vertices; the error is the
RMS 3-D error over the visible vertices that are not tracked (~230). Bounds (mm) are stated
per test; the rest model's error on the same cases is 8-10 mm.
"""

from __future__ import annotations

import numpy as np
import pytest
from estimation_cases import CAMERA, frame, make_case, rms_mm

from lapservo.estimation import DeformConfig, DeformEstimator, make_estimator

CASES = {}


def case(kind: str):
    if kind not in CASES:
        CASES[kind] = make_case(kind, with_depth=True)
    return CASES[kind]


def run(name: str, c, frames: int = 20, noise_px: float = 0.0, seed: int = 0, depth=True, est=None):
    est = est or make_estimator(name)
    est.reset(c.rest, CAMERA)
    rng = np.random.default_rng(seed)
    for k in range(frames):
        uv = c.uv + rng.normal(0, noise_px, c.uv.shape) if noise_px else None
        out = est.update(frame(c, k / 30, uv=uv, depth=depth))
    return out


def untracked_mm(out, c) -> float:
    return rms_mm(out.V_world_m[c.untracked], c.V_true[c.untracked])


def test_rigid_is_exact_on_rigid_motion():
    c = case("rigid")
    assert rms_mm(c.V_true, c.rest.V_world_m) > 5.0  # the motion is not small
    out = run("rigid", c, frames=1)
    assert np.abs(out.V_world_m - c.V_true).max() < 1e-6  # every vertex, metres


def test_deform_is_exact_on_rigid_motion_without_noise():
    out = run("deform", case("rigid"), frames=5)
    assert np.abs(out.V_world_m - case("rigid").V_true).max() < 1e-5


@pytest.mark.parametrize("kind", ["push", "bend", "push+bend"])
def test_deform_recovers_a_push_and_a_bend_within_4_mm(kind):
    c = case(kind)
    rest = untracked_mm(run("rest", c), c)
    rigid = untracked_mm(run("rigid", c), c)
    deform = untracked_mm(run("deform", c), c)
    assert rest > 7.0
    assert deform <= 4.0, (deform, rigid, rest)
    assert deform <= 0.4 * rest
    assert deform < rigid  # the modes add what a rigid motion cannot


@pytest.mark.parametrize("kind", ["push", "bend", "push+bend"])
def test_deform_depth_is_better_than_deform_and_within_1_5_mm(kind):
    c = case(kind)
    deform = untracked_mm(run("deform", c), c)
    deform_depth = untracked_mm(run("deform_depth", c), c)
    assert deform_depth <= 1.5
    assert deform_depth < 0.6 * deform


def test_deform_depth_without_a_depth_image_is_deform():
    c = case("push")
    a = run("deform", c)
    b = run("deform_depth", c, depth=False)
    assert np.allclose(a.V_world_m, b.V_world_m)


@pytest.mark.parametrize("noise_px", [1.0, 3.0])
def test_noise_robustness(noise_px):
    c = case("push+bend")
    rest = untracked_mm(run("rest", c), c)
    rigid_exact = untracked_mm(run("rigid", case("rigid"), noise_px=noise_px), case("rigid"))
    deform = untracked_mm(run("deform", c, frames=30, noise_px=noise_px), c)
    deform_depth = untracked_mm(run("deform_depth", c, frames=30, noise_px=noise_px), c)
    assert rigid_exact <= 0.4 * noise_px  # mm: a fraction of a pixel's footprint (~0.4 mm)
    assert deform <= 4.0 + 0.5 * noise_px, deform
    assert deform_depth <= 1.5 + 0.3 * noise_px, deform_depth
    assert deform < 0.5 * rest


def test_outliers_are_down_weighted_by_the_huber_loss():
    c = case("push")
    uv = c.uv.copy()
    uv[::10] += 25.0  # 8 wild tracks
    est = make_estimator("deform")
    est.reset(c.rest, CAMERA)
    for k in range(20):
        out = est.update(frame(c, k / 30, uv=uv))
    assert untracked_mm(out, c) <= 5.0


def test_visibility_and_projection_of_the_estimate():
    c = case("push+bend")
    out = run("deform", c)
    assert np.mean(out.visible == c.visible) > 0.97
    assert np.isfinite(out.uv_px[out.visible]).all()
    assert CAMERA.in_image(out.uv_px[out.visible]).all()
    # the projections of the tracked vertices follow the tracks (the regularised fit's
    # residual): sub-pixel RMS, a few pixels at most where the bend is sharpest
    res = np.linalg.norm(out.uv_px[c.ids] - c.uv, axis=1)
    assert np.sqrt(np.mean(res**2)) < 1.0 and res.max() < 3.0


def test_sigma_is_small_where_tracked_and_grows_away_from_the_tracks():
    c = case("push")
    out = run("deform", c)
    back = ~c.visible
    assert np.median(out.sigma_m[c.ids]) < 0.8 * np.median(out.sigma_m[back])
    assert np.all(out.sigma_m > 0)
    # calibrated to within a factor 3 on the untracked visible vertices
    err = np.linalg.norm(out.V_world_m - c.V_true, axis=1)[c.untracked]
    ratio = np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(out.sigma_m[c.untracked] ** 2))
    assert 1 / 3 < ratio < 3, ratio


def test_prediction_follows_a_constant_velocity_motion():
    from estimation_cases import rigid

    from lapservo.estimation.base import project_all

    c = case("rigid")
    est = make_estimator("deform")
    est.reset(c.rest, CAMERA)
    v = np.array([0.0, 0.03, 0.0])  # 30 mm/s: 1 mm per frame at 30 Hz
    for k in range(40):
        V = rigid(c.V_true, w=(0, 0, 0), t=v * k / 30)
        uv, _ = project_all(V[c.ids], c.T_world_cam, CAMERA)
        out = est.update(frame(c, k / 30, uv=uv))
    V_next = rigid(c.V_true, w=(0, 0, 0), t=v * 40 / 30)
    hold = rms_mm(out.V_world_m, V_next)
    pred = rms_mm(out.V_next_world_m, V_next)
    assert hold > 0.9  # holding the last estimate is 1 mm off
    assert pred < 0.1 * hold


def test_fewer_tracks_than_min_points_returns_the_prediction():
    c = case("push")
    est = make_estimator("deform")
    est.reset(c.rest, CAMERA)
    first = est.update(frame(c, 0.0))
    inp = frame(c, 1 / 30)
    from dataclasses import replace

    out = est.update(replace(inp, valid=np.zeros(len(c.ids), bool)))
    assert np.isfinite(out.V_world_m).all()
    assert rms_mm(out.V_world_m, first.V_world_m) < 1.0


def test_the_basis_resolution_is_the_estimator_s_own():
    c = case("push")
    e10 = DeformEstimator(DeformConfig(n_modes=10))
    e10.reset(c.rest, CAMERA)
    assert e10.basis.phi.shape == (1500, 10) and e10.model.P == 36
    e0 = DeformEstimator(DeformConfig(n_modes=0))  # no modes: a rigid fit with a Kalman prior
    out = run("deform", case("rigid"), est=e0, frames=5)
    assert np.abs(out.V_world_m - case("rigid").V_true).max() < 1e-5


@pytest.mark.parametrize("name", ["deform", "deform_depth"])
def test_the_tracks_noise_is_estimated_online_from_the_residuals(name):
    """sigma_px, the noise the fit whitens by, follows the tracks' true noise (the residuals'
    robust scale corrected for the parameters the pixels determine: without that correction
    3 px reads as 2.8), stays at the floor pixel_sigma_px without noise and is hardly moved by
    10 % wild tracks (+25 px); noise_tau_s = 0 keeps the configured value."""
    c = case("push+bend")

    def sigma_after(noise_px, wild=False, cfg=None):
        est = make_estimator(name) if cfg is None else type(make_estimator(name))(cfg)
        est.reset(c.rest, CAMERA)
        rng = np.random.default_rng(0)
        for k in range(60):
            uv = c.uv + rng.normal(0, noise_px, c.uv.shape)
            if wild:
                uv[::10] += 25.0
            est.update(frame(c, k / 30, uv=uv, depth=True))
        return est.sigma_px

    assert 2.9 <= sigma_after(3.0) <= 3.2
    assert 4.8 <= sigma_after(5.0) <= 5.4
    assert sigma_after(0.0) == 1.0  # the floor: the fit's residual scale (~0.5 px) is below it
    assert sigma_after(1.0, wild=True) < 1.4
    assert sigma_after(3.0, cfg=DeformConfig(noise_tau_s=0.0)) == 1.0


def test_whitening_by_the_estimated_noise_lowers_the_error_under_noise():
    c = case("push+bend")

    def err(cfg):
        est = DeformEstimator(cfg)
        est.reset(c.rest, CAMERA)
        rng = np.random.default_rng(1)
        e = []
        for k in range(60):
            out = est.update(frame(c, k / 30, uv=c.uv + rng.normal(0, 3.0, c.uv.shape)))
            e.append(untracked_mm(out, c) if k >= 20 else np.nan)
        return np.nanmean(e)

    adaptive, fixed = err(DeformConfig()), err(DeformConfig(noise_tau_s=0.0))
    assert adaptive < 0.95 * fixed, (adaptive, fixed)
