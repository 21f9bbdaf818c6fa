"""Every built-in controller, with the trocar's feasible-twist basis, drives a kinematic camera
through the trocar back to its reference view: the image error falls, the twist stays in the
basis (the shaft keeps passing through the trocar), and the deformation controller's area
low-pass does what it says. (Issue 21: with the basis, the averaged and deformation
controllers' sign or basis slips survived every test.)"""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.camera import PinholeCamera, world_to_camera
from lapservo.control.config import ControllerConfig
from lapservo.control.controllers import Measurement, make_controller
from lapservo.geometry import grid_mesh, look_at, se3_exp, triangle_areas_2d
from lapservo.trocar import rcm_twist_basis

CAM = PinholeCamera(320, 240, 60.0)
TROCAR = np.array([0.0, 0.0, 0.45])


def _view():
    """A 7 x 7 grid 0.3 m below a camera whose shaft (optical axis) passes the trocar 0.15 m
    behind it; the reference pose T_ref, and a start pose moved by feasible twists."""
    V, F = grid_mesh(7, 0.16)
    T_ref = look_at(TROCAR - np.array([0.0, 0.0, 0.15]), [0.0, 0.0, -0.2], up=[0, 1, 0])
    uv = CAM.project(world_to_camera(T_ref, V))
    if np.median(triangle_areas_2d(uv, F)) < 0:
        F = F[:, ::-1]
    return V, F, T_ref


def _basis(T):
    axis = T[:3, :3][:, 2]  # the shaft is the optical axis here (a 0 deg scope)
    return rcm_twist_basis(T, TROCAR, axis)


def _measure(T, T_ref, V, F, roi):
    P, P_ref = world_to_camera(T, V), world_to_camera(T_ref, V)
    uv, uv_ref = CAM.project(P), CAM.project(P_ref)
    return Measurement(
        uv_px=uv, valid=np.ones(len(V), bool), Z_m=P[:, 2], uv_ref_px=uv_ref, Z_ref_m=P_ref[:, 2],
        faces=F, area_ref_px2=triangle_areas_2d(uv_ref, F), roi=roi, camera=CAM, basis=_basis(T),
        dt_s=1 / 30,
    )


def _start_pose(T_ref):
    """T_ref turned about the trocar (0.06, -0.05, 0.08 rad as a rotation vector) and inserted
    10 mm: a pose the shaft reaches exactly."""
    from lapservo.geometry import so3_exp

    R = so3_exp(np.array([0.06, -0.05, 0.08]))
    T = np.eye(4)
    T[:3, :3] = R @ T_ref[:3, :3]
    T[:3, 3] = TROCAR + R @ (T_ref[:3, 3] - TROCAR)
    T[:3, 3] += 0.01 * T[:3, 2]
    assert _shaft_miss_m(T) < 1e-12
    return T


def _shaft_miss_m(T):
    d = TROCAR - T[:3, 3]
    a = T[:3, :3][:, 2]
    return float(np.linalg.norm(d - (d @ a) * a))


@pytest.mark.parametrize("name", ["stacked", "thesis", "averaged", "deformation"])
def test_each_controller_with_the_trocar_basis_returns_to_the_reference_view(name):
    V, F, T_ref = _view()
    T = _start_pose(T_ref)
    ctrl = make_controller(name, ControllerConfig(name=name, gain=3.0))
    ctrl.reset()
    roi = np.ones(len(F))
    errs = []
    for _ in range(150):
        m = _measure(T, T_ref, V, F, roi)
        errs.append(float(np.sqrt(np.mean(np.sum((m.uv_px - m.uv_ref_px) ** 2, axis=1)))))
        out = ctrl.compute(m)
        B = m.basis
        # the twist is a combination of the feasible twists (least squares residual ~ 0)
        coef = np.linalg.lstsq(B, out.twist, rcond=None)[0]
        np.testing.assert_allclose(B @ coef, out.twist, atol=1e-12)
        T = T @ se3_exp(out.twist / 30.0)
        assert _shaft_miss_m(T) < 5e-4  # the shaft stays through the trocar (0.5 mm)
    assert errs[0] > 20.0  # a real start error (px)
    assert errs[-1] < 0.02 * errs[0], (name, errs[0], errs[-1])
    assert all(b <= a * 1.02 + 1e-9 for a, b in zip(errs, errs[1:], strict=False))  # monotone


def test_the_area_low_pass_smooths_the_deformation_weights_and_restarts_unused_triangles():
    """``controller.weight_smoothing`` = alpha: the area a triangle's weight sees is
    alpha * last + (1 - alpha) * now; a triangle not usable last frame restarts from now."""
    V, F, T_ref = _view()
    cfg = ControllerConfig(name="deformation", weight_smoothing=0.8, deformation_floor=0.0)
    ctrl = make_controller("deformation", cfg)
    m0 = _measure(T_ref, T_ref, V, F, np.ones(len(F)))
    a0 = m0.area_ref_px2
    # frame 1: no deformation; frame 2: every triangle's area doubles (points scaled about the
    # image centre), so the raw ratio weight |a - a0| / a0 jumps to 1
    ctrl.compute(m0)
    c = np.array([CAM.width - 1, CAM.height - 1]) / 2
    scaled = (m0.uv_px - c) * np.sqrt(2.0) + c
    m1 = Measurement(**{**m0.__dict__, "uv_px": scaled})
    out = ctrl.compute(m1)
    # smoothed area 0.8 * a0 + 0.2 * 2 a0 = 1.2 a0: the weight is 0.2, not 1
    np.testing.assert_allclose(out.weights[out.used], 0.2, rtol=1e-9)
    # without smoothing the weight is the raw ratio 1
    raw = make_controller("deformation", ControllerConfig(name="deformation",
                                                          weight_smoothing=0.0,
                                                          deformation_floor=0.0))
    raw.compute(m0)
    np.testing.assert_allclose(raw.compute(m1).weights[out.used], 1.0, rtol=1e-9)
    # a triangle unusable in the last frame (a vertex invalid) restarts from its current area
    valid = np.ones(len(V), bool)
    valid[F[0, 0]] = False
    lost = np.flatnonzero((F == F[0, 0]).any(axis=1))
    ctrl2 = make_controller("deformation", cfg)
    ctrl2.compute(Measurement(**{**m0.__dict__, "valid": valid}))
    out2 = ctrl2.compute(m1)
    np.testing.assert_allclose(out2.weights[lost], 1.0, rtol=1e-9)
    keep = np.setdiff1d(np.arange(len(F)), lost)
    np.testing.assert_allclose(out2.weights[keep], 0.2, rtol=1e-9)
    assert a0.min() > 1.0
