"""Caps on the scope's pan, tilt, roll and insertion rates about the trocar."""

from __future__ import annotations

import mink
import numpy as np

from lapservo.ik.shaft import shaft_state


class ScopeSpeedLimit(mink.Limit):
    """Caps on the scope's motion about the trocar per control period.

    Shaft-frame body angular rates ``|w_x|, |w_y| <= pan_tilt`` (pan and tilt, each axis),
    ``|w_z| <= roll``, and the insertion rate ``|d r_z / dt| <= insertion`` (m/s).
    The QP sees the caps times ``headroom`` (0.97): the constraint is linear in dq, and the
    finite motion over one period differs from it at second order (measured up to 1.6 % at
    full pan + insertion), so the realized rates stay under the nominal caps.
    """

    headroom = 0.97

    def __init__(self, trocar_base: np.ndarray, pan_tilt: float, roll: float, insertion: float):
        self.trocar = np.asarray(trocar_base, dtype=float).copy()
        self.caps = np.array([pan_tilt, pan_tilt, roll, insertion], dtype=float) * self.headroom

    def rates_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """(4, nv): (pan rate, tilt rate, roll rate [rad/s], insertion rate [m/s]) per dq/dt."""
        _, J_b, J_r = shaft_state(configuration, self.trocar)
        return np.vstack([J_b[3:6], J_r[2:3]])

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float):
        A = self.rates_jacobian(configuration)
        return mink.Constraint(G=np.vstack([A, -A]), h=np.tile(self.caps * dt, 2))
