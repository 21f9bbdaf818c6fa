"""The remote-centre-of-motion task: the shaft passes through the trocar point."""

from __future__ import annotations

import mink
import numpy as np

from lapservo.ik.shaft import shaft_offset, shaft_state


class RcmTask(mink.Task):
    """Remote centre of motion: the shaft passes through the trocar point ``c``.

    Error ``e = B (x - c)`` (2,), metres, with x the shaft-axis point nearest c and
    ``B = [x_s; y_s]`` the shaft frame's axes normal to the shaft, so
    ``e = (R^T (p0 - c))[:2]``. Jacobian ``(v_b + skew(r) w_b)[:2]`` (see
    :func:`lapservo.ik.shaft.shaft_state`).
    """

    k = 2

    def __init__(self, trocar_base: np.ndarray, cost: float, gain: float = 1.0):
        super().__init__(cost=np.full(2, float(cost)), gain=gain)
        self.trocar = np.asarray(trocar_base, dtype=float).copy()

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return shaft_offset(configuration, self.trocar)[:2]

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        return shaft_state(configuration, self.trocar)[2][:2]
