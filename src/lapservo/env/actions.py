"""The actions of ``ViewHoldEnv``: rates about the trocar or a camera twist, in [-1, 1].

``trocar``: 4 rates (pan about the scope's y axis, tilt about its x axis, roll about the shaft,
insertion along it), each times its speed cap; ``residual``: the same 4 rates, added (times
``residual_scale``) to a built-in controller's twist (:mod:`lapservo.env.residual`); ``twist``: a 6-DoF camera twist (v, w) times the
(insertion, pan/tilt) caps, realised by the IK as far as the trocar allows (docs/env.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from lapservo.trocar import rcm_twist_basis

ACTION_MODES = ("trocar", "twist", "residual")


class ActionMap:
    """The action space of a mode and the maps between actions and feedback twists.

    Args:
        mode: ``"trocar"``, ``"twist"`` or ``"residual"`` (the trocar rates; the env adds the
        controller's twist); caps: the scope's speed caps
        (:class:`lapservo.trocar.ScopeSpeedCaps`).
    """

    def __init__(self, mode: str, caps: Any) -> None:
        if mode not in ACTION_MODES:
            raise ValueError(f"ViewHoldEnv: action_mode = {mode!r}; choose one of {ACTION_MODES}")
        self.mode = mode
        n = 6 if mode == "twist" else 4
        self.space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        pt, roll, ins = caps.as_si()
        #: action -> rates: (pan, tilt rad/s, roll rad/s, insertion m/s) or (v m/s, w rad/s)
        self.scale = np.array([pt, pt, roll, ins]) if n == 4 else np.array([ins] * 3 + [pt] * 3)

    def check(self, action: Any) -> np.ndarray:
        """The action as floats clipped to [-1, 1]; ValueError for a wrong shape or NaN."""
        a = np.asarray(action, dtype=float)
        if a.shape != self.space.shape:
            names = "vx, vy, vz, wx, wy, wz" if self.mode == "twist" else "pan, tilt, roll, insertion"
            raise ValueError(
                f"ViewHoldEnv: action of shape {a.shape}; expected {self.space.shape} "
                f"({names} in [-1, 1])"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"ViewHoldEnv: the action must be finite, got {a!r}")
        return np.clip(a, -1.0, 1.0)

    @staticmethod
    def trocar_axes(loop: Any, meas: Any) -> tuple[np.ndarray, np.ndarray]:
        """(B (6, 4) trocar twist basis, S (3, 3) scope axes x, y, z as columns, camera
        frame) at the loop's current camera pose."""
        view, B = loop.view, meas.basis
        if B is None:
            T = loop.scene.T_world_cam()
            B = rcm_twist_basis(T, view.trocar_world, T[:3, :3] @ view.R_scope_cv.T[:, 2])
        return B, np.asarray(view.R_scope_cv, float).T

    def to_twist(self, action: Any, loop: Any) -> np.ndarray:
        """The feedback camera twist (6,) (m/s, rad/s, camera frame) of an action at the loop's
        current frame."""
        u = self.check(action) * self.scale
        if self.mode == "twist":
            return u
        B, S = self.trocar_axes(loop, loop.measurement())
        w = S[:, 1] * u[0] + S[:, 0] * u[1] + S[:, 2] * u[2]
        return B @ np.concatenate([w, [u[3]]])

    def to_action(self, twist: Any, loop: Any, dtype=np.float32) -> np.ndarray:
        """The action whose :meth:`to_twist` is ``twist``, scaled down (its direction kept)
        into [-1, 1]; ``trocar``: the twist's least-squares trocar rates (exact for a feasible
        twist)."""
        v = np.asarray(twist, dtype=float)
        if self.mode == "twist":
            a = v / self.scale
        else:
            B, S = self.trocar_axes(loop, loop.measurement())
            u = np.linalg.lstsq(B, v, rcond=None)[0]
            w = u[:3]
            a = np.array([w @ S[:, 1], w @ S[:, 0], w @ S[:, 2], u[3]]) / self.scale
        a = a / max(1.0, float(np.abs(a).max()))
        return a.astype(dtype)
