"""``action_mode="residual"``: the action corrects a built-in controller's twist.

The action has the ``trocar`` mode's 4 rates (pan, tilt, roll, insertion in [-1, 1]), scaled by
``residual_scale`` (default 0.25) of the speed caps: at 1.0 a quarter of 20 deg/s, 30 deg/s and
35 mm/s. Its camera twist is added to the twist the controller (``residual_controller``, default
``thesis``, built with the scene's ``[controller]`` settings) computes from the same frame's
measurement; the loop then caps, rate-limits and adds the feed-forward as for the controller
alone. A zero action gives the controller's own run, bit for bit (docs/env.md#residual-actions).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from lapservo.control.controllers import ControlOutput, make_controller
from lapservo.errors import InputError
from lapservo.loop.checks import control_output, plugin_call

#: The default share of the speed caps that a residual action of 1.0 adds.
RESIDUAL_SCALE = 0.25


def check_scale(value: Any) -> float:
    """``residual_scale`` as a float in (0, 1]; InputError naming it otherwise."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    if not ok or not (math.isfinite(float(value)) and 0.0 < float(value) <= 1.0):
        raise InputError(f"ViewHoldEnv: residual_scale = {value!r}; allowed: a share of the "
                         f"speed caps in (0, 1]")
    return float(value)


class ResidualBase:
    """The controller under a residual action, stepped once per frame of the env's loop.

    Args: controller: a registered name, ``"package.module:Class"``, a class or an object;
    controller_cfg: the scene's ``[controller]`` section; scale: ``residual_scale``.
    """

    def __init__(self, controller: Any, controller_cfg: Any, scale: float) -> None:
        cc = controller_cfg
        if isinstance(controller, str) and controller != cc.name:
            cc = dataclasses.replace(cc, name=controller)
        self.controller = make_controller(controller, cc)
        self.scale = float(scale)
        self._out: tuple[int, ControlOutput] | None = None

    def output(self, loop: Any) -> ControlOutput:
        """The controller's (checked) output for the loop's current frame, computed once per
        frame; the controller is reset at frame 0 (as the loop resets its own)."""
        k = loop.k
        if self._out is None or self._out[0] != k:
            if k == 0:
                with plugin_call("controller", self.controller, "reset", 0):
                    self.controller.reset()
            meas = loop.measurement()
            with plugin_call("controller", self.controller, "compute", k):
                out = self.controller.compute(meas)
            self._out = (k, control_output(out, self.controller, len(meas.faces), k))
        return self._out[1]

    def clear(self) -> None:
        """Forget the cached output (a new episode)."""
        self._out = None

    def combine(self, loop: Any, residual_twist: np.ndarray) -> ControlOutput:
        """The controller's output with ``residual_twist`` (6,) (m/s, rad/s, camera frame, the
        action's twist at full caps) times :attr:`scale` added to its twist (a zero residual
        leaves the output as it is, -0.0 included)."""
        out = self.output(loop)
        if not np.any(residual_twist):
            return out
        return dataclasses.replace(out, twist=out.twist + self.scale * residual_twist)
