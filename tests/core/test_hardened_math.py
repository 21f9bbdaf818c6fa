"""Hardened math (issue 10, point 5): bad inputs refused with the argument named, alpha of
isotropic shapes excluded, the moment-order cap, and ViSP's pseudo-inverse / rank rule everywhere."""

from __future__ import annotations

import inspect
import time
from math import factorial

import numpy as np
import pytest

from lapservo.control import (
    RANK_RTOL,
    MeshWeightedLS,
    combine_weights,
    floor_weights,
    fuse_averaged,
    fuse_stacked,
    ibvs_step,
    ibvs_twist,
    matrix_rank,
    pinv,
    thesis_weights,
    weighted_ls_correction,
    weighted_ls_correction_mesh,
    weighted_ls_correction_points,
)
from lapservo.features import (
    ISOTROPY_TOL,
    MAX_ORDER,
    line_error,
    line_interaction_matrix,
    moment_anisotropy,
    moment_features_from_moments,
    moment_features_interaction_matrix,
    moment_interaction_matrix,
    plane_from_points,
    plane_through_points,
    polygon_moments,
    triangle_alpha_defined,
    triangle_moment_features,
    triangle_moment_interaction_matrix,
    wrap_angle,
)
from tests.core.fd import assert_close_rel, fd_jacobian

TRI = np.array([[0.1, 0.1], [0.3, 0.1], [0.1, 0.3]])
PLANE = np.array([0.1, -0.2, 2.0])  # 1/Z = 0.1 x - 0.2 y + 2: Z ~ 0.5 m, tilted
#: Equilateral triangle (isotropic second moments: alpha undefined), off the optical axis.
EQUI = np.array([[0.0, 0.0], [0.2, 0.0], [0.1, 0.1 * np.sqrt(3.0)]]) + [0.05, -0.1]


# --- moment features: finite inputs, positive area, plane in front of the camera -------------


@pytest.mark.parametrize(
    "xy, match",
    [
        (np.array([[np.nan, 0.1], [0.3, 0.1], [0.1, 0.3]]), r"xy has non-finite rows"),
        (np.array([[np.inf, 0.1], [0.3, 0.1], [0.1, 0.3]]), r"xy has non-finite rows"),
        (np.array([[0.1, 0.1], [0.2, 0.2], [0.3, 0.3]]), r"xy must enclose an area > 1e-18"),
        (np.array([[0.1, 0.1], [0.1, 0.1], [0.1, 0.1]]), r"xy must enclose an area"),
        (np.zeros((4, 2)) + [[0, 0], [1, 0], [1, 1], [0, 1]], r"xy of shape \(3, 2\)"),
    ],
)
def test_triangle_features_refuse_bad_vertices(xy, match):
    with pytest.raises(ValueError, match=match):
        triangle_moment_features(xy)
    with pytest.raises(ValueError, match=match):
        triangle_moment_interaction_matrix(xy, PLANE)


@pytest.mark.parametrize(
    "plane, match",
    [
        ([np.nan, 0.0, 1.0], r"plane must be finite"),
        ([0.0, np.inf, 1.0], r"plane must be finite"),
        ([0.0, 0.0, 0.0], r"plane = \(0, 0, 0\) is the plane at infinity"),
        ([0.0, 0.0, -1.0], r"plane .* behind the camera .* 1/Z = A x \+ B y \+ C must be > 0"),
        # Z > 0 at the first vertex only: the plane crosses Z = 0 inside the image of the triangle.
        ([-10.0, 0.0, 1.5], r"plane .* must be > 0 at every vertex .* vertex \[1\]"),
        ([1.0, 2.0], r"plane must have shape \(3,\)"),
    ],
)
def test_triangle_matrix_refuses_planes_not_in_front_of_the_camera(plane, match):
    with pytest.raises(ValueError, match=match):
        triangle_moment_interaction_matrix(TRI, plane)


def test_moment_arrays_are_checked_and_the_plane_at_their_centroid():
    m = polygon_moments(TRI, 3)
    with pytest.raises(ValueError, match=r"m must be finite"):
        moment_features_from_moments(m * np.nan)
    with pytest.raises(ValueError, match=r"m\[0, 0\] \(the area\) must be > 1e-18"):
        moment_features_from_moments(np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"m\[0, 0\] \(the area\)"):
        moment_features_interaction_matrix(-m, PLANE)
    with pytest.raises(ValueError, match=r"m must be a square"):
        moment_features_from_moments(np.ones(4))
    with pytest.raises(ValueError, match=r"m must hold moments of order >= 3"):
        moment_features_interaction_matrix(polygon_moments(TRI, 2), PLANE)
    with pytest.raises(ValueError, match=r"plane must be finite"):
        moment_features_interaction_matrix(m, [np.nan, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"plane .* > 0 at every centroid"):
        moment_features_interaction_matrix(m, [0.0, 0.0, -2.0])
    with pytest.raises(ValueError, match=r"plane = \(0, 0, 0\)"):
        moment_interaction_matrix(m, 1, 0, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"i must be a non-negative integer"):
        moment_interaction_matrix(m, -1, 0, PLANE)
    with pytest.raises(ValueError, match=r"j must be a non-negative integer"):
        moment_interaction_matrix(m, 0, 1.5, PLANE)
    with pytest.raises(ValueError, match=r"need moments of order >= 4 for L_m21"):
        moment_interaction_matrix(m, 2, 1, PLANE)
    with pytest.raises(ValueError, match=r"isotropy_tol must be in \[0, 1\]"):
        moment_features_interaction_matrix(m, PLANE, isotropy_tol=np.nan)
    with pytest.raises(ValueError, match=r"P_cam: plane points must be finite"):
        plane_from_points(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, np.nan], [0.0, 1.0, 1.0]]))


def test_valid_inputs_give_the_same_numbers_as_before_the_checks():
    """The checks change nothing for valid input: the matrix still matches finite differences."""
    P = np.array([[0.1, 0.0, 2.0], [0.3, 0.1, 2.2], [0.0, 0.25, 1.9]])
    xy = P[:, :2] / P[:, 2:]
    L = triangle_moment_interaction_matrix(xy, plane_from_points(P))
    L_fd = fd_jacobian(
        lambda Q: triangle_moment_features(Q[:, :2] / Q[:, 2:]),
        P,
        wrap=lambda d: np.r_[d[:3], wrap_angle(2 * d[3]) / 2],
    )
    assert_close_rel(L, L_fd, rtol=1e-6)


# --- moment order cap ------------------------------------------------------------------------


def test_moment_order_is_capped_with_a_clear_error_and_fast():
    t0 = time.perf_counter()
    with pytest.raises(
        ValueError, match=rf"order must be an integer in \[0, {MAX_ORDER}\], got 200"
    ):
        polygon_moments(TRI, 200)  # used to run for more than 10 minutes
    assert time.perf_counter() - t0 < 0.5
    for bad in (-1, 2.5, "3", True, np.nan, MAX_ORDER + 1):
        with pytest.raises(ValueError, match=r"order must be an integer in \[0, 20\]"):
            polygon_moments(TRI, bad)
    assert MAX_ORDER == 20


def test_moments_up_to_the_cap_are_exact():
    tri = np.array([[0, 0], [1, 0], [0, 1]], dtype=float)
    t0 = time.perf_counter()
    m = polygon_moments(tri, MAX_ORDER)
    assert time.perf_counter() - t0 < 2.0
    for i in range(MAX_ORDER + 1):
        j = MAX_ORDER - i
        assert m[i, j] == pytest.approx(
            factorial(i) * factorial(j) / factorial(i + j + 2), rel=1e-12
        )
    assert polygon_moments(tri, np.int64(2)).shape == (3, 3)


# --- alpha of (near-)isotropic shapes ---------------------------------------------------------


def test_equilateral_triangle_alpha_row_is_excluded_not_huge():
    m = polygon_moments(EQUI, 3)
    assert moment_anisotropy(m) < 1e-20
    assert not triangle_alpha_defined(EQUI)
    L = triangle_moment_interaction_matrix(EQUI, PLANE)
    assert L.shape == (4, 6) and np.isfinite(L).all()
    np.testing.assert_array_equal(L[3], np.zeros(6))  # excluded: a zero row
    assert np.abs(L).max() < 10.0  # was ~9e14 in the alpha row
    # The other rows are still the exact derivatives.
    Z = 1.0 / (EQUI @ PLANE[:2] + PLANE[2])
    P = np.column_stack([EQUI * Z[:, None], Z])
    L_fd = fd_jacobian(lambda Q: triangle_moment_features(Q[:, :2] / Q[:, 2:])[:3], P)
    assert_close_rel(L[:3], L_fd, rtol=1e-6)
    # alpha itself is a finite number (meaningless for this shape).
    assert np.isfinite(triangle_moment_features(EQUI)).all()
    # The rule is rotation invariant: a rotated equilateral triangle is flagged too.
    c, s = np.cos(0.7), np.sin(0.7)
    assert not triangle_alpha_defined(EQUI @ np.array([[c, -s], [s, c]]).T)


def test_isotropy_threshold_and_rows_just_above_it():
    assert ISOTROPY_TOL == 1e-4
    for eps, excluded in ((1e-3, True), (3e-3, True), (3e-2, False), (1e-1, False)):
        xy = EQUI.copy()
        xy[2, 0] += 0.2 * eps  # move the apex sideways: anisotropy ~ (1.2 eps)^2
        r = moment_anisotropy(polygon_moments(xy, 2))
        assert (r < ISOTROPY_TOL) == excluded, (eps, r)
        L = triangle_moment_interaction_matrix(xy, PLANE)
        if excluded:
            np.testing.assert_array_equal(L[3], 0.0)
        else:
            assert 0.0 < np.abs(L[3]).max() < 20.0  # bounded: ~0.1 / sqrt(r) here
    # The tolerance is a parameter: 0 keeps the (large but exact) row of a near-isotropic shape.
    xy = EQUI.copy()
    xy[2, 0] += 0.2 * 3e-3
    assert np.abs(triangle_moment_interaction_matrix(xy, PLANE, isotropy_tol=0.0)[3]).max() > 20


def test_excluded_alpha_row_means_the_control_law_ignores_the_alpha_error():
    """As the ch. 3 controllers use the rows: stacked / averaged pseudo-inverses of (4, 6) rows."""
    L = triangle_moment_interaction_matrix(EQUI, PLANE)
    L_ok = triangle_moment_interaction_matrix(TRI, PLANE)
    e = np.array([1e-3, 2e-3, -1e-3, 0.0])
    e_alpha = e + [0.0, 0.0, 0.0, 1.0]  # any alpha error, even a whole radian
    for fuse in (fuse_stacked, fuse_averaged):
        v = fuse(np.array([e, e]), np.array([L, L_ok]), 1.0).twist
        v_alpha = fuse(np.array([e_alpha, e]), np.array([L, L_ok]), 1.0).twist
        np.testing.assert_allclose(v_alpha, v, atol=1e-12)
        assert np.isfinite(v).all() and np.abs(v).max() < 1.0
    # 4 DoF (vx, vy, vz, wz) as in ch. 3 (wx, wy columns zeroed): alpha's error is ignored too,
    # and wz is left to what the centroid sees of it.
    Lr = L.copy()
    Lr[:, 3:5] = 0.0
    v = ibvs_twist(e_alpha, Lr, 1.0)
    np.testing.assert_allclose(v, ibvs_twist(e, Lr, 1.0), atol=1e-12)
    assert np.abs(v).max() < 1.0


# --- lines, points and weights: the same holes ------------------------------------------------


def test_line_functions_name_the_bad_argument():
    plane = [0.0, 0.0, 1.0, -2.0]
    with pytest.raises(ValueError, match=r"rho must be finite"):
        line_interaction_matrix(np.nan, 0.2, plane)
    with pytest.raises(ValueError, match=r"theta must be finite"):
        line_interaction_matrix(0.1, np.inf, plane)
    with pytest.raises(ValueError, match=r"plane \(A, B, C, D\) must be finite"):
        line_interaction_matrix(0.1, 0.2, [0.0, np.nan, 1.0, -2.0])
    with pytest.raises(ValueError, match=r"plane \(A, B, C, D\) must have shape \(4,\)"):
        line_interaction_matrix(0.1, 0.2, [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"zero normal"):
        line_interaction_matrix(0.1, 0.2, [0.0, 0.0, 0.0, -2.0])
    with pytest.raises(ValueError, match=r"s \(line features\) must be finite"):
        line_error([0.1, np.nan], [0.1, 0.2])
    with pytest.raises(ValueError, match=r"same shape"):
        line_error([0.1, 0.2], [0.1, 0.2, 0.3, 0.4])
    with pytest.raises(ValueError, match=r"P \(plane points\) must be finite"):
        plane_through_points(np.array([[0.0, 0, 1], [1, 0, 1], [0, 1, np.nan]]))
    with pytest.raises(ValueError, match=r"X1 \(line point\) must be finite"):
        from lapservo.features import line_features

        line_features([np.nan, 0, 1], [1, 0, 1])


def test_weights_and_gains_refuse_non_finite_values():
    with pytest.raises(ValueError, match=r"weight floor must be a finite number >= 0"):
        floor_weights(np.ones(2), np.nan)
    with pytest.raises(ValueError, match=r"floor must be a finite number >= 0"):
        combine_weights(np.ones(2), np.nan)
    with pytest.raises(ValueError, match=r"w_deform must be finite"):
        combine_weights(np.array([1.0, np.nan]), 0.1)
    with pytest.raises(ValueError, match=r"area_scale must be a finite number >= 0"):
        thesis_weights(np.ones(2), np.ones(2), area_scale=np.inf)
    L = np.eye(6)
    for bad in (np.nan, np.inf, -1.0, "fast"):
        with pytest.raises(ValueError, match=r"gain must be a finite number >= 0"):
            ibvs_twist(np.zeros(6), L, bad)
        with pytest.raises(ValueError, match=r"gain must be a finite number >= 0"):
            fuse_stacked(np.zeros((1, 6)), L[None], bad)
    with pytest.raises(ValueError, match=r"error must be finite"):
        ibvs_twist(np.full(6, np.nan), L, 1.0)
    with pytest.raises(ValueError, match=r"L \(interaction matrix\) must be finite"):
        ibvs_twist(np.zeros(6), L * np.nan, 1.0)


# --- one pseudo-inverse and rank rule (ViSP: singular values <= 1e-6 s_max dropped) -----------


def _singular(sv, k=8, seed=0):
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.normal(size=(k, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    return U @ np.diag(sv) @ V.T, U


def test_ibvs_uses_the_visp_pseudo_inverse_threshold():
    """Singular values (1, ..., 1, 1e-8) and a 0.01 error: numpy's default cutoff commands ~1e5-1e6,
    ViSP's rule (and now lapservo's) a twist of the error's size."""
    sv = np.r_[np.ones(5), 1e-8]
    L, U = _singular(sv)
    e = np.full(8, 0.01)
    gain = 0.5
    v_numpy = -gain * np.linalg.pinv(L) @ e
    v = ibvs_twist(e, L, gain)
    assert np.linalg.norm(v_numpy) > 1e5
    # ViSP: the 1e-8 direction is dropped; the kept singular values are 1, so |v| = gain |P e|.
    P = U[:, :5] @ U[:, :5].T
    assert np.linalg.norm(v) == pytest.approx(gain * np.linalg.norm(P @ e), rel=1e-9)
    assert 5e-3 < np.linalg.norm(v) < 2e-2  # ~1e-2, not ~1e6
    r = ibvs_step(e, L, gain)
    np.testing.assert_allclose(r.twist, v)
    assert r.rank == 5 and r.cond == pytest.approx(1.0)
    # Just above the threshold the direction is kept (rank 6, the exact inverse).
    L2, _ = _singular(np.r_[np.ones(5), 2e-6])
    assert ibvs_step(e, L2, gain).rank == 6
    np.testing.assert_allclose(ibvs_twist(e, L2, gain), -gain * np.linalg.pinv(L2) @ e)
    # The threshold is a parameter: rtol=1e-9 keeps the 1e-8 direction again.
    assert np.linalg.norm(ibvs_twist(e, L, gain, rtol=1e-9)) > 1e5
    with pytest.raises(ValueError, match=r"rtol must be in \[0, 1\)"):
        ibvs_twist(e, L, gain, rtol=np.nan)


def test_fusion_uses_the_same_pseudo_inverse_per_primitive():
    L, _ = _singular(np.r_[np.ones(5), 1e-8], k=6)
    L_ok, _ = _singular(np.ones(6), k=6, seed=1)
    es = np.full((2, 6), 0.01)
    Ls = np.array([L, L_ok])
    av = fuse_averaged(es, Ls, 0.5)
    np.testing.assert_allclose(av.twists[0], ibvs_twist(es[0], L, 0.5))
    np.testing.assert_allclose(av.twists[1], ibvs_twist(es[1], L_ok, 0.5))
    assert np.abs(av.twist).max() < 0.1
    np.testing.assert_allclose(pinv(Ls), np.array([pinv(L), pinv(L_ok)]))
    # Stacked: the weak direction is relative to the largest singular value of all the rows.
    st = fuse_stacked(es[:1], Ls[:1], 0.5)
    np.testing.assert_allclose(st.twist, ibvs_twist(es[0], L, 0.5))
    np.testing.assert_allclose(pinv(np.zeros((3, 6))), np.zeros((6, 3)))


@pytest.mark.parametrize("weak, rank", [(2e-6, 6), (5e-7, 5)])
def test_one_rank_tolerance_in_ibvs_fusion_and_weighted_least_squares(weak, rank):
    L, _ = _singular(np.r_[np.ones(5), weak], k=6, seed=3)
    e = np.full(6, 0.01)
    assert matrix_rank(L) == rank
    assert ibvs_step(e, L, 1.0).rank == rank
    ls = weighted_ls_correction(L[None], e[None], np.ones(1))
    assert ls.rank == rank and ls.case == ("full_column" if rank == 6 else "none")
    # Fewer rows than columns: the full-row case applies the same rule to W's singular values.
    rng = np.random.default_rng(4)
    U5, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    V5, _ = np.linalg.qr(rng.normal(size=(6, 5)))
    W = U5 @ np.diag(np.r_[np.ones(4), weak]) @ V5.T
    ls5 = weighted_ls_correction(W[None], np.full((1, 5), 0.01), np.ones(1))
    assert ls5.rank == matrix_rank(W) == rank - 1
    assert ls5.case == ("full_row" if rank == 6 else "none")


def test_rank_tolerance_is_one_named_constant():
    assert RANK_RTOL == 1e-6
    for fn, arg in [
        (weighted_ls_correction, "rank_tol"),
        (weighted_ls_correction_mesh, "rank_tol"),
        (weighted_ls_correction_points, "rank_tol"),
        (MeshWeightedLS.solve, "rank_tol"),
        (ibvs_twist, "rtol"),
        (ibvs_step, "rtol"),
        (pinv, "rtol"),
        (matrix_rank, "rtol"),
        (fuse_stacked, "rtol"),
        (fuse_averaged, "rtol"),
    ]:
        assert inspect.signature(fn).parameters[arg].default is RANK_RTOL, fn.__name__
