"""``[estimator]``: which surface estimator and each built-in's own keys (pure Python).

``name`` is ``none`` (no estimator stage: the loop skips it), a built-in (:data:`BUILTIN_ESTIMATORS`)
or an import path ``"package.module:ClassName"``. Each built-in reads its own sub-table
(``[estimator.rigid]``, ``[estimator.deform]``, ``[estimator.deform_depth]``). Lengths m,
pixels px, times s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lapservo.schema import check_fields, param

#: The estimators that ship with lapservo (docs/estimation.md).
BUILTIN_ESTIMATORS = ("rest", "rigid", "deform", "deform_depth")


@dataclass(frozen=True)
class RestConfig:
    """[estimator.rest]: the rest mesh as the estimate (what the loop assumes without one)."""

    sigma_m: float = param(0.01, range=(0.0, 1.0), doc="the 1-sigma it reports for every vertex (m)")
    zbuffer_cell_px: float = param(
        0.0, range=(0.0, 64.0), doc="visibility z-buffer cell (px) on the estimate; 0: off"
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class RigidConfig:
    """[estimator.rigid]: the best rigid motion of the rest mesh fitted to the tracked pixels."""

    pixel_sigma_px: float = param(1.0, range=(1e-3, 100.0), doc="tracker noise, 1-sigma (px)")
    huber_px: float = param(
        3.0, range=(0.0, 1000.0), doc="Huber threshold on pixel residuals (px); 0: least squares"
    )
    max_iters: int = param(30, range=(1, 1000), doc="Gauss-Newton iterations per frame at most")
    min_points: int = param(4, range=(3, 100_000), doc="fewer valid tracks: hold the last pose")
    zbuffer_cell_px: float = param(
        0.0, range=(0.0, 64.0), doc="visibility z-buffer cell (px) on the estimate; 0: off"
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class DeformConfig:
    """[estimator.deform] / [estimator.deform_depth]: Laplacian eigenmodes of the rest surface
    plus the organ's rigid motion, fitted per frame (regularised Gauss-Newton with a constant-
    velocity Kalman prior on the coefficients); ``deform_depth`` adds the depth image at the
    tracked pixels (its ``depth_*`` keys; ``deform`` ignores them)."""

    n_modes: int = param(20, range=(0, 400), doc="deformation modes (Laplacian eigenfunctions)")
    laplacian: str = param(
        "cotan", choices=("cotan", "uniform"), doc="surface Laplacian of the basis and its energy"
    )
    amplitude_m: float = param(
        0.03, range=(1e-6, 1.0), doc="prior 1-sigma of the first mode's RMS displacement (m)"
    )
    smoothness: float = param(
        1.0,
        range=(0.0, 4.0),
        doc="prior decay: mode k has sigma amplitude_m (mu_1/mu_k)^(s/2); 1 membrane, 2 bending",
    )
    strain_sigma: float = param(
        0.005,
        range=(0.0, 10.0),
        doc="prior RMS edge strain of the surface (stretching energy, unitless); 0: no such prior",
    )
    pixel_sigma_px: float = param(
        1.0, range=(1e-3, 100.0),
        doc="tracker noise, 1-sigma (px); with noise_tau_s > 0 the floor of the online estimate",
    )
    noise_tau_s: float = param(
        1.0, range=(0.0, 1e3),
        doc="time constant of the online estimate of the tracks' noise from the fit's residuals "
            "(s); 0: the fit whitens by pixel_sigma_px alone",
    )
    huber_px: float = param(
        3.0, range=(0.0, 1000.0), doc="Huber threshold on pixel residuals (px); 0: least squares"
    )
    depth_sigma_m: float = param(0.001, range=(1e-6, 1.0), doc="depth noise, 1-sigma (m)")
    depth_gate_m: float = param(
        0.004, range=(1e-4, 1.0), doc="depth samples further than this from the estimate: unused"
    )
    surface_points: int = param(
        200,
        range=(0, 100_000),
        doc="deform_depth: untracked visible vertices held to the depth image's surface per frame",
    )
    max_iters: int = param(2, range=(1, 100), doc="Gauss-Newton iterations per frame at most")
    accel_m_s2: float = param(
        1.0, range=(1e-6, 1e3), doc="Kalman process noise: acceleration 1-sigma, m/s^2 (t, modes)"
    )
    accel_rad_s2: float = param(
        5.0, range=(1e-6, 1e3), doc="Kalman process noise: angular acceleration 1-sigma, rad/s^2"
    )
    frame_period_s: float = param(
        1 / 30, range=(1e-4, 10.0), doc="prediction step before two frames were seen (s)"
    )
    sigma_floor_m: float = param(
        0.0005, range=(0.0, 1.0), doc="added (in quadrature) to every vertex's sigma (m)"
    )
    min_points: int = param(3, range=(1, 100_000), doc="fewer valid tracks: prediction only")
    zbuffer_cell_px: float = param(
        4.0, range=(0.0, 64.0), doc="visibility z-buffer cell (px) on the estimate; 0: off"
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class EstimatorConfig:
    """[estimator]: the surface estimator stage (``none``: no stage, today's loop)."""

    name: str = param(
        "none", doc="none | rest | rigid | deform | deform_depth, or 'package.module:Class'"
    )
    rest: RestConfig = field(default_factory=RestConfig)
    rigid: RigidConfig = field(default_factory=RigidConfig)
    deform: DeformConfig = field(default_factory=DeformConfig)
    deform_depth: DeformConfig = field(default_factory=DeformConfig)  # + the depth image

    def __post_init__(self) -> None:
        check_fields(self)
        from lapservo.plugins import is_import_path

        if self.name == "none" or self.name in BUILTIN_ESTIMATORS or is_import_path(self.name):
            return
        from lapservo.estimation.registry import ESTIMATORS  # scipy: the estimators

        if self.name not in ESTIMATORS:
            raise ValueError(
                f"key 'name' = {self.name!r} is not an estimator; choose 'none', one of "
                f"{ESTIMATORS.names()} or an import path 'package.module:ClassName'"
            )
