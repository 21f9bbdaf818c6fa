"""Trocar geometry of the shaft frame, shared by the RCM task and the scope limits.

Shaft frame: the shaft-base site of the scope (origin p0, orientation R, +z along the shaft
towards the tip); c is the trocar point; both in the arm-base frame of the IK model.
"""

from __future__ import annotations

import mink
import numpy as np

from lapservo.geometry import skew
from lapservo.scene.arm_config import SHAFT_BASE_SITE_NAME


def shaft_offset(configuration: mink.Configuration, trocar: np.ndarray) -> np.ndarray:
    """r = R^T (p0 - c) (3,): the shaft base relative to the trocar, in the shaft frame.

    ``r[:2]`` is the lateral (RCM) error, ``-r[2]`` the distance from the shaft base to the
    trocar along the shaft.
    """
    model, data = configuration.model, configuration.data
    sid = model.site(SHAFT_BASE_SITE_NAME).id
    R = data.site_xmat[sid].reshape(3, 3)
    return R.T @ (data.site_xpos[sid] - trocar)


def shaft_state(configuration: mink.Configuration, trocar: np.ndarray):
    """Shaft frame quantities: r = R^T (p0 - c) (3,), body Jacobian of the shaft frame (6, nv),
    and the Jacobian of r (3, nv).

    ``d/dt r = v_b + skew(r) w_b`` with (v_b, w_b) the shaft frame's body twist.
    """
    r = shaft_offset(configuration, trocar)
    J_b = configuration.get_frame_jacobian(SHAFT_BASE_SITE_NAME, "site")
    J_r = J_b[:3] + skew(r) @ J_b[3:]
    return r, J_b, J_r
