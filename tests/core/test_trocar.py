"""lapservo.trocar: the RCM twist basis by finite differences, feasible twists, rates and caps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lapservo.geometry import make_T, se3_exp, so3_exp
from lapservo.trocar import (
    ScopeSpeedCaps,
    cap_scope_speed,
    rcm_error_m,
    rcm_twist_basis,
    scope_rates,
    trocar_twist,
)


def _rx(a: float) -> np.ndarray:
    return so3_exp([a, 0.0, 0.0])


def scope_on_trocar(seed: int, oblique_deg: float = 30.0, depth_m: float = 0.07):
    """(T_world_cam, R_scope_cv, trocar, shaft axis): a random scope whose shaft passes the
    trocar, the camera ``depth_m`` past it; oblique optics ``R_scope_cv = Rx(-oblique)``."""
    rng = np.random.default_rng(seed)
    R_world_scope = so3_exp(rng.normal(size=3))
    trocar = rng.normal(0.0, 0.2, 3)
    axis = R_world_scope[:, 2]
    R_scope_cv = _rx(-math.radians(oblique_deg))
    T = make_T(R_world_scope @ R_scope_cv, trocar + depth_m * axis)
    return T, R_scope_cv, trocar, axis


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_basis_twists_keep_the_rcm_to_second_order_lateral_ones_break_it_at_first(seed):
    T, R_sc, c, axis = scope_on_trocar(seed)
    assert rcm_error_m(T, R_sc, c) < 1e-12
    B = rcm_twist_basis(T, c, axis)
    a_cam = T[:3, :3].T @ axis
    lateral = np.cross(a_cam, [1.0, 0.0, 0.0])
    lateral /= np.linalg.norm(lateral)  # camera translation normal to the shaft: infeasible
    v_lat = np.concatenate([lateral, np.zeros(3)])
    # each column, and each rotation column mixed with insertion (a single column is exact
    # for all time; the mixes drift at second order)
    twists = [B[:, i] for i in range(4)] + [B[:, i] + 0.5 * B[:, 3] for i in range(3)]
    for dt in (1e-2, 1e-3):
        for k, v in enumerate(twists):
            e = rcm_error_m(T @ se3_exp(v / np.linalg.norm(v) * dt), R_sc, c)
            assert e < 0.5 * dt**2, (k, dt, e)
        e_lat = rcm_error_m(T @ se3_exp(v_lat * dt), R_sc, c)
        assert e_lat == pytest.approx(dt, rel=1e-6)  # the shaft shifts sideways by dt


def test_basis_errors_shrink_quadratically():
    T, R_sc, c, axis = scope_on_trocar(5)
    B = rcm_twist_basis(T, c, axis)
    u = np.array([0.4, -0.3, 0.8, 0.05])
    e1 = rcm_error_m(T @ se3_exp(B @ u * 1e-2), R_sc, c)
    e2 = rcm_error_m(T @ se3_exp(B @ u * 5e-3), R_sc, c)
    assert e1 > 0.0 and e1 / e2 == pytest.approx(4.0, rel=0.05)


@pytest.mark.parametrize("seed", [0, 3])
def test_trocar_twist_is_exactly_feasible(seed):
    """It is B @ (w, s); without insertion it keeps the shaft on the trocar over finite times
    too (not only to first order); with insertion, held constant, it drifts at O(t^2) only."""
    T, R_sc, c, axis = scope_on_trocar(seed)
    w, s = np.array([0.3, -0.5, 0.7]), 0.02
    B = rcm_twist_basis(T, c, axis)
    np.testing.assert_allclose(trocar_twist(T, c, axis, w, s), B @ np.append(w, s), atol=1e-15)
    tw = trocar_twist(T, c, axis, w)
    for t in (0.1, 0.5, 2.0):
        assert rcm_error_m(T @ se3_exp(tw * t), R_sc, c) < 1e-12
    tw_ins = trocar_twist(T, c, axis, w, s)
    e1, e2 = (rcm_error_m(T @ se3_exp(tw_ins * t), R_sc, c) for t in (1e-2, 5e-3))
    assert e1 < 1e-5 and e1 / e2 == pytest.approx(4.0, rel=0.05)


def test_scope_rates_recovers_known_rates():
    T, _, c, axis = scope_on_trocar(7)
    a_cam = T[:3, :3].T @ axis
    n1 = np.cross(a_cam, [0.0, 1.0, 0.0])
    n1 /= np.linalg.norm(n1)
    n2 = np.cross(a_cam, n1)
    pan, tilt, roll, ins = 0.12, -0.05, -0.3, 0.017
    w = pan * n1 + tilt * n2 + roll * a_cam
    B = rcm_twist_basis(T, c, axis)
    pt, r, i = scope_rates(trocar_twist(T, c, axis, w, ins), B)
    assert pt == pytest.approx(math.hypot(pan, tilt), rel=1e-12)
    assert r == pytest.approx(roll, rel=1e-12)
    assert i == pytest.approx(ins, rel=1e-12)


def test_cap_scope_speed_scales_an_oversized_twist_into_every_cap():
    T, _, c, axis = scope_on_trocar(9)
    B = rcm_twist_basis(T, c, axis)
    caps = ScopeSpeedCaps()
    cap_pt, cap_roll, cap_ins = caps.as_si()
    assert (cap_pt, cap_roll, cap_ins) == (math.radians(20.0), math.radians(30.0), 0.035)
    rng = np.random.default_rng(1)
    for _ in range(20):
        v = B @ (rng.normal(size=4) * [2.0, 2.0, 2.0, 0.2])  # well over the caps
        out = cap_scope_speed(v, B, caps)
        pt, r, i = scope_rates(out, B)
        tol = 1.0 + 1e-9
        assert pt <= cap_pt * tol and abs(r) <= cap_roll * tol and abs(i) <= cap_ins * tol
        # one cap is reached, the direction is kept
        assert max(pt / cap_pt, abs(r) / cap_roll, abs(i) / cap_ins) == pytest.approx(1.0)
        k = float(out @ v) / float(v @ v)
        assert 0.0 < k < 1.0
        np.testing.assert_allclose(out, k * v, atol=1e-15)
    # the same with the caps given as (rad/s, rad/s, m/s)
    np.testing.assert_array_equal(cap_scope_speed(v, B, caps.as_si()), out)


def test_cap_scope_speed_leaves_a_small_twist_unchanged():
    T, _, c, axis = scope_on_trocar(11)
    B = rcm_twist_basis(T, c, axis)
    v = trocar_twist(T, c, axis, [0.05, -0.02, 0.1], 0.005)
    np.testing.assert_array_equal(cap_scope_speed(v, B, ScopeSpeedCaps()), v)


def test_speed_caps_validation():
    with pytest.raises(ValueError, match="insertion_m_s"):
        ScopeSpeedCaps(insertion_m_s=0.0)
    with pytest.raises(ValueError, match="caps"):
        cap_scope_speed(np.zeros(6), np.eye(6, 4), (1.0, 1.0))
