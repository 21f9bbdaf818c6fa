"""The estimation stage of the loop: the tracked pixels in, the whole surface out.

``[estimator] name = "none"`` (the default) means no stage at all: :meth:`EstimatorStage.update`
returns None and touches nothing, so the loop's numbers are those without the slot. Any other
name (a registered estimator, ``"module:Class"``, a class or an object) is built by
:func:`lapservo.estimation.make_estimator` and given, each frame, only what a real robot
has (:class:`lapservo.estimation.base.EstimatorInput`: the camera pose from the arm's
kinematics, the intrinsics, the tracked pixels with their ids and validity, the depth image);
it was reset with the rest surface as loaded (:class:`lapservo.estimation.base.RestSurface`).
Its :class:`SurfaceEstimate` is checked: (M, 3) finite positions, (M,) uncertainties.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lapservo.errors import EstimatorOutputError
from lapservo.estimation.base import EstimatorInput, RestSurface
from lapservo.loop.checks import plugin_call
from lapservo.plugins import plugin_name

#: The estimator spec that means "no estimation stage".
NONE = "none"


class EstimatorStage:
    """The estimator slot: None (``"none"``) or an estimator plug-in.

    Args:
        spec: ``"none"``, a registered name, ``"module:Class"``, a class or an object.
        section: the ``[estimator]`` configuration section handed to the plug-in.
    """

    def __init__(self, spec: Any, section: Any = None) -> None:
        self.estimator = None
        self.n_vertices = 0
        if not (isinstance(spec, str) and spec == NONE) and spec is not None:
            from lapservo.estimation.registry import make_estimator  # scipy: the estimators

            self.estimator = make_estimator(spec, section)

    @property
    def active(self) -> bool:
        return self.estimator is not None

    def reset(self, V_rest_world: np.ndarray, faces: np.ndarray, roi_mask: np.ndarray,
              camera: Any) -> None:
        """A new episode: the estimator reset on the rest surface (nothing without one)."""
        if self.estimator is None:
            return
        self.n_vertices = len(V_rest_world)  # what every estimate must cover
        rest = RestSurface(V_world_m=V_rest_world, faces=faces, roi_mask=roi_mask)
        with plugin_call("estimator", self.estimator, "reset", 0):
            self.estimator.reset(rest, camera)

    def update(self, t: float, T_cam: np.ndarray, camera: Any, track: Any, frame: Any,
               index: int) -> Any:
        """The frame's :class:`SurfaceEstimate` (None without an estimator)."""
        if self.estimator is None:
            return None
        inp = EstimatorInput(t_s=t, T_world_cam=T_cam, camera=camera,
                             vertex_ids=track.vertex_ids, uv_px=track.uv_px, valid=track.valid,
                             depth_m=frame.depth_m)
        with plugin_call("estimator", self.estimator, "update", index):
            est = self.estimator.update(inp)
        return self._check(est, index)

    def _check(self, est: Any, index: int) -> Any:
        name, M = plugin_name(self.estimator), self.n_vertices
        V = np.asarray(getattr(est, "V_world_m", None), dtype=float)
        sigma = np.asarray(getattr(est, "sigma_m", None), dtype=float)
        if V.shape != (M, 3) or not np.isfinite(V).all() or sigma.shape != (M,):
            raise EstimatorOutputError(
                f"estimator {name} at frame {index}: V_world_m must be ({M}, 3) finite and "
                f"sigma_m ({M},); got {V.shape} and {sigma.shape}", plugin=name)
        return est
