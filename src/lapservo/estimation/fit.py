"""One frame's regularised Gauss-Newton fit of a :class:`SurfaceModel` to tracked pixels (+ depth).

Minimises, over the state x (6 + 3K,)::

    E(x) = sum_i rho(|r_uv,i|) + sum_i r_z,i^2 + sum_j r_s,j^2 + (x - m)^T Lambda (x - m) + x^T D x

rho the Huber loss on whitened pixel residuals (IRLS weights), r_z the depth at the tracked
pixels, r_s point-to-plane distances of untracked vertices to the surface seen in the depth
image (projective association, fixed during the frame's iterations), (m, Lambda) a Gaussian prior
(the Kalman prediction; None: none), D (P, P) the deformation prior's information. Each iteration solves
the normal equations ``H dx = -g`` with ``H = J^T W J + Lambda + D`` (dense Cholesky: P is
small), with step halving while E does not decrease (evaluated without Jacobians). At the
end ``H`` is the information matrix of the estimate (its inverse the covariance), linearised
at the last iterate before the final step (one Jacobian fewer per frame). Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import get_lapack_funcs

from lapservo.camera import PinholeCamera
from lapservo.estimation.model import SurfaceModel, camera_residuals

_POTRF, _POTRS = get_lapack_funcs(("potrf", "potrs"), (np.zeros((1, 1)),))


def spd_solve(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A^-1 B`` for a symmetric positive definite float64 A (P, P), B (P,) or (P, k).

    LAPACK's Cholesky ``potrf`` / ``potrs`` called directly: the same numbers as scipy's
    ``cho_solve(cho_factor(A))`` without their per-call checks (15 us a call at P = 66).
    Raises ``np.linalg.LinAlgError`` if A is not positive definite."""
    c, info = _POTRF(A, lower=False, overwrite_a=False, clean=False)
    if info == 0:
        x, info = _POTRS(c, B, lower=False, overwrite_b=False)
        if info == 0:
            return x
    raise np.linalg.LinAlgError(f"spd_solve: LAPACK info {info} (not positive definite)")


@dataclass
class Observations:
    """One frame's data: vertex ids (N,), pixels (N, 2), optional depths (N,) (NaN: none)."""

    T_world_cam: np.ndarray
    camera: PinholeCamera
    ids: np.ndarray
    uv_px: np.ndarray
    sigma_px: float
    huber_px: float = 0.0
    depth_m: np.ndarray | None = None
    sigma_depth_m: float = 1.0
    #: surface points seen in the depth image near untracked vertices: ids (S,), points Q (S, 3)
    #: and normals n (S, 3) in the world; residual ``n . (P_id(x) - Q) / sigma_depth_m``
    surf_ids: np.ndarray | None = None
    surf_Q: np.ndarray | None = None
    surf_n: np.ndarray | None = None


@dataclass
class FitResult:
    """x (P,) the estimate; H (P, P) its information matrix; cost E; iterations run; H_px
    (P, P) the tracked pixels' part of H (``J_uv^T W J_uv``, Huber weights included); r_px
    (N, 2) the tracks' reprojection residuals at x in pixels (:func:`pixel_residuals`)."""

    x: np.ndarray
    H: np.ndarray
    cost: float
    iterations: int
    H_px: np.ndarray | None = None
    r_px: np.ndarray | None = None


def _row_norm(r: np.ndarray) -> np.ndarray:
    """(N,) Euclidean norms of the rows of r (N, 2): ``np.linalg.norm(r, axis=1)``'s numbers,
    without its overhead."""
    a, b = r[:, 0], r[:, 1]
    return np.sqrt(a * a + b * b)


def _terms(model: SurfaceModel, x: np.ndarray, obs: Observations, z: np.ndarray | None = None):
    """(H, g, cost, H_px) of the data terms at x; z (N, 3) ``model.local(x, obs.ids)`` if
    known."""
    out = camera_residuals(model, x, obs.ids, obs.T_world_cam, obs.camera, obs.uv_px,
                           obs.sigma_px, obs.depth_m, obs.sigma_depth_m, z)
    r_uv, J_uv = out[0], out[1]
    n = _row_norm(r_uv)
    k = obs.huber_px / obs.sigma_px if obs.huber_px > 0 else np.inf
    w = np.where(n <= k, 1.0, k / np.maximum(n, 1e-300))  # Huber IRLS weights
    rho = np.where(n <= k, n**2, 2 * k * n - k**2)
    Jf = J_uv.reshape(-1, model.P)
    rw = (r_uv * w[:, None]).ravel()
    H_px = Jf.T @ (J_uv * w[:, None, None]).reshape(-1, model.P)
    H = H_px.copy()
    g = Jf.T @ rw
    cost = float(rho.sum())
    if len(out) == 4:
        r_z, J_z = out[2], out[3]
        H += J_z.T @ J_z
        g += J_z.T @ r_z
        cost += float(r_z @ r_z)
    if obs.surf_ids is not None and len(obs.surf_ids):
        Ps = model.positions(x, obs.surf_ids)
        r_s = np.einsum("ij,ij->i", obs.surf_n, Ps - obs.surf_Q) / obs.sigma_depth_m
        J_s = model.row_jacobian(x, obs.surf_ids, obs.surf_n[:, None, :])[:, 0] / obs.sigma_depth_m
        H += J_s.T @ J_s
        g += J_s.T @ r_s
        cost += float(r_s @ r_s)
    return H, g, cost, H_px


def _project(model: SurfaceModel, x: np.ndarray, obs: Observations):
    """(P_cam (N, 3), ok (N,) more than 1 mm in front, r (N, 2) reprojection residuals in px,
    z (N, 3) ``model.local(x, obs.ids)``)."""
    T = obs.T_world_cam
    cam = obs.camera
    z = model.local(x, obs.ids)
    Pc = (model.placed(z, x) - T[:3, 3]) @ T[:3, :3]
    ok = Pc[:, 2] > 1e-3
    Z = np.where(ok, Pc[:, 2], 1.0)
    r = np.stack([cam.fx * Pc[:, 0] / Z + cam.cx - obs.uv_px[:, 0],
                  cam.fy * Pc[:, 1] / Z + cam.cy - obs.uv_px[:, 1]], 1)
    return Pc, ok, r, z


def pixel_residuals(model: SurfaceModel, x: np.ndarray, obs: Observations) -> np.ndarray:
    """(N, 2) reprojection residuals in pixels (not whitened) of the tracked vertices at x;
    NaN rows for points less than 1 mm in front of the camera."""
    _, ok, r, _ = _project(model, x, obs)
    r[~ok] = np.nan
    return r


def _cost(model: SurfaceModel, x: np.ndarray,
          obs: Observations) -> tuple[float, np.ndarray, np.ndarray]:
    """The data part of E at x (no Jacobians: the line search's evaluation), the pixel
    residuals there (as :func:`pixel_residuals`) and ``model.local(x, obs.ids)`` (N, 3)."""
    Pc, ok, r_px, z = _project(model, x, obs)
    r_uv = r_px / obs.sigma_px
    n = np.where(ok, _row_norm(r_uv), 0.0)
    k = obs.huber_px / obs.sigma_px if obs.huber_px > 0 else np.inf
    cost = float(np.where(n <= k, n**2, 2 * k * n - k**2).sum())
    if obs.depth_m is not None:
        has = ok & np.isfinite(obs.depth_m)
        r_z = (Pc[has, 2] - obs.depth_m[has]) / obs.sigma_depth_m
        cost += float(r_z @ r_z)
    if obs.surf_ids is not None and len(obs.surf_ids):
        Ps = model.positions(x, obs.surf_ids)
        r_s = np.einsum("ij,ij->i", obs.surf_n, Ps - obs.surf_Q) / obs.sigma_depth_m
        cost += float(r_s @ r_s)
    r_px[~ok] = np.nan
    return cost, r_px, z


def gauss_newton(
    model: SurfaceModel,
    x0: np.ndarray,
    obs: Observations,
    prior_mean: np.ndarray | None = None,
    prior_info: np.ndarray | None = None,
    reg: np.ndarray | None = None,
    max_iters: int = 10,
    tol: float = 1e-10,
    rtol: float = 1e-12,
) -> FitResult:
    """Regularised Gauss-Newton from ``x0`` (module docstring); stops when the step is below
    ``tol`` (state units: rad, m), when an iteration lowers the cost by less than ``rtol`` of
    it, or after ``max_iters``."""
    x = np.array(x0, float)
    Pn = model.P
    D = np.zeros((Pn, Pn)) if reg is None else np.asarray(reg, float)
    Lam = np.zeros((Pn, Pn)) if prior_info is None else prior_info
    m = np.zeros(Pn) if prior_mean is None else prior_mean

    def prior(xv):
        dx = xv - m
        return float(dx @ Lam @ dx + xv @ D @ xv)

    H, g, c, H_px = _terms(model, x, obs)
    cost = c + prior(x)
    r_px = None  # the pixel residuals at x, once a line search has evaluated them
    it = 0
    while it < max_iters:
        it += 1
        cost_prev = cost
        Ht = H + Lam + D
        gt = g + Lam @ (x - m) + D @ x
        try:
            step = -spd_solve(Ht, gt)
        except np.linalg.LinAlgError:
            step = -np.linalg.lstsq(Ht, gt, rcond=1e-12)[0]
        if np.max(np.abs(step)) < tol:
            x = x + step  # converged: the last Newton step, no line search
            r_px = None
            break
        alpha, accepted = 1.0, False
        for _ in range(8):  # step halving while the cost does not decrease
            xn = x + alpha * step
            cn, rn, zn = _cost(model, xn, obs)
            cn += prior(xn)
            if cn <= cost * (1 + 1e-12) + 1e-18:
                accepted = True
                break
            alpha *= 0.5
        if accepted:
            x, cost, r_px = xn, cn, rn
        if not accepted or cost_prev - cost <= rtol * cost_prev or it == max_iters:
            break
        H, g, _, H_px = _terms(model, x, obs, zn)  # linearise again for the next iteration
    if r_px is None:  # no line search evaluated the final x
        r_px = pixel_residuals(model, x, obs)
    return FitResult(x, H + Lam + D, cost, it, H_px, r_px)
