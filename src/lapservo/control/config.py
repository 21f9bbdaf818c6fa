"""``[controller]``: the view controller's settings, defined once (pure Python).

``name`` is a built-in controller (:data:`BUILTIN_CONTROLLERS`) or an import path
``"package.module:ClassName"`` of a user's controller (:mod:`lapservo.control.controllers`).
"""

from __future__ import annotations

from dataclasses import dataclass

from lapservo.control.ibvs import INTERACTION_MODES
from lapservo.plugins import is_import_path
from lapservo.schema import check_fields, param

#: The controllers that ship with lapservo (thesis chapters 2-5).
BUILTIN_CONTROLLERS = ("open_loop", "stacked", "averaged", "deformation", "thesis")


@dataclass(frozen=True)
class ControllerConfig:
    """[controller]: which controller, its gain and interaction matrix, and how the loop shapes
    its twist. Angles rad, lengths m, times s, pixels px."""

    name: str = param(
        "thesis",
        doc="open_loop | stacked | averaged | deformation | thesis, or 'package.module:Class'",
    )
    gain: float = param(
        6.0, range=(0.0, 50.0), doc="lambda, 1/s (6: best ROI error of 3, 6, 10 on the demo)"
    )
    interaction: str = param(
        "current",
        choices=INTERACTION_MODES,
        doc="interaction matrix at the current state, the desired one, or their mean (ViSP)",
    )
    depth: str = param(
        "model",
        choices=("model", "image", "estimate"),
        doc="depth of the tracked vertices: the rest mesh in the current camera, the depth "
        "image, or the surface estimate ([estimator]); with estimated features the depths "
        "are the estimate's ('image' is refused there)",
    )
    features: str = param(
        "tracked",
        choices=("tracked", "estimated", "estimated_view"),
        doc="the controller's points: the tracked vertices and the triangles over them, "
        "every ROI vertex visible in the surface estimate ([estimator]) on the mesh's own ROI "
        "triangles, or every vertex the estimate sees on all the mesh's triangles, painted as "
        "the tracked mesh's (ROI x plan.roi_weight)",
    )
    feedforward: str = param(
        "none",
        choices=("none", "prediction"),
        doc="feed-forward beside the plan's: none, or the camera twist that cancels the ROI's "
        "motion the surface estimate predicts over the next frame ([estimator]; "
        "lapservo.loop.prediction)",
    )
    thesis_floor_px2: float = param(
        2.0,
        range=(0.0, 1e6),
        doc="thesis: floor added to the A.47 weights (px^2), keeps rigid drift observable",
    )
    deformation_floor: float = param(
        0.02, range=(0.0, 100.0), doc="deformation: floor added to the ch. 4 ratio weights"
    )
    min_triangles: int = param(
        2, range=(1, 100_000), doc="fewer usable triangles than this: no feedback (fallback)"
    )
    min_area_px2: float = param(
        2.0, range=(0.0, 1e6), doc="triangles smaller than this (or flipped) are not used"
    )
    weight_smoothing: float = param(
        0.9,
        range=(0.0, 0.99),
        doc="low-pass alpha per frame on the areas behind the weights (0.9 at 30 Hz: tau 0.3 s)",
    )
    max_twist_change: tuple[float, float] = param(
        (0.05, 0.5),
        range=(0.0, 100.0),
        length=2,
        doc="largest change of the feedback twist per second^2: (m/s^2, rad/s^2)",
    )
    rcm_subspace: bool = param(
        True,
        doc="allowed DoF: the 4 trocar-feasible ones (pan, tilt, roll, insertion), not all 6",
    )
    latency_s: float = param(
        0.0, range=(0.0, 1.0), doc="measurement latency: the controller sees a track this old"
    )

    def __post_init__(self) -> None:
        check_fields(self)
        from lapservo.control.controllers import CONTROLLERS  # the registry (built-ins + users')

        if not (self.name in CONTROLLERS or is_import_path(self.name)):
            raise ValueError(
                f"key 'name' = {self.name!r} is not a controller; choose one of "
                f"{CONTROLLERS.names()} or an import path 'package.module:ClassName'"
            )


#: The name the controller code used before the configuration tree (same class).
ServoConfig = ControllerConfig
