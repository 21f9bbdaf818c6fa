"""The estimator's math: basis, Jacobians against finite differences, sigma, depth sampling."""

from __future__ import annotations

import numpy as np
import pytest
from estimation_cases import CAMERA, make_case, rest_surface

from lapservo.estimation.basis import eigenmodes, laplacian, strain_matrix
from lapservo.estimation.model import SurfaceModel, camera_residuals, sample_depth, vertex_sigma


@pytest.fixture(scope="module")
def setup():
    rest, _ = rest_surface(1500)
    basis = eigenmodes(rest.V_world_m, rest.faces, 12)
    model = SurfaceModel(rest.V_world_m, basis.phi, rest.V_world_m[rest.roi_mask].mean(axis=0))
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(0, 0.1, 3), rng.normal(0, 0.01, 3), rng.normal(0, 0.004, 36)])
    return rest, basis, model, x


def test_laplacian_is_symmetric_psd_and_kills_constants(setup):
    rest, *_ = setup
    L, area = laplacian(rest.V_world_m, rest.faces)
    assert abs(L - L.T).max() < 1e-9
    assert np.abs(L @ np.ones(L.shape[0])).max() < 1e-9
    v = np.random.default_rng(0).normal(size=L.shape[0])
    assert v @ (L @ v) > 0
    # lumped areas add up to the surface area of the generated liver (~0.1 m^2 at 21 x 16 x 11 cm)
    assert 0.05 < area.sum() < 0.2


def test_eigenmodes_are_mass_orthonormal_smooth_and_ascending(setup):
    rest, basis, *_ = setup
    _, area = laplacian(rest.V_world_m, rest.faces)
    G = basis.phi.T @ (area[:, None] * basis.phi) / area.sum()
    assert np.abs(G - np.eye(12)).max() < 1e-6  # area-weighted RMS 1, orthogonal
    assert np.all(np.diff(basis.mu) >= -1e-9) and basis.mu[0] > 0
    # the first mode varies over the organ's size (~0.2 m): mu_1 ~ (pi / 0.2 m)^2 within 10x
    assert 20 < basis.mu[0] < 2000
    again = eigenmodes(rest.V_world_m, rest.faces, 12)
    assert np.array_equal(again.phi, basis.phi)  # deterministic


def test_strain_matrix_is_the_mean_square_edge_strain(setup):
    rest, basis, *_ = setup
    V, F = rest.V_world_m, rest.faces
    Q = strain_matrix(V, F, basis.phi)
    C = np.random.default_rng(1).normal(0, 0.002, (12, 3))
    d = basis.phi @ C
    # direct: the same area weights, strain of each edge from the displaced rest positions
    e = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1),
                  axis=0)
    L0 = np.linalg.norm(V[e[:, 1]] - V[e[:, 0]], axis=1)
    L1 = np.linalg.norm((V + 1e-3 * d)[e[:, 1]] - (V + 1e-3 * d)[e[:, 0]], axis=1)
    eps = (L1 - L0) / L0 / 1e-3  # linearised strain (small step)
    fa = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    va = np.zeros(len(V))
    np.add.at(va, F.ravel(), np.repeat(fa / 3, 3))
    w = va[e[:, 0]] + va[e[:, 1]]
    direct = np.sum(w / w.sum() * eps**2)
    assert C.ravel() @ Q @ C.ravel() == pytest.approx(direct, rel=1e-3)
    assert np.all(np.linalg.eigvalsh(Q) > -1e-12)  # an energy: positive semi-definite


def test_position_jacobian_matches_finite_differences(setup):
    rest, basis, model, x = setup
    ids = np.arange(0, 1500, 37)
    P, J = model.jacobian(x, ids)
    assert np.allclose(P, model.positions(x, ids))
    h = 1e-7
    Jn = np.stack([(model.positions(x + h * e, ids) - model.positions(x - h * e, ids)) / (2 * h)
                   for e in np.eye(model.P)], axis=-1)
    assert np.abs(Jn - J).max() < 1e-7 * max(1.0, np.abs(J).max())


def test_row_jacobian_is_rows_times_the_position_jacobian(setup):
    _, _, model, x = setup
    ids = np.arange(3, 1500, 53)
    A = np.random.default_rng(5).normal(size=(len(ids), 2, 3))
    _, J = model.jacobian(x, ids)
    assert np.allclose(model.row_jacobian(x, ids, A), A @ J, atol=1e-12)


def test_surface_residual_jacobian_matches_finite_differences(setup):
    from lapservo.estimation.fit import Observations, _terms

    _, _, model, x = setup
    ids = np.arange(0, 1500, 97)
    rng = np.random.default_rng(6)
    n = rng.normal(size=(len(ids), 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    Q = model.positions(x, ids) + rng.normal(0, 0.002, (len(ids), 3))
    obs = Observations(np.eye(4), CAMERA, np.zeros(0, int), np.zeros((0, 2)), 1.0,
                       sigma_depth_m=0.001, surf_ids=ids, surf_Q=Q, surf_n=n)
    H, g, cost, _ = _terms(model, x, obs)
    h = 1e-7
    g_fd = np.array([(_terms(model, x + h * e, obs)[2] - _terms(model, x - h * e, obs)[2])
                     / (2 * h) for e in np.eye(model.P)])
    assert np.allclose(2 * g, g_fd, rtol=1e-5, atol=1e-6 * np.abs(g_fd).max())


def test_residual_jacobians_match_finite_differences(setup):
    _, _, model, x = setup
    case = make_case("push")
    ids = case.ids
    d = np.random.default_rng(2).normal(0.12, 0.01, len(ids))
    d[::7] = np.nan  # missing depth samples give zero rows

    def f(xv):
        r_uv, J_uv, r_z, J_z = camera_residuals(model, xv, ids, case.T_world_cam, CAMERA, case.uv,
                                                0.7, d, 0.002)
        return np.concatenate([r_uv.ravel(), r_z]), np.concatenate([J_uv.reshape(-1, model.P), J_z])

    r0, J0 = f(x)
    h = 1e-7
    Jn = np.stack([(f(x + h * e)[0] - f(x - h * e)[0]) / (2 * h) for e in np.eye(model.P)], -1)
    assert np.abs(Jn - J0).max() < 1e-6 * np.abs(J0).max()
    assert np.all(J0[2 * len(ids)::7][:, :] == 0) and np.all(r0[2 * len(ids)::7] == 0)


def test_vertex_sigma_is_the_trace_of_the_propagated_covariance(setup):
    _, _, model, x0 = setup
    rng = np.random.default_rng(4)
    ids = np.arange(0, 1500, 101)
    # twice, at other states and covariances: the buffers it keeps per model are refilled
    for x in (x0, x0 + rng.normal(0, 0.05, model.P)):
        A = rng.normal(size=(model.P, model.P)) * 1e-3
        cov = A @ A.T
        _, J = model.jacobian(x, ids)
        ref = np.sqrt(np.einsum("nap,pq,naq->n", J, cov, J))
        assert np.allclose(vertex_sigma(model, x, cov)[ids], ref, rtol=1e-9)
        assert np.allclose(vertex_sigma(model, x, cov, model.local(x))[ids], ref, rtol=1e-9)


def test_spd_solve_is_scipys_cholesky_solve_and_refuses_indefinite_matrices():
    import scipy.linalg as sla

    from lapservo.estimation.fit import spd_solve

    rng = np.random.default_rng(8)
    A = rng.normal(size=(30, 30))
    A = A @ A.T + 0.1 * np.eye(30)
    for B in (rng.normal(size=30), np.eye(30)):
        ref = sla.cho_solve(sla.cho_factor(A), B)
        assert np.array_equal(spd_solve(A, B), ref)  # the same LAPACK calls: the same numbers
        assert np.allclose(A @ spd_solve(A, B), B, atol=1e-9)
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        spd_solve(A - 100.0 * np.eye(30), np.ones(30))


def test_sample_depth_is_bilinear_on_smooth_depth_and_nearest_at_steps():
    D = 0.1 + np.arange(12, dtype=float).reshape(3, 4) * 1e-4  # a smooth slanted plane
    D[0, 0] = 0.0
    out = sample_depth(D, np.array([[1.2, 0.7], [3.4, 1.6], [0.1, 0.2], [-1.0, 0.0], [4.6, 1.0]]))
    assert out[0] == pytest.approx(0.1 + (0.7 * 4 + 1.2) * 1e-4)  # bilinear = the plane
    assert out[1] == pytest.approx(D[2, 3])  # the last column: nearest
    assert np.isnan(out[2:]).all()  # no depth, outside, outside
    D[1, 2] = 0.2  # a depth step (a silhouette): the nearest pixel, not a blend
    assert sample_depth(D, np.array([[1.4, 1.4]]))[0] == pytest.approx(D[1, 1])
