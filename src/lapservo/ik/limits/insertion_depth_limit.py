"""The insertion-depth range: trocar-to-tip distance along the shaft."""

from __future__ import annotations

import mink
import numpy as np

from lapservo.ik.shaft import shaft_offset, shaft_state


class InsertionDepthLimit(mink.Limit):
    """``d_min <= d <= d_max`` with d the trocar-to-tip distance along the shaft (metres).

    ``d = L_shaft + r_z`` (r from :func:`lapservo.ik.shaft.shaft_state`), linearized with a gain
    (velocity damper): ``J_d dq <= g (d_max - d)`` and ``-J_d dq <= g (d - d_min)``.
    """

    def __init__(
        self,
        trocar_base,
        shaft_length_m: float,
        d_min: float,
        d_max: float,
        gain: float,
        recover_speed_m_s: float = 0.03,
    ):
        self.trocar = np.asarray(trocar_base, dtype=float).copy()
        self.L, self.d_min, self.d_max, self.gain = shaft_length_m, d_min, d_max, gain
        self.recover = recover_speed_m_s

    def depth(self, configuration: mink.Configuration) -> float:
        return float(self.L + shaft_offset(configuration, self.trocar)[2])

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float):
        r, _, J_r = shaft_state(configuration, self.trocar)
        d = self.L + r[2]
        J_d = J_r[2:3]
        h = np.array([self.gain * (self.d_max - d), self.gain * (d - self.d_min)])
        # Outside the range: come back at most at recover_speed (under the insertion speed
        # cap, so the QP stays feasible).
        h = np.maximum(h, -self.recover * dt)
        return mink.Constraint(G=np.vstack([J_d, -J_d]), h=h)
