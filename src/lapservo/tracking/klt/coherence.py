"""Local affine maps of mesh neighbourhoods: predictions of lost vertices and the coherence
check of measured ones.

A vertex's local affine map (reference -> current pixels) is fitted on the current positions
of its mesh neighbours, leaving the vertex itself out; it predicts where the vertex should
be. The tracker uses it to place lost vertices (:meth:`NeighbourModel.predict`) and to reject
measurements that do not land where their neighbours put them (:func:`coherence_check`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from lapservo.tracking.klt.geometry import apply_homography, det2, homography_jacobian


def local_affine(
    uv0: np.ndarray,
    uv: np.ndarray,
    nbrs: np.ndarray,
    use: np.ndarray,
    return_A: bool = False,
    rows: np.ndarray | None = None,
) -> tuple[np.ndarray, ...]:
    """Per-vertex affine map from reference to current positions, fitted on its neighbours.

    Args:
        uv0: (N, 2) reference pixels; uv: (N, 2) current pixels (entries not in ``use`` are
            ignored, NaN allowed there).
        nbrs: (N, K) neighbour indices (-1 = none); use: (N,) bool, which vertices may serve
            as neighbours.

    Returns:
        pred (N, 2) position of each vertex predicted by its neighbours' affine map (the vertex
        itself is excluded from its own fit), det (N,) the map's area ratio, count (N,) the
        number of neighbours used. pred/det are NaN where fewer than 3 neighbours are usable.
        With ``return_A`` also A (N, 2, 2), the linear part (current = A @ reference + b),
        NaN where unavailable. With ``rows`` (L,), only those vertices are fitted: ``nbrs`` is
        then (L, K) and the outputs have L rows.
    """
    centre = uv0 if rows is None else uv0[rows]
    use = np.asarray(use, bool)
    have = nbrs >= 0
    j = np.where(have, nbrs, 0)
    m = (have & use[j]).astype(float)  # (L, K) neighbour weights 0/1
    L, K = nbrs.shape
    # Least squares [x y 1] params = [u v] over the neighbours, coordinates centred on the
    # vertex; normal equations by batched matmuls (einsum is several times slower here).
    D = np.empty((L, K, 3))
    D[..., :2] = uv0[j] - centre[:, None, :]
    D[..., 2] = 1.0
    DmT = (D * m[..., None]).transpose(0, 2, 1)
    M = DmT @ D  # (L, 3, 3)
    R = DmT @ np.where(use[:, None], uv, 0.0)[j]  # (L, 3, 2)
    a, b, c = M[:, 0, 0], M[:, 0, 1], M[:, 0, 2]
    d, e, f = M[:, 1, 1], M[:, 1, 2], M[:, 2, 2]
    # Ridge on the linear part only: collinear neighbours then give the affine map closest
    # to a pure translation instead of a singular system.
    ridge = 1e-4 * np.maximum((a + d) / np.maximum(f, 1), 1e-6)
    a = a + ridge
    d = d + ridge
    # Inverse of the symmetric M by cofactors.
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    det_m = a * c00 + b * c01 + c * c02
    count = np.rint(f).astype(int)
    ok = (count >= 3) & (np.abs(det_m) > 0)
    cof = np.stack([c00, c01, c02, c01, c11, c12, c02, c12, c22], axis=1).reshape(L, 3, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        P = (cof @ R) / det_m[:, None, None]  # rows: x, y coefficients, then translation
    P[~ok] = np.nan
    pred = P[:, 2, :]  # the translation, since the fit is centred on the vertex
    A = P[:, :2, :].transpose(0, 2, 1)  # current = A @ reference + b
    det = det2(A)
    if return_A:
        return pred, det, count, A
    return pred, det, count


class Coherence(NamedTuple):
    """Result of :func:`coherence_check`, (N,) rows (NaN / 0 / False outside the candidates)."""

    pred: np.ndarray  #: (N, 2) position predicted by the neighbours' local affine map
    det: np.ndarray  #: (N,) that map's area ratio
    count: np.ndarray  #: (N,) neighbours used
    A: np.ndarray  #: (N, 2, 2) that map's linear part
    resid: np.ndarray  #: (N,) distance of the position from ``pred`` (px)
    coherent: np.ndarray  #: (N,) passes the check (also where it cannot be judged)
    lone: np.ndarray  #: (N,) candidates with too few neighbours, judged by the homography


def coherence_check(
    uv0: np.ndarray,
    pos: np.ndarray,
    nbrs: np.ndarray,
    cand: np.ndarray,
    H: np.ndarray,
    max_px: float,
    model: NeighbourModel | None = None,
    k_nearest: int = 6,
) -> Coherence:
    """Mesh coherence of the candidate measurements ``pos`` (N, 2) (``cand`` (N,) bool).

    Two passes of leave-one-out local affine fits over the candidates (the second without
    the first pass's outliers); a candidate farther than ``max_px`` from its prediction is
    incoherent. Where fewer than 3 mesh neighbours are candidates ("lone" vertices, e.g. at
    the rim of a lost cluster), the local affine map of the ``k_nearest`` coherent candidates
    nearest in the reference image judges instead (needs ``model``, a
    :class:`NeighbourModel`), failing that the global homography ``H``; both with twice the
    tolerance (they reach farther, or ignore local deformation).
    """
    n = pos.shape[0]
    i_c = np.flatnonzero(cand)
    nbrs_c = nbrs[i_c]
    pred = np.full((n, 2), np.nan)
    det = np.full(n, np.nan)
    cnt = np.zeros(n, int)
    A_fit = np.full((n, 2, 2), np.nan)
    pred[i_c], det[i_c], cnt[i_c], A_fit[i_c] = local_affine(
        uv0, pos, nbrs_c, cand, return_A=True, rows=i_c
    )
    resid = np.linalg.norm(pos - pred, axis=1)
    coherent = ~(resid > max_px)  # NaN (too few neighbours) passes here
    if (cand & ~coherent).any():  # refit without the first pass's outliers
        pred[i_c], det[i_c], cnt[i_c], A_fit[i_c] = local_affine(
            uv0, pos, nbrs_c, cand & coherent, return_A=True, rows=i_c
        )
        resid = np.linalg.norm(pos - pred, axis=1)
        coherent = ~(resid > max_px)
    lone = cand & ~np.isfinite(resid)
    if lone.any():
        il = np.flatnonzero(lone)
        ref = np.full((il.size, 2), np.nan)
        use = cand & coherent & ~lone
        if model is not None and use.sum() >= 3:
            near = model.nearest_usable(il, use, min(k_nearest, int(use.sum())))
            ref = local_affine(uv0, pos, near, use, rows=il)[0]
        miss = ~np.isfinite(ref).all(axis=1)
        ref[miss] = apply_homography(H, uv0[il[miss]])
        coherent[il] = np.linalg.norm(pos[il] - ref, axis=1) <= 2.0 * max_px
    return Coherence(pred, det, cnt, A_fit, resid, coherent, lone)


class NeighbourModel:
    """Predictions of vertex positions from their neighbours, for one registration.

    Args:
        uv0: (N, 2) reference pixels.
        nbrs: (N, K) mesh neighbour table (-1 padded).
        n_nearest: length of the lists of nearest vertices in the reference image made here
            (the fallback inside lost clusters).
    """

    def __init__(self, uv0: np.ndarray, nbrs: np.ndarray, n_nearest: int = 48) -> None:
        self.uv0 = uv0
        self.nbrs = nbrs
        self.near_list = nearest_lists(uv0, n_nearest)

    def predict(
        self,
        uv: np.ndarray,
        use: np.ndarray,
        H: np.ndarray,
        rows: np.ndarray | None = None,
        k_nearest: int = 6,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Predicted positions (L, 2) and local affine maps (L, 2, 2) of vertices ``rows``.

        From the mesh neighbours in ``use`` (local affine, leave-one-out); for vertices with
        fewer than 3 such neighbours (e.g. inside a lost cluster), from the ``k_nearest``
        vertices in ``use`` nearest in the reference image; failing that, the homography.
        ``rows`` (L,) indices, default every vertex.
        """
        uv0 = self.uv0
        if rows is None:
            pred, _, _, A = local_affine(uv0, uv, self.nbrs, use, return_A=True)
            rows = np.arange(uv0.shape[0])
        else:
            pred, _, _, A = local_affine(uv0, uv, self.nbrs[rows], use, return_A=True, rows=rows)
        miss = np.flatnonzero(~np.isfinite(pred).all(axis=1))
        iu = np.flatnonzero(use)
        if miss.size and iu.size >= 3:
            near = self.nearest_usable(rows[miss], use, min(k_nearest, iu.size))
            p2, _, _, A2 = local_affine(uv0, uv, near, use, return_A=True, rows=rows[miss])
            pred[miss], A[miss] = p2, A2
        still = ~np.isfinite(pred).all(axis=1)
        if still.any():
            pred[still] = apply_homography(H, uv0[rows[still]])
            A[still] = homography_jacobian(H, uv0[rows[still]])
        return pred, A

    def nearest_usable(self, rows: np.ndarray, use: np.ndarray, k: int) -> np.ndarray:
        """(L, k) the k vertices in ``use`` nearest in the reference image to each of ``rows``
        (never the vertex itself nor one at the same reference pixel; -1 where fewer).

        From the lists of nearest vertices made at registration; rows whose list holds fewer
        than k usable ones are searched in a k-d tree of all usable vertices.
        """
        cand = self.near_list[rows]  # (L, M)
        ok = (cand >= 0) & use[np.maximum(cand, 0)]
        take = ok & (np.cumsum(ok, axis=1) <= k)
        full = take.sum(axis=1) == k
        near = np.full((rows.size, k), -1)
        near[full] = cand[full][take[full]].reshape(-1, k)
        short = np.flatnonzero(~full)
        if short.size:
            iu = np.flatnonzero(use)
            kq = min(k + 2, iu.size)
            dist, idx = cKDTree(self.uv0[iu]).query(self.uv0[rows[short]], k=kq)
            dist, idx = dist.reshape(short.size, kq), idx.reshape(short.size, kq)
            pos = dist > 0
            first = np.argsort(~pos, axis=1, kind="stable")[:, :k]
            near[short] = np.where(
                np.take_along_axis(pos, first, 1), iu[np.take_along_axis(idx, first, 1)], -1
            )
        return near


def nearest_lists(uv0: np.ndarray, m: int) -> np.ndarray:
    """(N, m) indices of each point's m nearest others (at a positive distance), -1 padded."""
    n = uv0.shape[0]
    kq = min(n, m + 4)
    dist, idx = cKDTree(uv0).query(uv0, k=kq)
    dist, idx = dist.reshape(n, kq), idx.reshape(n, kq)
    pos = dist > 0
    first = np.argsort(~pos, axis=1, kind="stable")[:, :m]
    out = np.where(np.take_along_axis(pos, first, 1), np.take_along_axis(idx, first, 1), -1)
    if out.shape[1] < m:
        out = np.concatenate([out, np.full((n, m - out.shape[1]), -1)], axis=1)
    return out
