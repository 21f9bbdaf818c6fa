"""The acting stage of the loop: the camera twist, the IK through the trocar, the physics.

    twist = actuator.twist(t, T_cam, feedback, B_rcm, gamma)   # feed-forward + shaped feedback
    q, ik = actuator.solve(twist)                              # mink IK (ScopeIK) at the arm's q
    actuator.advance(ik)                                       # physics to the next frame

The feedback is capped to the scope's speed caps and rate limited
(:class:`lapservo.loop.shaping.TwistShaper`) within the trocar's feasible twists, then the plan's
feed-forward twist is added. The physics of a frame is one GIL-free MuJoCo call, the arm driven
along the IK's joint ramp; a non-finite state raises :class:`SimulationDiverged`, an IK with no
joint command :class:`IKInfeasible`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from lapservo.errors import IKInfeasible, SimulationDiverged
from lapservo.loop.plan import feedforward_twist
from lapservo.loop.shaping import TwistShaper
from lapservo.trocar import cap_scope_speed


class Actuator:
    """Feed-forward, caps and shaper, IK, physics.

    Args:
        scene: the built scene (its arm, data and ``step_many``); ik: the
        :class:`lapservo.ik.ScopeIK`; shaper: the feedback's :class:`TwistShaper`; n_sub:
        physics steps per camera frame; dt_frame: the camera period (s).
    """

    def __init__(self, scene: Any, ik: Any, shaper: TwistShaper, n_sub: int,
                 dt_frame: float) -> None:
        self.scene, self.ik, self.shaper = scene, ik, shaper
        self.n_sub, self.dt_frame = n_sub, dt_frame

    def reset(self) -> None:
        """A new episode: the shaper's memory cleared."""
        self.shaper.reset()

    def twist(self, traj: Any, t: float, T_cam: np.ndarray, feedback: np.ndarray,
              B_rcm: np.ndarray, gamma, predicted: np.ndarray | None = None) -> np.ndarray:
        """(6,) the camera twist of the frame: the plan's feed-forward over [t, t + dt] plus the
        shaped feedback (m/s, rad/s, camera frame), plus ``predicted`` (the prediction's
        feed-forward, within the scope speed caps, not rate limited; None: none)."""
        v = feedforward_twist(traj, t, self.dt_frame, T_cam, gamma) + self.shaper(
            feedback, B_rcm
        )
        if predicted is not None:
            v = v + cap_scope_speed(predicted, B_rcm, self.shaper.caps)
        return v

    def solve(self, twist: np.ndarray) -> tuple[np.ndarray, Any]:
        """(q (6,) the arm's joints now, the :class:`lapservo.ik.result.IKResult` of the twist
        over one camera period)."""
        q = self.scene.arm.q(self.scene.data)
        try:
            ik = self.ik.step(q, twist, self.dt_frame)
        except RuntimeError as e:
            import mink  # mink: its error type, only on a failed solve (lapservo.ik loads it)

            # ScopeIK raises "no joint motion satisfies the limits" as a RuntimeError from
            # mink's NoSolutionFound; anything else is not an infeasible IK and goes on up
            if not isinstance(e.__cause__, mink.NoSolutionFound):
                raise
            raise IKInfeasible(f"the IK found no joint command at t = "
                               f"{self.scene.data.time:.3f} s: {e}") from e
        return q, ik

    def advance(self, ik: Any) -> None:
        """Physics for one camera period, the arm driven along the IK's joint ramp."""
        scene, dt = self.scene, self.scene.model.opt.timestep
        q_targets = ik.q_targets_at(np.arange(1, self.n_sub + 1) * dt)
        scene.step_many(q_targets, ik.qd_cmd)  # one GIL-free call: the observers run meanwhile
        if not np.isfinite(scene.data.qpos).all():
            raise SimulationDiverged(
                f"simulation diverged (NaN in qpos) at t = {scene.data.time:.3f} s")
