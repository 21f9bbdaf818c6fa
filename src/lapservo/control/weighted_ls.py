"""Ch. 5 weighted least-squares camera correction (eq. 5.20-5.22, 5.34-5.40, Algorithm 1).

The thesis stacks ``W = [w_i dPi/dc]`` and ``IM - IM0 = [w_i (im_i - im0_i)]`` and writes
``c = gamma(s) + W^+ (IM - IM0)``. With the ViSP sign of the interaction matrix (ds/dt = L v,
docs/method.md conventions) the correction that brings the current features ``im`` to the reference ``im0`` is

    dc = -W^+ (IM - IM0),      applied as  T_world_cam <- T_world_cam @ se3_exp(dc),

a camera twist (metres, radians) in the camera's own OpenCV frame. (The thesis's sign matches its own
negated matrix 5.16.) Tested: a rigid translation of the object by d is compensated by a camera
translation of d.

Rank cases (eq. 5.38-5.40), decided on the singular values s of W with the relative tolerance
``rank_tol`` (s_k counts when s_k > rank_tol * s_max; default :data:`lapservo.control.RANK_RTOL`
= 1e-6, i.e. a direction seen a million times weaker than the best one is treated as unobserved).
This is the rule of the IBVS pseudo-inverse (ViSP's svThreshold, :func:`lapservo.control.ibvs.pinv`):
with the normal equations the singular values are ``sqrt`` of the eigenvalues of W^T W, compared
the same way (:func:`lapservo.control.ibvs.rank_of_singular_values`).
- ``full_column``: rank 6 -> dc = -(W^T W)^-1 W^T E
- ``full_row``: fewer than 6 rows, all independent -> dc = -W^T (W W^T)^-1 E (minimum norm)
- ``none``: otherwise, dc = 0 (keep the reference configuration).

Efficiency: for point features of a mesh, W^T W = sum_v omega_v L_v^T L_v with per-vertex weights
``omega_v = sum_{faces f with v} w_f^2`` (triangles share vertices), so the solve costs O(N) in the
number of vertices with no loop over triangles (:func:`weighted_ls_correction_mesh`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lapservo.control.ibvs import RANK_RTOL, rank_of_singular_values

# Defined in lapservo.trocar; re-exported because lapservo.control's __init__ imports it from here.
from lapservo.trocar import rcm_twist_basis as rcm_twist_basis

RANK_CASES = ("full_column", "full_row", "none")


@dataclass(frozen=True)
class LSCorrection:
    """dc: (6,) camera twist; case: one of RANK_CASES; rank: rank of W; n_rows: rows with w > 0;
    residual: ||W dc + E|| after the correction (weighted feature units)."""

    dc: np.ndarray
    case: str
    rank: int
    n_rows: int
    residual: float


def _solve_normal(
    H: np.ndarray,
    g: np.ndarray,
    EtE: float,
    n_rows: int,
    rank_tol: float,
    basis: np.ndarray | None = None,
):
    """Full-column-rank solve of the normal equations, optionally in a twist subspace.

    With ``basis`` B (6, k) the twist is restricted to ``dc = B u`` (e.g. the motions a scope can
    make through its trocar): ``u = -(B^T H B)^-1 B^T g`` and full column rank means rank k.
    """
    B = None if basis is None else np.asarray(basis, dtype=float)
    Hr, gr = (H, g) if B is None else (B.T @ H @ B, B.T @ g)
    k = Hr.shape[0]
    lam, Q = np.linalg.eigh(Hr)
    lam = np.clip(lam, 0.0, None)
    rank = rank_of_singular_values(np.sqrt(lam), rank_tol)
    if rank == k:
        u = -(Q @ ((Q.T @ gr) / lam))
        dc = u if B is None else B @ u
        res2 = EtE + 2.0 * g @ dc + dc @ H @ dc
        return dc, "full_column", rank, float(np.sqrt(max(res2, 0.0)))
    return None, None, rank, None


def weighted_ls_correction(
    Ls: np.ndarray,
    errors: np.ndarray,
    weights: np.ndarray,
    rank_tol: float = RANK_RTOL,
    basis: np.ndarray | None = None,
) -> LSCorrection:
    """Weighted LS correction over P primitives with k features each.

    Args:
        Ls: (P, k, 6) interaction matrices (at current, desired or mean state).
        errors: (P, k) feature errors im - im0 (current minus reference).
        weights: (P,) non-negative weights w_i.
        rank_tol: relative singular-value tolerance of the rank test (default RANK_RTOL).
        basis: optional (6, k) twist basis; the correction is restricted to its span
            (e.g. :func:`lapservo.trocar.rcm_twist_basis`), and the rank cases count k columns.
    """
    L = np.asarray(Ls, dtype=float)
    e = np.asarray(errors, dtype=float)
    w = np.asarray(weights, dtype=float).reshape(-1)
    if L.ndim != 3 or L.shape[2] != 6 or e.shape != L.shape[:2] or w.shape != (L.shape[0],):
        raise ValueError(
            f"need Ls (P,k,6), errors (P,k), weights (P,); got {L.shape}, {e.shape}, {w.shape}"
        )
    if (w < 0).any() or not (
        np.isfinite(w).all() and np.isfinite(L).all() and np.isfinite(e).all()
    ):
        raise ValueError("weights must be >= 0 and all inputs finite")
    act = w > 0
    W = (L[act] * w[act, None, None]).reshape(-1, 6)
    E = (e[act] * w[act, None]).reshape(-1)
    return _finish(W.T @ W, W.T @ E, float(E @ E), W, E, rank_tol, basis)


def _finish(H, g, EtE, W_small, E_small, rank_tol, basis=None) -> LSCorrection:
    """The rank cases of the weighted rows ``W_small`` (M, 6) and errors ``E_small`` (M,), with
    their normal equations ``H = W^T W``, ``g = W^T E``, ``EtE = E^T E``."""
    n_rows = int(W_small.shape[0])
    k = 6 if basis is None else np.asarray(basis).shape[1]
    if n_rows >= k:
        dc, case, rank, res = _solve_normal(H, g, EtE, n_rows, rank_tol, basis)
        if case is not None:
            return LSCorrection(dc, case, rank, n_rows, res)
        return LSCorrection(np.zeros(6), "none", rank, n_rows, float(np.sqrt(EtE)))
    if n_rows == 0:
        return LSCorrection(np.zeros(6), "none", 0, 0, 0.0)
    Wb = W_small if basis is None else W_small @ np.asarray(basis, dtype=float)
    rank = rank_of_singular_values(np.linalg.svd(Wb, compute_uv=False), rank_tol)
    if rank == n_rows:
        u = -Wb.T @ np.linalg.solve(Wb @ Wb.T, E_small)
        dc = u if basis is None else np.asarray(basis, dtype=float) @ u
        return LSCorrection(
            dc, "full_row", rank, n_rows, float(np.linalg.norm(W_small @ dc + E_small))
        )
    return LSCorrection(np.zeros(6), "none", rank, n_rows, float(np.linalg.norm(E_small)))


def weighted_ls_correction_mesh(
    L_vertices: np.ndarray,
    err_vertices: np.ndarray,
    faces: np.ndarray,
    weights: np.ndarray,
    rank_tol: float = RANK_RTOL,
) -> LSCorrection:
    """Same solve as :func:`weighted_ls_correction` on triangles' point features, in O(N).

    Args:
        L_vertices: (N, 2, 6) per-vertex point interaction matrices.
        err_vertices: (N, 2) per-vertex errors im - im0 (normalized coordinates).
        faces: (T, 3) vertex indices of the triangles.
        weights: (T,) non-negative triangle weights.

    Equivalent to stacking the 6 rows of every triangle scaled by its weight (tested).
    """
    L = np.asarray(L_vertices, dtype=float)
    e = np.asarray(err_vertices, dtype=float)
    f = np.asarray(faces)
    w = np.asarray(weights, dtype=float).reshape(-1)
    n = L.shape[0]
    if L.shape != (n, 2, 6) or e.shape != (n, 2) or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(
            f"need L (N,2,6), err (N,2), faces (T,3); got {L.shape}, {e.shape}, {f.shape}"
        )
    if w.shape != (f.shape[0],) or (w < 0).any() or not np.isfinite(w).all():
        raise ValueError(f"weights must be (T,) = ({f.shape[0]},), finite and >= 0")
    act = w > 0
    n_act = int(act.sum())
    if n_act == 0:
        return LSCorrection(np.zeros(6), "none", 0, 0, 0.0)
    # Every triangle adds 6 rows, so W has >= 6 rows: only the full-column or the no-correction
    # case can occur here (full_row needs fewer than 6 rows, see weighted_ls_correction).
    w2 = np.where(act, w * w, 0.0)
    sq = np.sqrt(_vertex_weights(f[:, 0], f[:, 1], f[:, 2], w2, n))
    Ls = (L * sq[:, None, None]).reshape(-1, 6)
    es = (e * sq[:, None]).reshape(-1)
    return _solve_rows(Ls.T, es, n_act * 6, rank_tol, None)


def _vertex_weights(f0, f1, f2, w2: np.ndarray, n: int) -> np.ndarray:
    """(N,) omega_v = sum of w_f^2 over the faces f that use vertex v (face columns f0, f1, f2)."""
    omega = np.bincount(f0, weights=w2, minlength=n)
    omega += np.bincount(f1, weights=w2, minlength=n)
    omega += np.bincount(f2, weights=w2, minlength=n)
    return omega


def _point_rows(
    x: np.ndarray, y: np.ndarray, s: np.ndarray, siz: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """(6, 2N) transposed point interaction matrix with row k scaled by s_k: x-rows then y-rows.

    ``x``, ``y``: (N,) normalized coordinates; ``siz``: (N,) s / Z. Written row by row in place
    into ``out`` (or a new array): no (N, 2, 6) array, few temporaries.
    """
    n = x.size
    A = np.empty((6, 2 * n)) if out is None else out
    ax, ay = A[:, :n], A[:, n:]
    np.negative(siz, out=ax[0])
    ax[1] = 0.0
    np.multiply(x, siz, out=ax[2])
    np.multiply(x, s, out=ax[5])  # x s, reused below
    np.multiply(y, ax[5], out=ax[3])  # x y s
    np.multiply(x, ax[5], out=ax[4])
    ax[4] += s
    np.negative(ax[4], out=ax[4])  # -(1 + x^2) s
    np.negative(ax[3], out=ay[4])  # -x y s
    np.negative(ax[5], out=ay[5])  # -x s
    np.multiply(y, s, out=ax[5])  # y s
    ay[0] = 0.0
    np.negative(siz, out=ay[1])
    np.multiply(y, siz, out=ay[2])
    np.multiply(y, ax[5], out=ay[3])
    ay[3] += s  # (1 + y^2) s
    return A


def _solve_rows(
    A: np.ndarray, es: np.ndarray, n_rows: int, rank_tol: float, basis: np.ndarray | None
) -> LSCorrection:
    """Rank-case solve of min ||A^T dc + es|| from the transposed weighted rows A (6, M)."""
    if not np.isfinite(A).all():
        raise ValueError("non-finite interaction rows (check depths Z > 0 of weighted vertices)")
    EtE = float(es @ es)
    dc, case, rank, res = _solve_normal(A @ A.T, A @ es, EtE, n_rows, rank_tol, basis)
    if case is None:
        return LSCorrection(np.zeros(6), "none", rank, n_rows, float(np.sqrt(EtE)))
    return LSCorrection(dc, case, rank, n_rows, res)


def weighted_ls_correction_points(
    xy: np.ndarray,
    Z: np.ndarray,
    err: np.ndarray,
    faces: np.ndarray,
    weights: np.ndarray,
    interaction: str = "current",
    xy_ref: np.ndarray | None = None,
    Z_ref: np.ndarray | None = None,
    rank_tol: float = RANK_RTOL,
    basis: np.ndarray | None = None,
) -> LSCorrection:
    """Fast path of :func:`weighted_ls_correction_mesh` for point features (no (N,2,6) array).

    Builds the weighted, transposed point interaction matrix row by row (contiguous writes) and
    its normal equations directly. ``interaction`` picks L at (xy, Z) = current, at
    (xy_ref, Z_ref) = desired, or their mean.

    Args:
        xy, err: (N, 2) current normalized coordinates and errors xy - xy_ref.
        Z: (N,) current depths (> 0 where a weighted face uses the vertex).
        faces: (T, 3) vertex indices; weights: (T,) >= 0.
        basis: optional (6, k) twist basis (see :func:`weighted_ls_correction`).
    """
    f = np.asarray(faces)
    w = np.asarray(weights, dtype=float).reshape(-1)
    n = len(xy)
    if w.shape != (f.shape[0],) or (w < 0).any() or not np.isfinite(w).all():
        raise ValueError(f"weights must be (T,) = ({f.shape[0]},), finite and >= 0")
    n_act = int(np.count_nonzero(w))
    if n_act == 0:
        return LSCorrection(np.zeros(6), "none", 0, 0, 0.0)
    omega = _vertex_weights(f[:, 0], f[:, 1], f[:, 2], w * w, n)
    used = omega > 0
    all_used = bool(used.all())

    def sel(a):
        a = np.asarray(a, dtype=float)
        return a if all_used else a[used]

    s = np.sqrt(omega if all_used else omega[used])

    def rows(pts, depth):
        p = sel(pts)
        return _point_rows(
            np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]), s, s / sel(depth)
        )

    if interaction == "current":
        A = rows(xy, Z)
    elif interaction in ("desired", "mean"):
        if xy_ref is None or Z_ref is None:
            raise ValueError(f"interaction {interaction!r} needs xy_ref and Z_ref")
        A = rows(xy_ref, Z_ref)
        if interaction == "mean":
            A += rows(xy, Z)
            A *= 0.5
    else:
        raise ValueError(f"interaction {interaction!r} is not current, desired or mean")
    e = sel(err)
    es = np.empty(2 * len(s))
    np.multiply(e[:, 0], s, out=es[: len(s)])
    np.multiply(e[:, 1], s, out=es[len(s) :])
    return _solve_rows(A, es, n_act * 6, rank_tol, basis)


class MeshWeightedLS:
    """Per-frame ch. 5 solve on a fixed triangle mesh, with every work array allocated once.

    The same maths as :func:`weighted_ls_correction_points` (L at the given points) and
    :func:`lapservo.geometry.triangle_areas_2d`, for a control loop that solves every frame on the
    same topology: face columns are gathered from contiguous index arrays and all intermediate
    arrays are reused (at 20k+ triangles fresh temporaries cost more in page faults than the
    arithmetic). Results alias internal buffers until the next call; copy them to keep them.

    Args:
        faces: (T, 3) vertex indices; n_vertices: N.
    """

    def __init__(self, faces: np.ndarray, n_vertices: int) -> None:
        f = np.asarray(faces)
        if f.ndim != 2 or f.shape[1] != 3 or (f.size and (f.min() < 0 or f.max() >= n_vertices)):
            raise ValueError(f"faces must be (T, 3) indices in [0, {n_vertices}), got {f.shape}")
        self.n, self.t = int(n_vertices), int(f.shape[0])
        self.cols = [np.ascontiguousarray(f[:, k], dtype=np.intp) for k in range(3)]
        self._g = np.empty((6, self.t))  # gathered x0, x1, x2, y0, y1, y2
        self._area = np.empty(self.t)
        self._x = np.empty(self.n)
        self._y = np.empty(self.n)
        self._s = np.empty(self.n)
        self._siz = np.empty(self.n)
        self._A = np.empty((6, 2 * self.n))
        self._es = np.empty(2 * self.n)

    def areas(self, xy: np.ndarray) -> np.ndarray:
        """(T,) signed image areas (same convention as ``triangle_areas_2d``)."""
        self._x[:] = xy[:, 0]
        self._y[:] = xy[:, 1]
        g = self._g
        for k, c in enumerate(self.cols):
            np.take(self._x, c, out=g[k])
            np.take(self._y, c, out=g[3 + k])
        g[1] -= g[0]
        g[2] -= g[0]
        g[4] -= g[3]
        g[5] -= g[3]
        np.multiply(g[1], g[5], out=self._area)
        g[4] *= g[2]
        self._area -= g[4]
        self._area *= 0.5
        return self._area

    def solve(
        self,
        xy: np.ndarray,
        Z: np.ndarray,
        err: np.ndarray,
        weights: np.ndarray,
        rank_tol: float = RANK_RTOL,
        basis: np.ndarray | None = None,
    ) -> LSCorrection:
        """Weighted LS correction with L at (xy, Z); vertices no weighted face uses are ignored
        (their depth may be anything)."""
        w = np.asarray(weights, dtype=float)
        if w.shape != (self.t,) or (w < 0).any() or not np.isfinite(w).all():
            raise ValueError(f"weights must be (T,) = ({self.t},), finite and >= 0")
        n_act = int(np.count_nonzero(w))
        if n_act == 0:
            return LSCorrection(np.zeros(6), "none", 0, 0, 0.0)
        s = np.sqrt(_vertex_weights(*self.cols, w * w, self.n), out=self._s)
        siz = self._siz
        siz[:] = 0.0
        np.divide(s, Z, out=siz, where=s > 0)
        self._x[:] = xy[:, 0]
        self._y[:] = xy[:, 1]
        A = _point_rows(self._x, self._y, s, siz, out=self._A)
        n = self.n
        es = self._es
        np.multiply(err[:, 0], s, out=es[:n])
        np.multiply(err[:, 1], s, out=es[n:])
        return _solve_rows(A, es, n_act * 6, rank_tol, basis)
