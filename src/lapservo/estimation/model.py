"""The parametrised surface and its residuals: rigid motion of the rest mesh plus mode displacements.

State ``x = (w, t, vec(C))`` of size ``P = 6 + 3K``: w (3,) rotation vector (rad), t (3,)
translation (m), C (K, 3) mode coefficients (m) in the organ's rest axes, row-major. With
``R = exp(w)``, rest points X (M, 3), their centroid c and modes phi (M, K)::

    P_i(x) = R (X_i - c + phi_i C) + c + t                                  (world, m)

Residuals of one frame (camera pose T_world_cam = (R_wc, t_wc), P_cam = R_wc^T (P - t_wc)):

    r_uv = (pi(P_cam,i) - uv_i) / sigma_px            tracked pixels (2 per vertex)
    r_z  = (Z_cam,i - d_i) / sigma_d                  depth image at the tracked pixel

Jacobians (tested against finite differences): ``dP/dw = -[R y]_x J_l(w)``, ``dP/dt = I``,
``dP/dC_ka = phi_ik R e_a``; ``d pi / dP_cam = [[fx/Z, 0, -fx X/Z^2], [0, fy/Z, -fy Y/Z^2]]``.
"""

from __future__ import annotations

import numpy as np

from lapservo.camera import PinholeCamera
from lapservo.geometry import _left_jacobian, skew, so3_exp

#: E[a, b, c] = skew(e_c)[a, b]: the cross-product tensor
_E = np.stack([skew(e) for e in np.eye(3)], axis=-1)


class SurfaceModel:
    """Rest points X (M, 3) and modes phi (M, K): positions and Jacobians of state x (6 + 3K,).

    ``centre`` (3,): the centre c of the rigid rotation (None: the centroid of X); the
    estimators put it at the ROI's centroid, where the camera looks, so that a rotation does
    not move the viewed surface the way a translation does."""

    def __init__(self, X: np.ndarray, phi: np.ndarray, centre: np.ndarray | None = None) -> None:
        self.X = np.asarray(X, float)
        self.c = self.X.mean(axis=0) if centre is None else np.asarray(centre, float)
        self.Xc = self.X - self.c
        self.phi = np.asarray(phi, float)
        self.K = self.phi.shape[1]
        self.P = 6 + 3 * self.K
        self._w_key: bytes | None = None
        self._sigma_buf: tuple | None = None  # vertex_sigma's fixed parts (_sigma_buffers)

    def rotation(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R = exp(w), J_l(w)) of state x, cached for the last w (a frame calls it often)."""
        key = np.asarray(x[:3], float).tobytes()
        if key != self._w_key:
            self._R, self._Jl = so3_exp(x[:3]), _left_jacobian(x[:3])
            self._w_key = key
        return self._R, self._Jl

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(R (3, 3), t (3,), C (K, 3)) of state x."""
        return self.rotation(x)[0], x[3:6], x[6:].reshape(self.K, 3)

    def local(self, x: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
        """(N, 3) rotated offsets ``z = R (X - c + phi C)`` of vertices ``ids`` (None: all)."""
        R, _, C = self.split(x)
        Xc = self.Xc if ids is None else self.Xc[ids]
        phi = self.phi if ids is None else self.phi[ids]
        y = Xc + phi @ C if self.K else Xc
        return y @ R.T

    def positions(self, x: np.ndarray, ids: np.ndarray | None = None) -> np.ndarray:
        """(N, 3) world positions P(x) of vertices ``ids`` (None: all M)."""
        return self.placed(self.local(x, ids), x)

    def placed(self, z: np.ndarray, x: np.ndarray) -> np.ndarray:
        """(N, 3) world positions ``z + c + t`` of rotated offsets z (N, 3) from
        :meth:`local` at the same state x (what :meth:`positions` returns, for a caller that
        keeps z)."""
        return z + (self.c + x[3:6])

    def jacobian(self, x: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P (N, 3) world positions, J (N, 3, 6 + 3K) = dP/dx) of vertices ``ids``."""
        R, Jl = self.rotation(x)
        z = self.local(x, ids)
        N = len(ids)
        J = np.empty((N, 3, self.P))
        # -[z]_x Jl: cross-product matrices of all z at once
        Zx = np.zeros((N, 3, 3))
        Zx[:, 0, 1], Zx[:, 0, 2], Zx[:, 1, 2] = -z[:, 2], z[:, 1], -z[:, 0]
        Zx[:, 1, 0], Zx[:, 2, 0], Zx[:, 2, 1] = z[:, 2], -z[:, 1], z[:, 0]
        J[:, :, :3] = -Zx @ Jl
        J[:, :, 3:6] = np.eye(3)
        if self.K:
            ph = self.phi[ids]  # (N, K)
            J[:, :, 6:] = (ph[:, None, :, None] * R[None, :, None, :]).reshape(N, 3, 3 * self.K)
        return self.placed(z, x), J

    def row_jacobian(self, x: np.ndarray, ids: np.ndarray, A: np.ndarray,
                     z: np.ndarray | None = None) -> np.ndarray:
        """(N, r, P) ``A_i dP_i/dx`` for row vectors A (N, r, 3) of vertices ``ids``, formed
        from the structure of dP/dx: ``[-(a x z) J_l, a, (a R) (x) phi_i]`` per row a.
        ``z`` (N, 3): ``local(x, ids)`` when the caller has it."""
        R, Jl = self.rotation(x)
        z = self.local(x, ids) if z is None else z
        N, r = A.shape[:2]
        out = np.empty((N, r, self.P))
        zx, zy, zz = z[:, None, 0], z[:, None, 1], z[:, None, 2]
        ax, ay, az = A[:, :, 0], A[:, :, 1], A[:, :, 2]
        axz = np.stack([ay * zz - az * zy, az * zx - ax * zz, ax * zy - ay * zx], axis=-1)
        out[:, :, :3] = axz @ (-Jl)
        out[:, :, 3:6] = A
        if self.K:
            AR = A @ R  # (N, r, 3)
            ph = self.phi[ids]
            modes = out[:, :, 6:].reshape(N, r, self.K, 3)  # a view: column 6 + 3k + b
            for b in range(3):  # phi_ik (a R)_b, written in place (faster than broadcasting)
                np.multiply(ph[:, None, :], AR[:, :, None, b], out=modes[..., b])
        return out


def camera_residuals(
    model: SurfaceModel,
    x: np.ndarray,
    ids: np.ndarray,
    T_world_cam: np.ndarray,
    camera: PinholeCamera,
    uv_px: np.ndarray,
    sigma_px: float,
    depth_m: np.ndarray | None = None,
    sigma_depth_m: float = 1.0,
    z: np.ndarray | None = None,
) -> tuple:
    """Whitened residuals and Jacobians of N observed vertices ``ids`` at state x.

    Args:
        uv_px (N, 2) observed pixels; depth_m (N,) observed depths (NaN: none) or None;
        z (N, 3) ``model.local(x, ids)`` when the caller has it.
    Returns:
        (r_uv (N, 2), J_uv (N, 2, P), r_z (N,)) and, when depth is given, J_z (N, P) appended
        as a 4th element; points at Z <= 1 mm get zero residual rows. The Jacobian rows are
        ``d pi / dP_cam R_wc^T dP/dx`` (and ``e_z^T R_wc^T dP/dx``), formed by
        :meth:`SurfaceModel.row_jacobian` without the (N, 3, P) position Jacobian.
    """
    T = np.asarray(T_world_cam, float)
    Rwc = T[:3, :3]
    z = model.local(x, ids) if z is None else z
    P_world = model.placed(z, x)
    Pc = (P_world - T[:3, 3]) @ Rwc
    ok = Pc[:, 2] > 1e-3
    Z = np.where(ok, Pc[:, 2], 1.0)
    fx, fy, cx, cy = camera.fx, camera.fy, camera.cx, camera.cy
    r_uv = np.stack([fx * Pc[:, 0] / Z + cx - uv_px[:, 0], fy * Pc[:, 1] / Z + cy - uv_px[:, 1]],
                    1) / sigma_px
    Jp = np.zeros((len(Pc), 3, 3))  # rows: d u / dP_cam, d v / dP_cam, d Z / dP_cam
    Jp[:, 0, 0] = fx / Z / sigma_px
    Jp[:, 0, 2] = -fx * Pc[:, 0] / Z**2 / sigma_px
    Jp[:, 1, 1] = fy / Z / sigma_px
    Jp[:, 1, 2] = -fy * Pc[:, 1] / Z**2 / sigma_px
    Jp[:, 2, 2] = 1.0 / sigma_depth_m
    rows = 2 if depth_m is None else 3
    AJ = model.row_jacobian(x, ids, Jp[:, :rows] @ Rwc.T, z)
    J_uv = AJ[:, :2]
    r_uv[~ok] = 0.0
    J_uv[~ok] = 0.0
    if depth_m is None:
        return r_uv, J_uv, np.zeros(len(Pc))
    d = np.asarray(depth_m, float)
    has = ok & np.isfinite(d)
    r_z = np.where(has, Pc[:, 2] - np.where(has, d, 0.0), 0.0) / sigma_depth_m
    J_z = np.where(has[:, None], AJ[:, 2], 0.0)
    return r_uv, J_uv, r_z, J_z


def sample_depth(depth_m: np.ndarray, uv_px: np.ndarray, max_step_m: float = 0.002) -> np.ndarray:
    """(N,) depth (m) at sub-pixel (u, v): bilinear between the 4 nearest pixel centres where
    they all hold depth within ``max_step_m`` of each other, else the nearest pixel (at
    silhouettes and depth steps); NaN outside the image or where the image holds no depth
    (<= 0 or non-finite)."""
    D = np.asarray(depth_m, float)
    H, W = D.shape
    uv = np.asarray(uv_px, float)
    out = np.full(len(uv), np.nan)
    ij = np.rint(uv).astype(np.int64)
    inside = (ij[:, 0] >= 0) & (ij[:, 0] < W) & (ij[:, 1] >= 0) & (ij[:, 1] < H)
    out[inside] = D[ij[inside, 1], ij[inside, 0]]
    out[~(out > 0)] = np.nan
    i0 = np.floor(uv).astype(np.int64)
    ok = np.isfinite(out) & (i0[:, 0] >= 0) & (i0[:, 0] < W - 1) & (i0[:, 1] >= 0) & (i0[:, 1] < H - 1)
    if ok.any():
        u0, v0 = i0[ok, 0], i0[ok, 1]
        q = np.stack([D[v0, u0], D[v0, u0 + 1], D[v0 + 1, u0], D[v0 + 1, u0 + 1]], 1)
        smooth = (q.min(axis=1) > 0) & (q.max(axis=1) - q.min(axis=1) <= max_step_m)
        a = uv[ok, 0] - u0
        b = uv[ok, 1] - v0
        bil = (1 - a) * (1 - b) * q[:, 0] + a * (1 - b) * q[:, 1] + (1 - a) * b * q[:, 2] + a * b * q[:, 3]
        idx = np.flatnonzero(ok)
        out[idx[smooth]] = bil[smooth]
    return out


def vertex_sigma(
    model: SurfaceModel, x: np.ndarray, cov: np.ndarray, z: np.ndarray | None = None
) -> np.ndarray:
    """(M,) ``sqrt(trace Cov(P_i))`` (m) of every vertex from the state covariance (P, P).

    Exact for the linearised model: ``dP_i = [u]_x z_i + dt + sum_k phi_ik R dc_k`` (u = J_l dw)
    is ``G(dx) f_i`` with features ``f_i = (z_i, 1, phi_i)`` and G linear in dx, so
    ``E|dP_i|^2 = f_i^T S f_i`` with ``S = sum_a A_a cov A_a^T``: O(M (4 + K)^2) per frame.
    ``z`` (M, 3): ``model.local(x)`` when the caller has it.
    """
    R, Jl = model.rotation(x)
    A, (a_i, row_i, col_i, b_i), F = _sigma_buffers(model)
    A[:, :3, :3] = np.einsum("abc,cd->abd", _E, Jl)
    A[a_i, row_i, col_i] = R[a_i, b_i]  # A[a, 4 + k, 6 + 3k + b] = R[a, b]
    S = sum(A[a] @ cov @ A[a].T for a in range(3))
    F[:, :3] = model.local(x) if z is None else z
    return np.sqrt(np.maximum(np.einsum("ij,ij->i", F @ S, F), 0.0))


def _sigma_buffers(model: SurfaceModel):
    """The parts of :func:`vertex_sigma` fixed by the model, made once per model: A (3, 4 + K,
    P) with its constant entries, the index arrays of its R entries, F (M, 4 + K) = (z, 1,
    phi) with z to fill."""
    buf = model._sigma_buf
    if buf is None:
        K, Pn = model.K, model.P
        A = np.zeros((3, 4 + K, Pn))
        for a in range(3):
            A[a, 3, 3 + a] = 1.0
        a_i, b_i, k_i = np.indices((3, 3, K)).reshape(3, -1)
        F = np.concatenate([np.zeros((len(model.X), 3)), np.ones((len(model.X), 1)), model.phi],
                           axis=1)
        buf = model._sigma_buf = (A, (a_i, 4 + k_i, 6 + 3 * k_i + b_i, b_i), F)
    return buf
