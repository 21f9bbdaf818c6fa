"""Cap on the change of the joint-speed command from one period to the next."""

from __future__ import annotations

import mink
import numpy as np


class JointAccelerationLimit(mink.Limit):
    """``|v - v_prev| <= a_max dt`` per joint, with ``v_prev`` the previous period's speed.

    Keeps the speed command continuous enough that the position + velocity actuators never
    saturate (a speed step of dv asks ``kd dv`` of torque at once); see docs/robot.md.
    """

    def __init__(self, nv: int, accel_max: np.ndarray):
        self.a_max = np.asarray(accel_max, dtype=float)
        self.v_prev = np.zeros(nv)
        self._G = np.vstack([np.eye(nv), -np.eye(nv)])

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float):
        del configuration
        up = (self.v_prev + self.a_max * dt) * dt
        down = -(self.v_prev - self.a_max * dt) * dt
        return mink.Constraint(G=self._G, h=np.concatenate([up, down]))
