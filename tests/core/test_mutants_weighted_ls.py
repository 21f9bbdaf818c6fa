"""Behaviour of lapservo.control.weighted_ls that its mutants changed unseen (docs/reliability.md,
"Mutation testing"): every field of every result (the empty correction, one active triangle,
the three rank cases with and without a trocar basis, the residual), the rank tolerance as
given, vertices no weighted face uses, and every refusal in its exact words."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.control.weighted_ls import (
    MeshWeightedLS,
    weighted_ls_correction,
    weighted_ls_correction_mesh,
    weighted_ls_correction_points,
)
from lapservo.features.points import point_interaction_matrices
from lapservo.geometry import grid_mesh

RNG = np.random.default_rng(7)


def setup_function():
    """Each test draws the same numbers, whichever tests ran before it."""
    global RNG
    RNG = np.random.default_rng(7)


def _mesh():
    """A 4 x 4 grid seen 0.5 m away in normalized coordinates, one extra vertex at the end that
    no face uses (its depth 0: it must be ignored), and per-vertex errors of about 1e-3."""
    V, F = grid_mesh(4, 0.2)
    xy = V[:, :2] / 0.5
    Z = 0.5 + 0.05 * V[:, 0]
    err = 1e-3 * RNG.normal(size=xy.shape)
    xy = np.r_[xy, [[0.3, 0.3]]]
    Z = np.r_[Z, 0.0]
    err = np.r_[err, [[0.1, 0.1]]]
    return xy, Z, err, F


def _stacked(xy, Z, err, F, w):
    """The same problem as weighted_ls_correction's primitives: 3 points a triangle."""
    L = point_interaction_matrices(xy[F].reshape(-1, 2), Z[F].reshape(-1)).reshape(len(F), 6, 6)
    return weighted_ls_correction(L, err[F].reshape(len(F), 6), w)


def _all(xy, Z, err, F, w, basis=None):
    """The result of the mesh, points and reused-array paths (the mesh one without a basis)."""
    Lv = point_interaction_matrices(xy, np.where(Z > 0, Z, 1.0))
    out = [weighted_ls_correction_points(xy, Z, err, F, w, basis=basis),
           MeshWeightedLS(F, len(xy)).solve(xy, Z, err, w, basis=basis)]
    if basis is None:
        out.append(weighted_ls_correction_mesh(Lv, err, F, w))
    return out


def _same(a, b):
    np.testing.assert_allclose(a.dc, b.dc, rtol=1e-9, atol=1e-15)
    assert (a.case, a.rank, a.n_rows) == (b.case, b.rank, b.n_rows)
    assert a.residual == pytest.approx(b.residual, rel=1e-9, abs=1e-7)  # sqrt of a rounded 0


def _empty(r):
    assert r.dc.shape == (6,) and not r.dc.any()
    assert (r.case, r.rank, r.n_rows, r.residual) == ("none", 0, 0, 0.0)


# ---------------------------------------------------------------- results

def test_no_weight_gives_the_empty_correction_on_every_path():
    xy, Z, err, F = _mesh()
    w = np.zeros(len(F))
    for r in _all(xy, Z, err, F, w):
        _empty(r)
    _empty(weighted_ls_correction(RNG.normal(size=(3, 2, 6)), RNG.normal(size=(3, 2)), [0, 0, 0]))


def test_one_weighted_triangle_is_solved_on_every_path():
    xy, Z, err, F = _mesh()
    w = np.zeros(len(F))
    w[4] = 2.0
    want = _stacked(xy, Z, err, F, w)
    assert want.n_rows == 6 and want.case == "full_column"
    for r in _all(xy, Z, err, F, w):
        _same(r, want)


def test_the_paths_agree_and_report_the_rows_residual():
    xy, Z, err, F = _mesh()
    w = RNG.uniform(0.5, 2.0, len(F))
    w[::5] = 0.0
    want = _stacked(xy, Z, err, F, w)
    n_act = int((w > 0).sum())
    assert want.case == "full_column" and want.rank == 6 and want.n_rows == 6 * n_act
    # the residual is ||W dc + E|| of the weighted rows, small here (under 1)
    L = point_interaction_matrices(xy[F].reshape(-1, 2), Z[F].reshape(-1)).reshape(len(F), 6, 6)
    W = (L * w[:, None, None]).reshape(-1, 6)
    E = (err[F].reshape(len(F), 6) * w[:, None]).reshape(-1)
    assert want.residual == pytest.approx(np.linalg.norm(W @ want.dc + E), rel=1e-9)
    assert 0 < want.residual < 1
    for r in _all(xy, Z, err, F, w):
        _same(r, want)


def test_a_basis_restricts_every_path_to_its_span():
    xy, Z, err, F = _mesh()
    w = RNG.uniform(0.5, 2.0, len(F))
    B = np.linalg.qr(RNG.normal(size=(6, 4)))[0]
    a, b = _all(xy, Z, err, F, w, basis=B)
    _same(a, b)
    assert a.case == "full_column" and a.rank == 4
    np.testing.assert_allclose(B @ (B.T @ a.dc), a.dc, atol=1e-12)  # in the span


def test_few_rows_take_the_minimum_norm_solve_in_the_basis_too():
    L, e = RNG.normal(size=(2, 2, 6)), 1e-3 * RNG.normal(size=(2, 2))
    r = weighted_ls_correction(L, e, [1.0, 2.0])
    W = (L * np.array([1.0, 2.0])[:, None, None]).reshape(-1, 6)
    E = (e * np.array([1.0, 2.0])[:, None]).reshape(-1)
    assert (r.case, r.rank, r.n_rows) == ("full_row", 4, 4)
    np.testing.assert_allclose(r.dc, -np.linalg.pinv(W) @ E, atol=1e-12)  # minimum norm
    assert r.residual < 1e-12  # 4 independent rows: met exactly
    B = np.linalg.qr(RNG.normal(size=(6, 5)))[0]
    rb = weighted_ls_correction(L, e, [1.0, 2.0], basis=B)
    assert (rb.case, rb.rank, rb.n_rows) == ("full_row", 4, 4) and rb.residual < 1e-12
    np.testing.assert_allclose(B @ (B.T @ rb.dc), rb.dc, atol=1e-12)
    np.testing.assert_allclose(rb.dc, -B @ np.linalg.pinv(W @ B) @ E, atol=1e-12)
    # 5 rows, a 4-column basis: enough rows for the subspace, solved in it
    L5, e5 = RNG.normal(size=(5, 1, 6)), 1e-3 * RNG.normal(size=(5, 1))
    r4 = weighted_ls_correction(L5, e5, np.ones(5), basis=B[:, :4])
    assert (r4.case, r4.rank, r4.n_rows) == ("full_column", 4, 5)


def test_the_rank_tolerance_is_the_one_given():
    U = np.linalg.qr(RNG.normal(size=(8, 8)))[0]
    s = np.array([1, 1, 1, 1, 1, 1e-4])
    W = U[:, :6] @ np.diag(s) @ np.linalg.qr(RNG.normal(size=(6, 6)))[0]
    L, e = W.reshape(4, 2, 6), 1e-3 * RNG.normal(size=(4, 2))
    assert weighted_ls_correction(L, e, np.ones(4)).case == "full_column"  # 1e-4 > 1e-6
    r = weighted_ls_correction(L, e, np.ones(4), rank_tol=1e-3)
    assert (r.case, r.rank, r.n_rows) == ("none", 5, 8) and not r.dc.any() and r.dc.shape == (6,)
    assert r.residual == pytest.approx(np.linalg.norm(e))  # nothing corrected
    W5 = np.linalg.qr(RNG.normal(size=(5, 5)))[0] @ np.diag([1, 1, 1, 1, 1e-4]) @ \
        np.linalg.qr(RNG.normal(size=(6, 6)))[0][:5]
    L5, e5 = W5.reshape(5, 1, 6), 1e-3 * RNG.normal(size=(5, 1))
    assert weighted_ls_correction(L5, e5, np.ones(5)).case == "full_row"
    r5 = weighted_ls_correction(L5, e5, np.ones(5), rank_tol=1e-3)
    assert (r5.case, r5.rank, r5.n_rows) == ("none", 4, 5) and r5.dc.shape == (6,)
    assert r5.residual == pytest.approx(np.linalg.norm(e5)) and not r5.dc.any()
    xy, Z, err, F = _mesh()  # and on the point paths: a huge tolerance leaves nothing
    for rr in _all(xy, Z, err, F, np.ones(len(F))):
        assert rr.case == "none" or rr.rank == 6
    for rr in (weighted_ls_correction_points(xy, Z, err, F, np.ones(len(F)), rank_tol=0.99),
               MeshWeightedLS(F, len(xy)).solve(xy, Z, err, np.ones(len(F)), rank_tol=0.99)):
        assert rr.case == "none" and rr.rank < 6 and rr.dc.shape == (6,) and not rr.dc.any()
        assert rr.n_rows == 6 * len(F) and rr.residual > 0


def test_a_rank_deficient_problem_reports_its_rank_after_rounding():
    W = np.random.default_rng(0).normal(size=(12, 6))
    W[:, 5] = W[:, 4]  # two equal columns: W^T W has an eigenvalue of -4e-16 by rounding
    assert np.linalg.eigvalsh(W.T @ W).min() < 0
    r = weighted_ls_correction(W.reshape(6, 2, 6), 1e-3 * np.ones((6, 2)), np.ones(6))
    assert (r.case, r.rank, r.n_rows) == ("none", 5, 12)


def test_zero_weights_add_no_rows_and_weights_may_come_as_a_column():
    L, e = RNG.normal(size=(3, 2, 6)), RNG.normal(size=(3, 2))
    r = weighted_ls_correction(L, e, np.array([[1.0], [0.0], [1.0]]))
    assert r.n_rows == 4 and r.case == "full_row"


# ---------------------------------------------------------------- refusals

def test_weighted_ls_inputs_are_refused_in_words():
    L, e, w = np.ones((3, 2, 6)), np.ones((3, 2)), np.ones(3)
    for bad in ((np.ones((3, 2, 5)), e, w), (L, np.ones((3, 3)), w), (L, e, np.ones(2)),
                (np.ones((3, 6)), e, w)):
        with pytest.raises(ValueError, match=r"^need Ls \(P,k,6\), errors \(P,k\), weights "
                           r"\(P,\); got \("):
            weighted_ls_correction(*bad)
    nan_L, nan_e = L.copy(), e.copy()
    nan_L[0, 0, 0] = nan_e[1, 1] = np.nan
    for bad in ((L, e, [1, -1, 1]), (L, e, [1, np.nan, 1]), (nan_L, e, w), (L, nan_e, w)):
        with pytest.raises(ValueError, match="^weights must be >= 0 and all inputs finite$"):
            weighted_ls_correction(*bad)


def test_mesh_and_point_inputs_are_refused_in_words():
    xy, Z, err, F = _mesh()
    T = len(F)
    Lv = point_interaction_matrices(xy, np.where(Z > 0, Z, 1.0))
    for bad in ((Lv[:, :, :5], err, F), (Lv, err[:, :1], F), (Lv, err, F[:, :2]),
                (Lv, err, F.reshape(-1))):
        with pytest.raises(ValueError, match=r"^need L \(N,2,6\), err \(N,2\), faces \(T,3\); got"):
            weighted_ls_correction_mesh(*bad, np.ones(T))
    msg = rf"^weights must be \(T,\) = \({T},\), finite and >= 0$"
    for w in (np.ones(T - 1), -np.ones(T), np.full(T, np.nan)):
        with pytest.raises(ValueError, match=msg):
            weighted_ls_correction_mesh(Lv, err, F, w)
        with pytest.raises(ValueError, match=msg):
            weighted_ls_correction_points(xy, Z, err, F, w)
        with pytest.raises(ValueError, match=msg):
            MeshWeightedLS(F, len(xy)).solve(xy, Z, err, w)
    w = np.ones(T)
    for kw in ({"xy_ref": xy}, {"Z_ref": Z}, {}):
        with pytest.raises(ValueError, match="^interaction 'desired' needs xy_ref and Z_ref$"):
            weighted_ls_correction_points(xy, Z, err, F, w, "desired", **kw)
    with pytest.raises(ValueError, match="^interaction 'foo' is not current, desired or mean$"):
        weighted_ls_correction_points(xy, Z, err, F, w, "foo")
    Zbad = Z.copy()
    Zbad[0] = 0.0  # a weighted vertex at depth 0
    with pytest.raises(ValueError, match=r"^non-finite interaction rows \(check depths Z > 0 of "
                       r"weighted vertices\)$"), np.errstate(divide="ignore"):
        weighted_ls_correction_points(xy, Zbad, err, F, w)


def test_mesh_faces_are_refused_with_their_indices():
    n = 5
    ok = np.array([[0, 1, 2], [2, 3, 4]])
    MeshWeightedLS(ok, n)
    for bad in (ok[:, :2], ok.reshape(-1), np.array([[0, 1, -1]]), np.array([[0, 1, n]])):
        with pytest.raises(ValueError, match=rf"^faces must be \(T, 3\) indices in \[0, {n}\), "
                           r"got \("):
            MeshWeightedLS(bad, n)


def test_the_point_paths_take_weights_as_a_column_too():
    xy, Z, err, F = _mesh()
    w = RNG.uniform(0.5, 2.0, len(F))
    Lv = point_interaction_matrices(xy, np.where(Z > 0, Z, 1.0))
    _same(weighted_ls_correction_mesh(Lv, err, F, w[:, None]),
          weighted_ls_correction_mesh(Lv, err, F, w))
    _same(weighted_ls_correction_points(xy, Z, err, F, w[:, None]),
          weighted_ls_correction_points(xy, Z, err, F, w))
