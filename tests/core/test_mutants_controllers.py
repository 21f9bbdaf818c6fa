"""Behaviour of lapservo.control.controllers that its mutants changed unseen (docs/reliability.md,
"Mutation testing"): every field of every output (open loop, the two fallbacks, a solve), a
user's bare twist, the usable-triangle tests at their exact bounds, the ROI multipliers and the
visibility mask in the weights, the per-triangle mean with and without the trocar basis, and
``servo_step`` using the configuration it is given."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lapservo.camera import PinholeCamera, world_to_camera
from lapservo.control.config import ControllerConfig
from lapservo.control.controllers import (
    ControlOutput,
    Measurement,
    make_controller,
    servo_step,
    usable_triangles,
)
from lapservo.geometry import grid_mesh, look_at, se3_exp, triangle_areas_2d
from lapservo.plugins import PluginError
from lapservo.trocar import rcm_twist_basis

CAM = PinholeCamera(320, 240, 60.0)
TROCAR = np.array([0.0, 0.0, 0.45])


def _measure(roi=None, basis=False, deform=0.0):
    """A 5 x 5 grid seen from a pose 1 cm and a little rotation off its reference; ``deform``
    (m) pushes one corner of the grid (the triangles there change area)."""
    V, F = grid_mesh(5, 0.16)
    T_ref = look_at(TROCAR - np.array([0.0, 0.0, 0.15]), [0.0, 0.0, -0.2], up=[0, 1, 0])
    if np.median(triangle_areas_2d(CAM.project(world_to_camera(T_ref, V)), F)) < 0:
        F = F[:, ::-1]
    T = T_ref @ se3_exp(np.array([0.01, -0.005, 0.004, 0.02, -0.01, 0.015]))
    V_now = V.copy()
    V_now[np.argmax(V[:, 0] + V[:, 1]), :2] += deform
    P, P_ref = world_to_camera(T, V_now), world_to_camera(T_ref, V)
    uv, uv_ref = CAM.project(P), CAM.project(P_ref)
    B = rcm_twist_basis(T, TROCAR, T[:3, 2]) if basis else None
    return Measurement(uv_px=uv, valid=np.ones(len(V), bool), Z_m=P[:, 2], uv_ref_px=uv_ref,
                       Z_ref_m=P_ref[:, 2], faces=F, area_ref_px2=triangle_areas_2d(uv_ref, F),
                       roi=roi, camera=CAM, basis=B, dt_s=1 / 30)


def _ctl(name, **kw):
    return make_controller(name, ControllerConfig(name=name, **kw))


# ---------------------------------------------------------------- outputs

def test_a_bare_twist_from_a_users_controller_is_wrapped_with_empty_weights():
    out = ControlOutput.from_twist([1, 2, 3, 4, 5, 6], 4)
    assert out.case == "custom" and out.n_triangles == 0
    assert out.twist.dtype == np.float64 and out.twist.tolist() == [1, 2, 3, 4, 5, 6]
    assert out.weights.tolist() == [0.0] * 4 and out.used.dtype == bool and not out.used.any()
    assert out.used.shape == (4,) and out.info == {}
    for shaped in (np.arange(6.0).reshape(1, 6), np.arange(6.0).reshape(6, 1)):
        assert ControlOutput.from_twist(shaped, 2, case="mine").twist.tolist() == list(range(6))
    for bad in ([0.0] * 5, [0.0] * 7, [0.0] * 5 + [np.nan], [np.inf] + [0.0] * 5, None):
        with pytest.raises(ValueError, match=r"^a controller must return a finite \(6,\) twist "
                           r"or a ControlOutput, got"):
            ControlOutput.from_twist(bad, 2)


def test_open_loop_outputs_nothing_for_every_triangle():
    m = _measure()
    out = _ctl("open_loop").compute(m)
    T = len(m.faces)
    assert out.case == "open_loop" and out.n_triangles == 0 and out.twist.tolist() == [0.0] * 6
    assert out.weights.shape == (T,) and not out.weights.any()
    assert out.used.shape == (T,) and out.used.dtype == bool and not out.used.any()


def test_the_few_triangles_fallback_starts_below_the_minimum_and_says_so():
    m = _measure()
    n = int(usable_triangles(m, ControllerConfig().min_area_px2)[0].sum())
    assert _ctl("stacked", min_triangles=n).compute(m).case != "fallback"  # n is enough
    out = _ctl("stacked", min_triangles=n + 1).compute(m)
    assert out.case == "fallback" and out.info == {"reason": "few triangles"}
    assert out.twist.tolist() == [0.0] * 6 and out.n_triangles == n
    assert out.weights.shape == (len(m.faces),) and not out.weights.any()
    assert out.used.dtype == bool and int(out.used.sum()) == n


def test_a_rank_fallback_and_a_solve_report_their_rank_weights_and_mask():
    m = _measure(roi=np.zeros(len(_measure().faces)))  # every ROI multiplier 0: no rows
    out = _ctl("thesis").compute(m)
    used = usable_triangles(m, ControllerConfig().min_area_px2)[0]
    assert out.case == "fallback" and out.info == {"reason": "rank"}
    assert out.twist.tolist() == [0.0] * 6 and out.n_triangles == int(used.sum())
    assert out.weights.shape == (len(m.faces),) and not out.weights.any()
    assert (out.used == used).all()
    ok = _ctl("stacked", gain=2.0).compute(_measure())
    assert ok.case == "full_column" and ok.info == {"rank": 6}
    assert (ok.used == used).all() and ok.weights.tolist() == np.where(used, 1.0, 0.0).tolist()
    half = _ctl("stacked", gain=1.0).compute(_measure())
    np.testing.assert_allclose(ok.twist, 2.0 * half.twist, rtol=1e-12)  # the gain
    assert _ctl("stacked").cfg.name == "stacked" and type(make_controller("stacked")).__name__
    with pytest.raises(ValueError, match=r"^controller 'stacked' needs Measurement.camera$"):
        _ctl("stacked").compute(dataclasses.replace(_measure(), camera=None))


# ---------------------------------------------------------------- which triangles

def test_usable_triangles_exclude_areas_at_the_bound_and_vertices_at_or_behind_the_camera():
    m = _measure()
    a_ref = np.asarray(m.area_ref_px2)
    used, a = usable_triangles(m, 0.0)
    assert used.all()
    k = int(np.argmin(a_ref))
    # the reference area exactly at the bound (the current one above it): not usable
    bound = float(a_ref[k])
    if a[k] <= bound:
        pytest.skip("the smallest reference triangle is not larger now")  # pragma: no cover
    assert not usable_triangles(m, bound)[0][k]
    k2 = int(np.argmin(a))  # the current area exactly at the bound
    m2 = dataclasses.replace(m, area_ref_px2=np.maximum(a_ref, a[k2] + 1.0))
    assert not usable_triangles(m2, float(a[k2]))[0][k2]
    for z in (0.0, -0.1):  # one vertex at or behind the camera: only its triangles go
        Z = np.asarray(m.Z_m).copy()
        Z[0] = z
        u = usable_triangles(dataclasses.replace(m, Z_m=Z), 0.0)[0]
        touches = (np.asarray(m.faces) == 0).any(axis=1)
        assert not u[touches].any() and u[~touches].all()


# ---------------------------------------------------------------- weights

@pytest.mark.parametrize(("name", "every", "hi", "lo"),
                         [("thesis", 2, 2.0, 0.5), ("deformation", 3, 2.0, 1.0)])
def test_the_weights_take_the_roi_multipliers_and_leave_unused_triangles_at_zero(
        name, every, hi, lo):
    m = _measure(deform=0.01)
    T = len(m.faces)
    roi = np.where(np.arange(T) % every == 0, hi, lo)
    w1 = _ctl(name).compute(m).weights
    w2 = _ctl(name).compute(dataclasses.replace(m, roi=roi)).weights
    np.testing.assert_allclose(w2, w1 * roi, rtol=1e-12)
    valid = np.ones(len(m.uv_px), bool)
    valid[0] = False  # the triangles of vertex 0 are not usable: their weight is 0
    out = _ctl(name).compute(dataclasses.replace(m, valid=valid))
    assert not out.weights[~out.used].any() and (out.weights[out.used] > 0).all()


@pytest.mark.parametrize("basis", [False, True])
def test_the_per_triangle_mean_is_weighted(basis):
    """The deformation controller's mean leans on its weighted triangles: with ROI multipliers
    that favour some, it differs from the plain mean of the same corrections (averaged); with a
    small total weight (under 1) it still moves; with none it holds still."""
    m = _measure(deform=0.01, basis=basis)
    T = len(m.faces)
    avg = _ctl("averaged").compute(m)
    assert avg.case == "averaged" and (avg.used == usable_triangles(m, 1.0)[0]).all()
    roi = np.where(np.arange(T) < T // 3, 1.0, 0.0)
    dfm = _ctl("deformation").compute(dataclasses.replace(m, roi=roi))
    assert dfm.case == "averaged" and dfm.used.all()
    assert np.linalg.norm(dfm.twist - avg.twist) > 1e-3 * np.linalg.norm(avg.twist)
    tiny = _ctl("deformation").compute(dataclasses.replace(m, roi=np.full(T, 1e-4)))
    assert 0 < tiny.weights.sum() < 1 and np.linalg.norm(tiny.twist) > 0
    none = _ctl("deformation").compute(dataclasses.replace(m, roi=np.zeros(T)))
    assert none.twist.shape == (6,) and np.isfinite(none.twist).all()
    if basis:
        assert not none.twist.any()  # no weight: no correction


def test_servo_step_uses_the_configuration_it_is_given():
    m = _measure()
    cfg = ControllerConfig(name="stacked", gain=3.0)
    out = servo_step(cfg, m, CAM)
    np.testing.assert_allclose(out.twist, make_controller("stacked", cfg).compute(m).twist)
    one = servo_step(ControllerConfig(name="stacked", gain=1.0), m, CAM)
    np.testing.assert_allclose(out.twist, 3.0 * one.twist, rtol=1e-12)


def test_make_controller_prefers_the_spec_and_names_a_wrong_kind():
    assert type(make_controller("thesis", ControllerConfig(name="stacked"))).__name__ == "Thesis"
    assert type(make_controller(None, ControllerConfig(name="stacked"))).__name__ == "Stacked"

    class NotOne:
        name = "x"

        def reset(self):
            pass

    name = f"{__name__}:test_make_controller_prefers_the_spec_and_names_a_wrong_kind.<locals>.NotOne"
    with pytest.raises(PluginError) as e:
        make_controller(NotOne())
    assert str(e.value) == (f"controller {name}: {name} is not a controller: it has no compute() "
                            "(a controller has reset(), compute())")


def test_stacked_weighs_each_usable_triangle_one_and_the_others_zero():
    from lapservo.control.controllers import Stacked

    assert Stacked().cfg.name == "stacked"  # built without a configuration: its own name
    m = _measure()
    valid = np.ones(len(m.uv_px), bool)
    valid[0] = False
    out = _ctl("stacked").compute(dataclasses.replace(m, valid=valid))
    assert (~out.used).any() and out.weights.dtype == np.float64
    assert out.weights.tolist() == np.where(out.used, 1.0, 0.0).tolist()
