"""Closed-loop controllers on a free camera over a (deforming) mesh, ground-truth measurements."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lapservo.camera import PinholeCamera, world_to_camera
from lapservo.control.servo import CONTROLLERS, ServoConfig, ServoMeasurement, servo_step
from lapservo.geometry import (
    grid_mesh,
    integrate_twist,
    look_at,
    pose_error,
    se3_exp,
    triangle_areas_2d,
)

CAM = PinholeCamera(320, 240, 45.0)


def setup(n=9):
    V, F = grid_mesh(n, 0.08)
    T_ref = look_at([0.0, 0.0, 0.1], [0, 0, 0], up=[0, 1, 0])
    uv0 = CAM.project(world_to_camera(T_ref, V))
    if np.median(triangle_areas_2d(uv0, F)) < 0:
        F = np.ascontiguousarray(F[:, ::-1])
    return V, F, T_ref


def measure(T, T_ref, V_now, V_rest, F, roi=None):
    P = world_to_camera(T, V_now)
    P0 = world_to_camera(T_ref, V_rest)
    uv0 = CAM.project(P0)
    return ServoMeasurement(
        uv_px=CAM.project(P),
        valid=np.ones(len(V_now), bool),
        Z_m=P[:, 2],
        uv_ref_px=uv0,
        Z_ref_m=P0[:, 2],
        faces=F,
        area_ref_px2=triangle_areas_2d(uv0, F),
        roi=roi,
    )


def run(cfg, T0, T_ref, V_now, V, F, steps=90, dt=1 / 30, roi=None):
    T = T0
    for _ in range(steps):
        out = servo_step(cfg, measure(T, T_ref, V_now, V, F, roi), CAM)
        T = integrate_twist(T, out.twist, dt)
    return T, out


@pytest.mark.parametrize("name", [c for c in CONTROLLERS if c != "open_loop"])
@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
def test_every_controller_removes_rigid_drift(name, interaction):
    V, F, T_ref = setup()
    T0 = T_ref @ se3_exp(np.array([0.004, -0.003, 0.006, 0.03, -0.02, 0.05]))
    T, out = run(ServoConfig(name=name, gain=3.0, interaction=interaction), T0, T_ref, V, V, F)
    dt, dr = pose_error(T, T_ref)
    assert dt < 1e-4 and dr < 1e-3, (dt, dr)
    assert out.n_triangles == len(F)


def test_open_loop_keeps_the_drift():
    V, F, T_ref = setup()
    T0 = T_ref @ se3_exp(np.array([0.004, 0.0, 0.0, 0.0, 0.0, 0.0]))
    T, out = run(ServoConfig(name="open_loop"), T0, T_ref, V, V, F, steps=10)
    assert out.case == "open_loop" and pose_error(T, T0)[0] == 0.0


def test_thesis_controller_beats_stacked_on_the_deformed_region():
    V, F, T_ref = setup(11)
    bump = np.exp(-((V[:, 0] - 0.02) ** 2 + V[:, 1] ** 2) / (2 * 0.012**2))
    V_def = V.copy()
    V_def[:, 2] += 0.012 * bump
    V_def[:, 1] += 0.006 * bump
    region = bump > 0.5
    roi = np.where(region[F].all(axis=1), 4.0, 1.0)

    def region_err(T):
        m = measure(T, T_ref, V_def, V, F)
        return float(np.sqrt(np.mean(np.sum((m.uv_px - m.uv_ref_px)[region] ** 2, axis=1))))

    T_st, _ = run(ServoConfig(name="stacked"), T_ref, T_ref, V_def, V, F)
    T_th, out = run(ServoConfig(name="thesis"), T_ref, T_ref, V_def, V, F, roi=roi)
    e_open, e_st, e_th = region_err(T_ref), region_err(T_st), region_err(T_th)
    assert out.case == "full_column"
    assert e_th < 0.5 * e_open and e_th < e_st, (e_open, e_st, e_th)


def test_fallback_when_too_few_triangles_are_valid():
    V, F, T_ref = setup(4)
    m = measure(T_ref @ se3_exp(np.full(6, 0.01)), T_ref, V, V, F)
    m.valid[:] = False
    m.valid[:3] = True  # at most one triangle left
    out = servo_step(ServoConfig(name="thesis", min_triangles=2), m, CAM)
    assert out.case == "fallback" and np.all(out.twist == 0)


def test_bad_controller_config():
    with pytest.raises(ValueError, match="not a controller"):
        ServoConfig(name="magic")
    with pytest.raises(ValueError, match="interaction"):
        ServoConfig(interaction="both")


def test_area_smoothing_reduces_noise_in_the_thesis_weights():
    V, F, T_ref = setup(9)
    rng = np.random.default_rng(0)
    cfg_raw = ServoConfig(name="thesis", weight_smoothing=0.0)
    cfg_s = ServoConfig(name="thesis", weight_smoothing=0.9)
    state: dict = {}
    w_raw, w_s = [], []
    for _ in range(60):
        m = measure(T_ref, T_ref, V, V, F)  # no deformation: ideal weights are the floor
        m = dataclasses.replace(m, uv_px=m.uv_px + rng.normal(0.0, 1.0, m.uv_px.shape))
        w_raw.append(servo_step(cfg_raw, m, CAM).weights)
        w_s.append(servo_step(cfg_s, m, CAM, state=state).weights)
    excess_raw = np.mean(w_raw[-20:]) - cfg_raw.thesis_floor_px2
    excess_s = np.mean(w_s[-20:]) - cfg_s.thesis_floor_px2
    assert excess_s < 0.5 * excess_raw  # smoothing the areas removes most of the noise bias
    with pytest.raises(ValueError, match="weight_smoothing"):
        ServoConfig(weight_smoothing=1.0)
