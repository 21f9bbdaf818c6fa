"""Controllers: convergence, sign conventions, rank cases, mesh-reduced solve equivalence."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.camera import world_to_camera
from lapservo.control import (
    combine_weights,
    deformation_ratio_weights,
    fuse_averaged,
    fuse_stacked,
    ibvs_twist,
    roi_weights,
    select_interaction,
    thesis_weights,
    weighted_ls_correction,
    weighted_ls_correction_mesh,
    weighted_ls_correction_points,
)
from lapservo.features import point_interaction_matrices, point_interaction_matrix
from lapservo.geometry import (
    grid_mesh,
    integrate_twist,
    look_at,
    make_T,
    pose_error,
    se3_exp,
    triangle_areas_2d,
)


def observe(T_world_cam, P_world):
    P = world_to_camera(T_world_cam, P_world)
    return P[:, :2] / P[:, 2:], P[:, 2]


SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])


@pytest.mark.parametrize("mode", ["current", "desired", "mean"])
def test_ibvs_on_points_converges_for_all_interaction_choices(mode):
    T_des = look_at([0, 0, 0.5], [0, 0, 0], up=[0, 1, 0])
    T = T_des @ se3_exp(np.array([0.03, -0.02, 0.05, 0.05, -0.04, 0.1]))
    s_star, Z_star = observe(T_des, SQUARE)
    L_star = point_interaction_matrix(s_star, Z_star)
    for _ in range(300):
        s, Z = observe(T, SQUARE)
        L = select_interaction(point_interaction_matrix(s, Z), L_star, mode)
        v = ibvs_twist((s - s_star).ravel(), L, gain=0.5)
        T = integrate_twist(T, v, 0.1)
    dt, dr = pose_error(T, T_des)
    assert dt < 1e-6 and dr < 1e-6


def test_ibvs_step_diagnostics():
    from lapservo.control import ibvs_step

    L = point_interaction_matrix(np.array([[0.1, 0.0], [0.0, 0.1], [-0.1, -0.1]]), np.ones(3))
    r = ibvs_step(np.full(6, 0.01), L, 0.5)
    np.testing.assert_allclose(r.twist, ibvs_twist(np.full(6, 0.01), L, 0.5))
    assert r.rank == 6 and np.isfinite(r.cond) and r.error_norm == pytest.approx(0.01 * 6**0.5)
    assert ibvs_step(np.zeros(2), L[:2], 1.0).rank == 2


def test_select_interaction_mean_and_errors():
    a, b = np.ones((2, 6)), 3 * np.ones((2, 6))
    np.testing.assert_allclose(select_interaction(a, b, "mean"), 2 * np.ones((2, 6)))
    with pytest.raises(ValueError, match="not one of"):
        select_interaction(a, b, "average")
    with pytest.raises(ValueError, match="shape"):
        ibvs_twist(np.zeros(4), np.zeros((2, 6)), 1.0)


def test_fusion_single_primitive_equals_ibvs_and_stacking():
    rng = np.random.default_rng(0)
    Ls = rng.normal(size=(3, 6, 6))
    es = rng.normal(size=(3, 6))
    st = fuse_stacked(es, Ls, 0.7)
    np.testing.assert_allclose(st.twist, ibvs_twist(es.ravel(), Ls.reshape(-1, 6), 0.7))
    av = fuse_averaged(es[:1], Ls[:1], 0.7)
    np.testing.assert_allclose(av.twist, ibvs_twist(es[0], Ls[0], 0.7))
    w = np.array([1.0, 0.0, 3.0])
    aw = fuse_averaged(es, Ls, 0.7, w)
    np.testing.assert_allclose(aw.twist, (aw.twists[0] + 3 * aw.twists[2]) / 4)
    np.testing.assert_allclose(fuse_averaged(es, Ls, 1.0, np.zeros(3)).twist, np.zeros(6))
    with pytest.raises(ValueError, match=">= 0"):
        fuse_averaged(es, Ls, 1.0, np.array([1.0, -1.0, 1.0]))


def _mesh_view(n=6):
    V, F = grid_mesh(n, 0.2)
    T_ref = look_at([0.01, -0.02, 0.3], [0, 0, 0], up=[0, 1, 0])
    xy, _ = observe(T_ref, V)
    if np.median(triangle_areas_2d(xy, F)) < 0:
        F = F[:, ::-1]
    return V, F, T_ref


def _ls_to_convergence(T, T_ref, V_now, V_ref, F, w, iters=20, mode="current"):
    xy0, Z0 = observe(T_ref, V_ref)
    L0 = point_interaction_matrices(xy0, Z0)
    for _ in range(iters):
        xy, Z = observe(T, V_now)
        L = select_interaction(point_interaction_matrices(xy, Z), L0, mode)
        res = weighted_ls_correction_mesh(L, xy - xy0, F, w)
        T = T @ se3_exp(res.dc)
    return T, res


@pytest.mark.parametrize("d", [[0.02, 0.0, 0.0], [0.0, -0.015, 0.01], [0.01, 0.01, -0.02]])
def test_rigid_translation_of_object_is_compensated_by_same_camera_translation(d):
    V, F, T_ref = _mesh_view()
    d = np.asarray(d)
    T, res = _ls_to_convergence(T_ref.copy(), T_ref, V + d, V, F, np.ones(len(F)))
    assert res.case == "full_column"
    np.testing.assert_allclose(T[:3, 3] - T_ref[:3, 3], d, atol=1e-9)
    assert pose_error(T, make_T(T_ref[:3, :3], T_ref[:3, 3] + d))[1] < 1e-9
    # One step (first order) already moves the camera in the right direction by about d.
    xy0, Z0 = observe(T_ref, V)
    xy, Z = observe(T_ref, V + d)
    one = weighted_ls_correction_mesh(
        point_interaction_matrices(xy, Z), xy - xy0, F, np.ones(len(F))
    )
    t_world = T_ref[:3, :3] @ one.dc[:3]
    assert np.dot(t_world, d) / np.dot(d, d) > 0.9


def test_mesh_solve_equals_stacked_triangle_rows():
    rng = np.random.default_rng(1)
    V, F, T_ref = _mesh_view(5)
    xy, Z = observe(T_ref, V + rng.normal(0, 0.003, V.shape))
    xy0, _ = observe(T_ref, V)
    Lv = point_interaction_matrices(xy, Z)
    w = rng.uniform(0.1, 2.0, len(F))
    w[:5] = 0.0
    mesh = weighted_ls_correction_mesh(Lv, xy - xy0, F, w)
    gen = weighted_ls_correction(Lv[F].reshape(-1, 6, 6), (xy - xy0)[F].reshape(-1, 6), w)
    np.testing.assert_allclose(mesh.dc, gen.dc, rtol=1e-9, atol=1e-13)
    assert mesh.case == gen.case == "full_column"
    assert mesh.residual == pytest.approx(gen.residual, rel=1e-6)
    # Explicit pseudo-inverse of the weighted stack (eq. 5.38 with the ViSP sign).
    W = (Lv[F] * w[:, None, None, None]).reshape(-1, 6)
    E = ((xy - xy0)[F] * w[:, None, None]).reshape(-1)
    np.testing.assert_allclose(gen.dc, -np.linalg.pinv(W) @ E, rtol=1e-8, atol=1e-13)


def test_rank_cases():
    rng = np.random.default_rng(2)
    # Fewer than 6 independent rows: minimum-norm solution that satisfies W dc = -E exactly.
    L = rng.normal(size=(2, 2, 6))
    e = rng.normal(size=(2, 2))
    r = weighted_ls_correction(L, e, np.array([1.0, 2.0]))
    assert r.case == "full_row" and r.rank == 4
    W = np.vstack([L[0], 2 * L[1]])
    np.testing.assert_allclose(W @ r.dc, -np.r_[e[0], 2 * e[1]], atol=1e-12)
    np.testing.assert_allclose(r.dc, -np.linalg.pinv(W) @ np.r_[e[0], 2 * e[1]], atol=1e-12)
    # Many rows but rank deficient (all rows the same): no correction.
    Lr = np.repeat(rng.normal(size=(1, 1, 6)), 10, axis=0)
    r = weighted_ls_correction(Lr, rng.normal(size=(10, 1)), np.ones(10))
    assert r.case == "none" and np.all(r.dc == 0)
    # Few rows, dependent: no correction.
    r = weighted_ls_correction(np.repeat(L[:1], 2, axis=0), e, np.ones(2))
    assert r.case == "none"
    # All weights zero: no correction.
    V, F, T_ref = _mesh_view(4)
    xy, Z = observe(T_ref, V)
    r = weighted_ls_correction_mesh(point_interaction_matrices(xy, Z), xy * 0, F, np.zeros(len(F)))
    assert r.case == "none" and r.n_rows == 0


def test_thesis_weights_formula_and_no_deformation_case():
    a0 = np.array([100.0, 100.0, 50.0, 0.0])
    a = np.array([100.0, 130.0, 40.0, 20.0])
    np.testing.assert_allclose(thesis_weights(a, a0), [0.0, 100 * 30 / 101, 50 * 10 / 51, 0.0])
    # Same value whether areas come in px^2 or are scaled from normalized units.
    f = 500.0
    np.testing.assert_allclose(
        thesis_weights(a / f**2, a0 / f**2, area_scale=f**2), thesis_weights(a, a0)
    )
    np.testing.assert_allclose(deformation_ratio_weights(a, a0), [0.0, 0.3, 0.2, 0.0])
    # No deformation: the thesis weights are all zero, the floor keeps the system informative.
    V, F, T_ref = _mesh_view()
    xy0, _ = observe(T_ref, V)
    a_ref = triangle_areas_2d(xy0, F)
    w_raw = thesis_weights(a_ref, a_ref)
    assert np.all(w_raw == 0)
    T_drift = T_ref @ se3_exp(np.array([0.005, -0.004, 0.01, 0.02, 0.01, -0.03]))
    w = combine_weights(w_raw, floor=1.0)
    T, res = _ls_to_convergence(T_drift, T_ref, V, V, F, w)
    dt, dr = pose_error(T, T_ref)
    assert res.case == "full_column" and dt < 1e-8 and dr < 1e-8
    # Without the floor there is nothing to correct with.
    T2, res2 = _ls_to_convergence(T_drift, T_ref, V, V, F, w_raw, iters=1)
    assert res2.case == "none" and pose_error(T2, T_drift)[0] == 0.0


def test_roi_and_combined_weights():
    F = np.array([[0, 1, 2], [1, 2, 3]])
    paint = np.array([1.0, 1.0, 4.0, 4.0])
    np.testing.assert_allclose(roi_weights(F, paint), [2.0, 3.0])
    w = combine_weights(np.array([0.5, 1.0]), floor=0.5, roi=[2.0, 3.0], visible=[True, False])
    np.testing.assert_allclose(w, [2.0, 0.0])
    with pytest.raises(ValueError, match=">= 0"):
        roi_weights(F, -paint)


def test_deformed_region_weighting_moves_camera_to_follow_the_weighted_region():
    """Weights concentrate the correction on the weighted (deformed) part of the mesh."""
    V, F, T_ref = _mesh_view(9)
    V_def = V.copy()
    moved = V[:, 0] > 0.03
    V_def[moved] += [0.0, 0.02, 0.0]
    in_region = moved[F].all(axis=1)  # triangles that moved rigidly
    w_roi = combine_weights(np.where(in_region, 100.0, 0.0), floor=1e-3)
    T, _ = _ls_to_convergence(T_ref.copy(), T_ref, V_def, V, F, w_roi, iters=30)
    T_u, _ = _ls_to_convergence(T_ref.copy(), T_ref, V_def, V, F, np.ones(len(F)), iters=30)
    xy0, _ = observe(T_ref, V)

    def region_err(Tc):
        xy, _ = observe(Tc, V_def)
        return np.sqrt(np.mean(np.sum((xy - xy0)[moved] ** 2, axis=1)))

    assert region_err(T) < 0.02 * region_err(T_u)


@pytest.mark.parametrize("mode", ["current", "desired", "mean"])
def test_points_fast_path_equals_mesh_solve(mode):
    rng = np.random.default_rng(5)
    V, F, T_ref = _mesh_view(7)
    xy, Z = observe(T_ref @ se3_exp(rng.normal(0, 0.01, 6)), V + rng.normal(0, 0.002, V.shape))
    xy0, Z0 = observe(T_ref, V)
    w = rng.uniform(0.0, 3.0, len(F))
    L = select_interaction(
        point_interaction_matrices(xy, Z), point_interaction_matrices(xy0, Z0), mode
    )
    ref = weighted_ls_correction_mesh(L, xy - xy0, F, w)
    fast = weighted_ls_correction_points(xy, Z, xy - xy0, F, w, mode, xy0, Z0)
    np.testing.assert_allclose(fast.dc, ref.dc, rtol=1e-9, atol=1e-14)
    assert fast.case == ref.case and fast.residual == pytest.approx(ref.residual, rel=1e-7)


def test_rcm_basis_keeps_the_shaft_through_the_trocar_and_restricted_ls_is_exact():
    from lapservo.trocar import rcm_twist_basis

    rng = np.random.default_rng(7)
    trocar = np.array([0.1, -0.05, 0.4])
    T = look_at(trocar + np.array([0.02, 0.01, -0.08]), [0, 0, 0], up=[0, 1, 0])
    axis = T[:3, 3] - trocar
    axis /= np.linalg.norm(axis)
    B = rcm_twist_basis(T, trocar, axis)

    def shaft_dist(Tc, a):
        d = trocar - Tc[:3, 3]
        return np.linalg.norm(d - (d @ a) * a)

    R0T = T[:3, :3].T
    for _ in range(5):
        u = rng.normal(size=4)
        for h in (1e-3, 1e-4):
            T2 = T @ se3_exp(B @ u * h)
            a2 = T2[:3, :3] @ (R0T @ axis)  # the shaft is rigid in the camera frame
            assert shaft_dist(T2, a2) < 50 * h**2  # second order only
    # Restricted solve equals the explicit least squares over W B.
    V, F, T_ref = _mesh_view(6)
    xy0, Z0 = observe(T_ref, V)
    xy, Z = observe(T_ref, V + np.array([0.01, -0.004, 0.002]))
    Bm = rcm_twist_basis(T_ref, T_ref[:3, 3] - 0.07 * T_ref[:3, 2], T_ref[:3, 2])
    w = rng.uniform(0.5, 2.0, len(F))
    r = weighted_ls_correction_points(xy, Z, xy - xy0, F, w, basis=Bm)
    Lv = point_interaction_matrices(xy, Z)
    W = (Lv[F] * w[:, None, None, None]).reshape(-1, 6)
    E = ((xy - xy0)[F] * w[:, None, None]).reshape(-1)
    u = -np.linalg.lstsq(W @ Bm, E, rcond=None)[0]
    assert r.case == "full_column" and r.rank == 4
    np.testing.assert_allclose(r.dc, Bm @ u, rtol=1e-8, atol=1e-13)
    gen = weighted_ls_correction(Lv[F].reshape(-1, 6, 6), (xy - xy0)[F].reshape(-1, 6), w, basis=Bm)
    np.testing.assert_allclose(gen.dc, r.dc, rtol=1e-8, atol=1e-13)


def test_mesh_weighted_ls_object_equals_the_functions():
    from lapservo.control import MeshWeightedLS

    rng = np.random.default_rng(11)
    V, F, T_ref = _mesh_view(8)
    xy, Z = observe(T_ref @ se3_exp(rng.normal(0, 0.01, 6)), V + rng.normal(0, 0.002, V.shape))
    xy0, _ = observe(T_ref, V)
    solver = MeshWeightedLS(F, len(V))
    np.testing.assert_allclose(solver.areas(xy), triangle_areas_2d(xy, F), rtol=1e-12)
    w = rng.uniform(0.0, 2.0, len(F))
    w[: len(F) // 2] = 0.0  # half the mesh unweighted: its depths must not matter
    Z_bad = Z.copy()
    unused = np.setdiff1d(np.arange(len(V)), F[w > 0].ravel())
    Z_bad[unused] = -1.0
    ref = weighted_ls_correction_points(xy, Z, xy - xy0, F, w)
    for _ in range(2):  # buffers are reused between calls
        got = solver.solve(xy, Z_bad, xy - xy0, w)
        np.testing.assert_allclose(got.dc, ref.dc, rtol=1e-9, atol=1e-14)
        assert got.case == ref.case and got.residual == pytest.approx(ref.residual, rel=1e-7)
    assert solver.solve(xy, Z, xy - xy0, np.zeros(len(F))).case == "none"
