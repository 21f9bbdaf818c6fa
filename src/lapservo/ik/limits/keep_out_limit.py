"""Keep the scope's tip and inserted shaft outside keep-out regions (e.g. around the liver)."""

from __future__ import annotations

from collections.abc import Sequence

import mink
import mujoco
import numpy as np

from lapservo.ik.regions import Region
from lapservo.scene.arm import SCOPE_BODY_NAME, TIP_SITE_NAME


class KeepOutLimit(mink.Limit):
    """Points of the scope stay ``margin`` outside every region (velocity damper per pair).

    Points: the tip and shaft points ``tip - s a`` for ``s`` in ``offsets_m`` (a = shaft axis).
    Row per (point, region): ``-n^T J_p dq <= max(g (phi - margin), -escape dt)``; the floor
    bounds how fast an already-violating point is pushed out (keeps the QP feasible).
    """

    def __init__(
        self,
        regions: Sequence[Region],
        offsets_m: Sequence[float],
        margin_m: float,
        gain: float,
        escape_speed_m_s: float,
    ):
        self.regions = tuple(regions)
        self.offsets = tuple(float(s) for s in offsets_m)
        self.margin, self.gain, self.escape = margin_m, gain, escape_speed_m_s
        self._jp = None

    def points(self, configuration: mink.Configuration) -> np.ndarray:
        """(P, 3) checked points in the arm-base frame."""
        model, data = configuration.model, configuration.data
        tip = data.site_xpos[model.site(TIP_SITE_NAME).id]
        a = data.site_xmat[model.site(TIP_SITE_NAME).id].reshape(3, 3)[:, 2]
        return np.array([tip - s * a for s in self.offsets])

    def distances(self, configuration: mink.Configuration) -> np.ndarray:
        """(P, R) signed distances (m) of the points to the regions (positive = allowed)."""
        pts = self.points(configuration)
        return np.array([[reg.signed_distance(p)[0] for reg in self.regions] for p in pts])

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float):
        if not self.regions:
            return mink.Constraint()
        model, data = configuration.model, configuration.data
        body = model.body(SCOPE_BODY_NAME).id
        if self._jp is None:
            self._jp = np.zeros((3, model.nv))
        G, h = [], []
        for p in self.points(configuration):
            mujoco.mj_jac(model, data, self._jp, None, p, body)
            for reg in self.regions:
                phi, n = reg.signed_distance(p)
                G.append(-(n @ self._jp))
                h.append(max(self.gain * (phi - self.margin), -self.escape * dt))
        return mink.Constraint(G=np.array(G), h=np.array(h))
