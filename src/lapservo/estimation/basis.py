"""A smooth low-dimensional deformation basis of a triangle surface: Laplacian eigenmodes.

The displacement of vertex i is ``d_i = sum_k phi_k(i) c_k`` with ``c_k`` in R^3 (metres) and
``phi_k`` the k-th non-constant eigenfunction of the surface Laplacian,
``L phi_k = mu_k M phi_k`` (L the cotangent stiffness matrix, M the lumped vertex areas; Lévy's
manifold harmonics). The eigenfunctions are M-orthogonal and scaled to an area-weighted RMS of 1
over the surface, so ``|c_k|`` is the RMS displacement mode k adds, and the Dirichlet (membrane)
energy of the displacement is ``E = (A/2) sum_k mu_k |c_k|^2`` (A the surface area). The
constant eigenfunction (mu = 0, a translation) is dropped: the organ's rigid motion holds it.
Pure numpy + scipy.sparse; this is the estimator's own model, not the simulator's cell grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from lapservo.errors import InputError


@dataclass(frozen=True)
class ModeBasis:
    """phi (M, K) eigenfunctions (area-weighted RMS 1); mu (K,) eigenvalues (1/m^2, ascending);
    area_m2 the surface area."""

    phi: np.ndarray
    mu: np.ndarray
    area_m2: float


def laplacian(V: np.ndarray, F: np.ndarray, kind: str = "cotan") -> tuple[sp.csr_matrix, np.ndarray]:
    """(L (M, M) symmetric positive semi-definite stiffness, m (M,) lumped vertex areas m^2).

    ``cotan``: ``L_ij = -(cot a_ij + cot b_ij) / 2`` (the angles opposite edge ij);
    ``uniform``: the graph Laplacian scaled by the mean cotan weight of one (unit-free shape)."""
    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    M = len(V)
    e = [V[F[:, (k + 2) % 3]] - V[F[:, (k + 1) % 3]] for k in range(3)]  # edge opposite corner k
    n = np.cross(e[0], e[1])
    dbl_area = np.linalg.norm(n, axis=1)
    if (dbl_area <= 0).any():
        raise InputError(f"rest surface: {(dbl_area <= 0).sum()} degenerate (zero-area) faces")
    rows, cols, w = [], [], []
    for k in range(3):
        a, b = e[(k + 1) % 3], e[(k + 2) % 3]  # the two edges meeting at corner k
        cot = -np.einsum("ij,ij->i", a, b) / dbl_area
        i, j = F[:, (k + 1) % 3], F[:, (k + 2) % 3]
        wk = 0.5 * cot if kind == "cotan" else np.full(len(F), 0.5)
        rows += [i, j]
        cols += [j, i]
        w += [wk, wk]
    W = sp.csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), (M, M))
    L = sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W
    area = np.zeros(M)
    np.add.at(area, F.ravel(), np.repeat(dbl_area / 6.0, 3))
    return L.tocsr(), area


def eigenmodes(V: np.ndarray, F: np.ndarray, n_modes: int, kind: str = "cotan") -> ModeBasis:
    """The ``n_modes`` lowest non-constant Laplacian eigenfunctions of the surface (V, F).

    Deterministic (fixed start vector). Cost: one sparse shift-invert Lanczos, ~0.15 s at 1,500
    vertices, ~2.5 s at 12,226 (docs/estimation.md). Raises InputError when the mesh has fewer
    vertices than modes + 2."""
    M = len(V)
    K = int(n_modes)
    if K == 0:
        return ModeBasis(np.zeros((M, 0)), np.zeros(0), float(laplacian(V, F, kind)[1].sum()))
    if K + 2 >= M:
        raise InputError(f"n_modes = {K} needs a mesh of more than {K + 2} vertices, got {M}")
    L, area = laplacian(V, F, kind)
    A = float(area.sum())
    Mm = sp.diags(area)
    v0 = np.cos(np.arange(M) * 0.7) + 1.5  # deterministic start vector
    # shift-invert just below 0: the smallest eigenvalues, the constant mode first
    mu, phi = spla.eigsh(L, k=K + 1, M=Mm, sigma=-1e-3 * float(L.diagonal().mean() / area.mean()),
                         which="LM", v0=v0)
    order = np.argsort(mu)
    mu, phi = mu[order][1:], phi[:, order][:, 1:]
    phi = phi / np.sqrt((area[:, None] * phi**2).sum(axis=0) / A)  # area-weighted RMS 1
    sign = np.sign(phi[np.argmax(np.abs(phi), axis=0), np.arange(K)])
    return ModeBasis(phi * sign, np.maximum(mu, 1e-12), A)


def strain_matrix(V: np.ndarray, F: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """(3K, 3K) Q with ``vec(C)^T Q vec(C)`` the area-weighted mean square of the linearised
    edge strain of the displacement ``phi C`` (a membrane / stretching energy).

    Edge e = (i, j) of rest length l_e and direction n_e: strain
    ``eps_e = n_e . (d_j - d_i) / l_e``, weighted by the area of its faces over the total. A
    displacement along the normals of a flat region has no first-order strain (bending is
    left to the Dirichlet prior): the surface may bend, not stretch, as shape-from-template
    assumes of an organ's surface."""
    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    K = phi.shape[1]
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    e = np.unique(np.sort(e, axis=1), axis=0)
    fa = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    A = fa.sum()
    vert_area = np.zeros(len(V))
    np.add.at(vert_area, F.ravel(), np.repeat(fa / 3.0, 3))
    d = V[e[:, 1]] - V[e[:, 0]]
    length = np.linalg.norm(d, axis=1)
    n = d / length[:, None]
    w = (vert_area[e[:, 0]] + vert_area[e[:, 1]]) / 6.0 / A  # ~ the area an edge stands for
    dphi = (phi[e[:, 1]] - phi[e[:, 0]]) / length[:, None]  # (E, K)
    G = (dphi[:, :, None] * n[:, None, :]).reshape(len(e), 3 * K)  # column k*3 + a
    Gw = G * np.sqrt(w / w.sum())[:, None]
    return Gw.T @ Gw
