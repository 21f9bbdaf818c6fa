"""``deform`` and ``deform_depth``: the rest surface's rigid motion plus K Laplacian eigenmodes,
fitted to every frame's tracks, filtered by a constant-velocity Kalman filter.

Per frame (docs/estimation.md has the equations):
1. predict the state s = (x, xdot) over the frame period dt: ``x_p = x + dt xdot`` and
   ``P_p = F P F^T + Q`` (white-noise acceleration: q^2 [dt^3/3, dt^2/2; dt^2/2, dt] per
   coordinate, q = ``accel_m_s2`` for t and the modes, ``accel_rad_s2`` for w);
2. fit x by regularised Gauss-Newton from x_p with the prior N(x_p, P_p,xx) and the deformation
   prior ``c_ka ~ N(0, s_k^2)``, ``s_k = amplitude (mu_1 / mu_k)^(smoothness / 2)`` (a membrane
   energy for smoothness 1, bending-like for 2) on the tracked pixels, plus, for
   ``deform_depth``, the depth image at the tracked pixels (a 3-D residual along the ray);
3. the velocity follows by Gaussian conditioning (the measurement informs x only):
   ``K = P_p,vx P_p,xx^-1``, ``xdot = xdot_p + K (x - x_p)``,
   ``P_vv = P_p,vv - K P_p,xv + K Sigma K^T``, ``P_xv = Sigma K^T``, ``P_xx = Sigma = H^-1``;
4. output every vertex P_i(x), its sigma from Sigma (:func:`vertex_sigma`), and the one-frame-
   ahead prediction P_i(x + dt xdot).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lapservo.camera import PinholeCamera
from lapservo.errors import ResetNeeded
from lapservo.estimation.base import (
    EstimatorInput,
    NormalOperator,
    RestSurface,
    SurfaceEstimate,
    check_input,
    make_estimate,
    project_all,
)
from lapservo.estimation.basis import eigenmodes, strain_matrix
from lapservo.estimation.config import DeformConfig
from lapservo.estimation.fit import FitResult, Observations, gauss_newton, spd_solve
from lapservo.estimation.model import SurfaceModel, sample_depth, vertex_sigma
from lapservo.estimation.rest import rest_centre, section_of


def _spd_inv(A: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive definite matrix (Cholesky; pinv if it is not)."""
    try:
        return spd_solve(A, np.eye(len(A)))
    except np.linalg.LinAlgError:
        return np.linalg.pinv(A)


class DeformEstimator:
    """Rigid motion + Laplacian eigenmodes of the rest surface (module docstring).

    Attributes after :meth:`reset`: ``model`` (:class:`SurfaceModel`), ``basis``
    (:class:`lapservo.estimation.basis.ModeBasis`), ``x`` (6 + 3K,) the state, ``xdot`` its
    rate, ``last_fit`` the last Gauss-Newton result, ``sigma_px`` the pixel noise the next fit
    whitens by (:meth:`_update_noise`).
    """

    name = "deform"
    use_depth = False
    section_key = "deform"

    def __init__(self, cfg: DeformConfig | None = None) -> None:
        self.cfg = cfg or DeformConfig()
        self.model: SurfaceModel | None = None

    @classmethod
    def from_config(cls, section: Any = None, **context: Any) -> DeformEstimator:
        return cls(section_of(section, DeformConfig, cls.section_key))

    # ------------------------------------------------------------------ episode

    def reset(self, rest: RestSurface, camera: PinholeCamera) -> None:
        """Build the basis of ``rest`` (once per mesh: reused while the rest surface is the
        same) and start the filter at the rest pose."""
        c = self.cfg
        V = rest.V_world_m
        key = (V.shape, float(V.sum()), float(np.abs(V).sum()), rest.faces.shape, c.n_modes,
               c.laplacian)
        if getattr(self, "_key", None) != key:
            self.basis = eigenmodes(V, rest.faces, c.n_modes, c.laplacian)
            self.model = SurfaceModel(V, self.basis.phi, rest_centre(rest))
            self._normals = NormalOperator(rest.faces, len(V))
            self._strain = strain_matrix(V, rest.faces, self.basis.phi)
            self._key = key
        m, b = self.model, self.basis
        K = m.K
        s_k = c.amplitude_m * (b.mu[0] / b.mu) ** (c.smoothness / 2) if K else np.zeros(0)
        self.reg = np.diag(np.concatenate([np.zeros(6), np.repeat(1.0 / s_k**2, 3)]))
        if K and c.strain_sigma > 0:
            self.reg[6:, 6:] += self._strain / c.strain_sigma**2
        q = np.concatenate([[c.accel_rad_s2] * 3, [c.accel_m_s2] * (3 + 3 * K)])
        self._q2 = q**2
        self._diag = np.diag_indices(m.P)
        self.camera = camera
        self.x = np.zeros(m.P)
        self.xdot = np.zeros(m.P)
        var0 = np.concatenate([[0.1**2] * 3, [0.03**2] * 3, np.repeat(s_k**2, 3)])
        vel0 = np.concatenate([[0.2**2] * 3, [0.05**2] * 3, np.repeat((0.05) ** 2, 3 * K)])
        self.Pxx, self.Pxv, self.Pvv = np.diag(var0), np.zeros((m.P, m.P)), np.diag(vel0)
        self._t_prev: float | None = None
        self.dt = c.frame_period_s
        self.last_fit = None
        self._visible = np.zeros(len(V), bool)
        self._roi = rest.roi_mask
        self.sigma_px = c.pixel_sigma_px
        self._noise_var_px2: float | None = None

    # ------------------------------------------------------------------ frame

    def _predict(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        q2, diag = self._q2, self._diag
        x_p = self.x + dt * self.xdot
        Pxx = self.Pxx + dt * (self.Pxv + self.Pxv.T) + dt**2 * self.Pvv
        Pxx[diag] += q2 * dt**3 / 3
        Pxv = self.Pxv + dt * self.Pvv
        Pxv[diag] += q2 * dt**2 / 2
        Pvv = self.Pvv.copy()
        Pvv[diag] += q2 * dt
        return x_p, Pxx, Pxv, Pvv

    def _observations(self, inp: EstimatorInput, x_p: np.ndarray) -> Observations | None:
        c, m = self.cfg, self.model
        ids, uv, valid = check_input(inp, len(m.X))
        if valid.sum() < c.min_points:
            return None
        ids, uv = ids[valid], uv[valid]
        T = np.asarray(inp.T_world_cam, float)
        obs = Observations(T, inp.camera, ids, uv, self.sigma_px, c.huber_px)
        if self.use_depth and inp.depth_m is not None:
            d = sample_depth(inp.depth_m, uv)
            Z_p = ((m.positions(x_p, ids) - T[:3, 3]) @ T[:3, :3])[:, 2]
            d[np.abs(d - Z_p) > c.depth_gate_m] = np.nan  # silhouettes, occluders
            obs.depth_m, obs.sigma_depth_m = d, c.depth_sigma_m
            if c.surface_points > 0:
                self._surface_observations(obs, inp, x_p, ids)
        return obs

    def _surface_observations(self, obs: Observations, inp: EstimatorInput, x_p: np.ndarray,
                              tracked: np.ndarray) -> None:
        """Point-to-plane constraints of up to ``surface_points`` untracked vertices visible in
        the last estimate (the ROI's first, then others evenly spread): the depth image's surface point Q on the ray through the predicted
        pixel, the predicted normal n; dropped when ``|n . (P - Q)| > depth_gate_m``."""
        c, m = self.cfg, self.model
        vis = self._visible.copy()
        vis[tracked] = False
        roi = np.flatnonzero(vis & self._roi)  # the ROI's first (what the controller servoes)
        rest = np.flatnonzero(vis & ~self._roi)
        n_rest = max(0, c.surface_points - roi.size)
        cand = np.concatenate([roi[: c.surface_points],
                               rest[np.linspace(0, rest.size - 1, min(n_rest, rest.size)).astype(int)]])
        if cand.size == 0:
            return
        T = obs.T_world_cam
        P = m.positions(x_p, cand)
        uv, P_cam = project_all(P, T, inp.camera)
        d = sample_depth(inp.depth_m, np.where(np.isfinite(uv), uv, -1.0))
        ray = np.column_stack([inp.camera.pixel_to_normalized(np.where(np.isfinite(uv), uv, 0.0)),
                               np.ones(len(cand))])
        Q = (ray * d[:, None]) @ T[:3, :3].T + T[:3, 3]
        last = self._normals.last
        n = (last if last is not None else self._normals(m.positions(x_p)))[cand]
        ok = np.isfinite(d) & (np.abs(np.einsum("ij,ij->i", n, P - Q)) <= c.depth_gate_m)
        obs.surf_ids, obs.surf_Q, obs.surf_n = cand[ok], Q[ok], n[ok]

    def update(self, inp: EstimatorInput) -> SurfaceEstimate:
        """One frame: predict, fit, filter; the estimate of every vertex (module docstring)."""
        if self.model is None:
            raise ResetNeeded(f"{type(self).__name__}.update() before reset()")
        c, m = self.cfg, self.model
        t = float(inp.t_s)
        if self._t_prev is not None and t > self._t_prev:
            self.dt = t - self._t_prev
        dt = self.dt if self._t_prev is not None else 0.0
        self._t_prev = t
        x_p, Pxx, Pxv, Pvv = self._predict(dt)
        obs = self._observations(inp, x_p)
        if obs is None:  # no data: the prediction is the estimate
            self.x, self.Pxx, self.Pxv, self.Pvv = x_p, Pxx, Pxv, Pvv
        else:
            info_p = _spd_inv(Pxx)
            fit = gauss_newton(m, x_p, obs, x_p, info_p, self.reg, c.max_iters, tol=1e-9,
                               rtol=1e-4)
            self.last_fit = fit
            Sigma = _spd_inv(fit.H)
            Kg = Pxv.T @ info_p
            self.xdot = self.xdot + Kg @ (fit.x - x_p)  # the constant-velocity prediction
            self.Pvv = Pvv - Kg @ Pxv + Kg @ Sigma @ Kg.T
            self.Pvv = 0.5 * (self.Pvv + self.Pvv.T)
            self.Pxv = Sigma @ Kg.T
            self.x, self.Pxx = fit.x, Sigma
            if c.noise_tau_s > 0:
                self._update_noise(fit, obs, Sigma, dt)
        z = m.local(self.x)
        V = m.placed(z, self.x)
        sigma = np.sqrt(vertex_sigma(m, self.x, self.Pxx, z) ** 2 + c.sigma_floor_m**2)
        V_next = m.positions(self.x + self.dt * self.xdot)
        est = make_estimate(V, sigma, inp.T_world_cam, inp.camera, self._normals,
                            c.zbuffer_cell_px, V_next)
        self._visible = est.visible
        return est

    def _update_noise(self, fit: FitResult, obs: Observations, Sigma: np.ndarray, dt: float) -> None:
        """The tracks' pixel noise, estimated online from this frame's fit (``sigma_px``).

        The robust scale of the 2N residual components (1.4826 x their median absolute
        value) is corrected for the parameters the pixels determine, ``edf = tr(H_px Sigma)``
        (the regularised fit's effective degrees of freedom): ``s^2 = (1.4826 med|r|)^2 n /
        (n - edf)``. Its variance is averaged over ``noise_tau_s`` (exponentially), and the
        next frame whitens by ``max(pixel_sigma_px, sqrt(average))``: what the fit cannot
        explain, tracker noise or the model's misfit, weighs the tracks against the priors
        and the prediction as it should. Frames with fewer than 10 residual degrees of
        freedom leave it as it was."""
        c = self.cfg
        r = np.abs(fit.r_px[np.isfinite(fit.r_px).all(axis=1)]).ravel()
        edf = float(np.sum(fit.H_px * Sigma))  # tr(H_px Sigma): both symmetric
        if r.size - edf < 10:
            return
        s2 = (1.4826 * float(np.median(r))) ** 2 * r.size / (r.size - edf)
        a = 1.0 - np.exp(-max(dt, c.frame_period_s) / c.noise_tau_s)
        prev = self._noise_var_px2
        self._noise_var_px2 = s2 if prev is None else (1.0 - a) * prev + a * s2
        self.sigma_px = max(c.pixel_sigma_px, float(np.sqrt(self._noise_var_px2)))


class DeformDepthEstimator(DeformEstimator):
    """:class:`DeformEstimator` plus the depth image at the tracked pixels (``[estimator.
    deform_depth]``): a residual ``(Z_cam,i - d_i) / depth_sigma_m`` per tracked vertex whose
    sampled depth is within ``depth_gate_m`` of the prediction."""

    name = "deform_depth"
    use_depth = True
    section_key = "deform_depth"
