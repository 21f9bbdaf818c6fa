""":class:`LoopView`: what an observer of the closed loop may read, read-only.

Observers get each frame's frozen :class:`lapservo.loop.record.FrameRecord` and this view, never
the loop: the camera, the episode's plan gamma(t), the trocar, the scope axes, the rest
geometry and its ground truth (:class:`lapservo.loop.truth.GroundTruthView`), the frame period
and the wall clock of the stepping. The names are the ones the observers read on the loop
before (``traj``, ``camera``, ``R_scope_cv``, ``trocar_world``, ``t_start``, ...).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from lapservo.camera import PinholeCamera
    from lapservo.config import SceneConfig
    from lapservo.loop.record import Episode
    from lapservo.loop.truth import GroundTruthView
    from lapservo.trajectory import Trajectory


class LoopView:
    """A read-only view of a :class:`lapservo.loop.ClosedLoop` for its observers.

    ``scene`` is there for the static data an observer logs at ``on_start`` (the model's
    meshes, the liver's topology and texture); its live state belongs to the stepping thread.
    """

    __slots__ = ("_loop",)

    def __init__(self, loop: Any) -> None:
        object.__setattr__(self, "_loop", loop)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"LoopView is read-only (tried to set {name!r})")

    @property
    def cfg(self) -> SceneConfig:
        """The configuration tree of the loop (the file's; the episode's draw is in
        ``episode.info["scenario"]``)."""
        return self._loop.cfg

    @property
    def episode(self) -> Episode | None:
        """The current episode (tracked vertices, triangles, info for metrics.json)."""
        return self._loop.episode

    @property
    def camera(self) -> PinholeCamera:
        """The scope camera's intrinsics."""
        return self._loop.camera

    @property
    def traj(self) -> Trajectory:
        """The episode's reference plan gamma(t) (``traj.T_world_cam(t)``, (4, 4))."""
        return self._loop.reference.traj

    @property
    def trocar_world(self) -> np.ndarray:
        """(3,) the trocar point, world frame (m)."""
        return self._loop.truth.trocar_world

    @property
    def R_scope_cv(self) -> np.ndarray:
        """(3, 3) the scope's axes in the OpenCV camera frame."""
        return self._loop.truth.R_scope_cv

    @property
    def roi_features(self) -> Any:
        """The ROI's own mesh the controller servoes on with ``controller.features =
        "estimated"`` (:class:`lapservo.loop.roi_features.RoiFeatures`), else None."""
        return self._loop.reference.roi

    @property
    def truth(self) -> GroundTruthView:
        """The ground-truth view (rest geometry ``V_rest``, ``N_rest``, ``roi_mask``)."""
        return self._loop.truth

    @property
    def V_rest(self) -> np.ndarray:
        """(M, 3) rendered rest surface points (world, m), read-only."""
        return self._loop.truth.V_rest

    @property
    def faces(self) -> np.ndarray:
        """(F, 3) the liver's triangles."""
        return self._loop.truth.faces

    @property
    def dt_frame(self) -> float:
        """The camera period (s)."""
        return self._loop.dt_frame

    @property
    def n_frames(self) -> int:
        """Frames of a whole run (``run.seconds``)."""
        return self._loop.n_frames

    @property
    def done(self) -> bool:
        """True once the run's frames have all been stepped."""
        return self._loop.done

    @property
    def t_start(self) -> float | None:
        """``time.perf_counter()`` when the stepping began (after the observers' setup)."""
        return self._loop.t_start

    @property
    def scene(self) -> Any:
        """The built scene (:class:`lapservo.scene.compose.Scene`), for static data."""
        return self._loop.scene

    def stage_time_ms(self) -> dict[str, float | None]:
        """Mean wall time per frame of each stage so far (ms; None: never ran)."""
        return self._loop.timer.mean_ms()
