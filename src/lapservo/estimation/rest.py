"""Baselines: ``rest`` (the rest mesh, what the loop assumes today) and ``rigid`` (the best rigid
motion of the rest mesh fitted to the tracked pixels: PnP by Gauss-Newton on SE(3))."""

from __future__ import annotations

from typing import Any

import numpy as np

from lapservo.camera import PinholeCamera
from lapservo.errors import ConfigError, ResetNeeded
from lapservo.estimation.base import (
    EstimatorInput,
    NormalOperator,
    RestSurface,
    SurfaceEstimate,
    check_input,
    make_estimate,
)
from lapservo.estimation.config import EstimatorConfig, RestConfig, RigidConfig
from lapservo.estimation.fit import Observations, gauss_newton
from lapservo.estimation.model import SurfaceModel, vertex_sigma


def section_of(section: Any, cls: type, key: str) -> Any:
    """The ``cls`` section from an :class:`EstimatorConfig` (its ``key``), a ``cls`` or None."""
    if section is None:
        return cls()
    if isinstance(section, EstimatorConfig):
        return getattr(section, key)
    if isinstance(section, cls):
        return section
    raise ConfigError(
        f"estimator.{key}: expected an EstimatorConfig or a {cls.__name__}, got "
        f"{type(section).__name__}"
    )


def rest_centre(rest: RestSurface) -> np.ndarray:
    """(3,) the centre of the organ's rigid rotation: the ROI's centroid (all vertices' if the
    ROI is empty)."""
    V = rest.V_world_m
    return V[rest.roi_mask].mean(axis=0) if rest.roi_mask.any() else V.mean(axis=0)


class RestEstimator:
    """The rest surface, unmoved; sigma is the config's constant."""

    name = "rest"

    def __init__(self, cfg: RestConfig | None = None) -> None:
        self.cfg = cfg or RestConfig()
        self._rest: RestSurface | None = None

    @classmethod
    def from_config(cls, section: Any = None, **context: Any) -> RestEstimator:
        return cls(section_of(section, RestConfig, "rest"))

    def reset(self, rest: RestSurface, camera: PinholeCamera) -> None:
        self._rest, self.camera = rest, camera
        self._normals = NormalOperator(rest.faces, len(rest.V_world_m))

    def update(self, inp: EstimatorInput) -> SurfaceEstimate:
        if self._rest is None:
            raise ResetNeeded("RestEstimator.update() before reset()")
        check_input(inp, len(self._rest.V_world_m))
        V = self._rest.V_world_m
        sigma = np.full(len(V), self.cfg.sigma_m)
        return make_estimate(V, sigma, inp.T_world_cam, inp.camera, self._normals,
                             self.cfg.zbuffer_cell_px, V)


class RigidEstimator:
    """The rest surface moved by the rigid motion (R, t) about its centroid that minimises the
    tracked pixels' (Huber) reprojection error: Gauss-Newton warm-started from the last frame,
    exact on rigid motion. sigma from the fit's covariance; the prediction holds the pose."""

    name = "rigid"

    def __init__(self, cfg: RigidConfig | None = None) -> None:
        self.cfg = cfg or RigidConfig()
        self.model: SurfaceModel | None = None

    @classmethod
    def from_config(cls, section: Any = None, **context: Any) -> RigidEstimator:
        return cls(section_of(section, RigidConfig, "rigid"))

    def reset(self, rest: RestSurface, camera: PinholeCamera) -> None:
        self.model = SurfaceModel(rest.V_world_m, np.zeros((len(rest.V_world_m), 0)),
                                  rest_centre(rest))
        self.camera = camera
        self._normals = NormalOperator(rest.faces, len(rest.V_world_m))
        self.x = np.zeros(6)
        self.cov = np.diag([0.1**2] * 3 + [0.03**2] * 3)

    def update(self, inp: EstimatorInput) -> SurfaceEstimate:
        if self.model is None:
            raise ResetNeeded("RigidEstimator.update() before reset()")
        m, c = self.model, self.cfg
        ids, uv, valid = check_input(inp, len(m.X))
        if valid.sum() >= c.min_points:
            obs = Observations(np.asarray(inp.T_world_cam, float), inp.camera, ids[valid],
                               uv[valid], c.pixel_sigma_px, c.huber_px)
            fit = gauss_newton(m, self.x, obs, max_iters=c.max_iters)
            try:
                cov = np.linalg.inv(fit.H)
            except np.linalg.LinAlgError:
                cov = np.linalg.pinv(fit.H)
            if np.isfinite(fit.x).all():
                self.x, self.cov = fit.x, cov
        V = m.positions(self.x)
        sigma = vertex_sigma(m, self.x, self.cov)
        return make_estimate(V, sigma, inp.T_world_cam, inp.camera, self._normals,
                             c.zbuffer_cell_px, V)
