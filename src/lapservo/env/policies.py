"""The five built-in controllers (and any controller plug-in) as policies of ``ViewHold-v0``.

A policy maps the loop's measurement of the current frame (the same
:class:`lapservo.control.controllers.Measurement` that ``lapservo run`` hands its controller)
to an action of the environment::

    env = gymnasium.make("lapservo/ViewHold-v0")
    policy = make_policy("thesis", env)
    obs, info = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        if terminated or truncated:
            break

The thesis policy through the environment gives the metrics of ``lapservo run`` with the same
scene, seed and tracker, to rounding (the twist goes through the action's trocar rates and
back; tests/env/test_policies.py). The controller's case and triangle count are not part of an
action, so ``triangles_used`` and ``controller_fallback`` read 0 in the environment's info.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from lapservo.control.config import BUILTIN_CONTROLLERS
from lapservo.control.controllers import ControlOutput, make_controller

#: The built-in policies: one per built-in controller.
POLICIES = BUILTIN_CONTROLLERS


class ControllerPolicy:
    """A controller acting on :class:`lapservo.env.view_hold.ViewHoldEnv`.

    Args:
        env: the environment (wrapped or not).
        controller: a registered name, ``"package.module:Class"``, a class or an object; a name
            is built with the scene's ``[controller]`` settings (gain, interaction, ...).
        dtype: of the actions: float32 (the action space's) or float64 (the controller's twist
            to 1e-16, for comparisons with ``lapservo run``).
    The controller is reset at the first frame of every episode (or call :meth:`reset`).
    """

    def __init__(self, env: Any, controller: Any = "thesis", dtype=np.float32) -> None:
        self.env = env.unwrapped
        self.dtype = dtype
        cc = self.env.cfg.controller
        if isinstance(controller, str) and controller != cc.name:
            cc = dataclasses.replace(cc, name=controller)
        self.controller = make_controller(controller, cc)
        self.name = getattr(self.controller, "name", str(controller))
        self.last_output: ControlOutput | None = None

    def reset(self) -> None:
        self.controller.reset()

    def __call__(self, observation: Any = None) -> np.ndarray:
        """The action for the current frame (``observation`` is not needed: the policy reads the
        loop's measurement of the same frame)."""
        env = self.env
        if env.loop is not None and env.loop.k == 0:
            self.controller.reset()
        m = env.measurement()
        out = self.controller.compute(m)
        if not isinstance(out, ControlOutput):
            out = ControlOutput.from_twist(out, len(m.faces))
        self.last_output = out
        return env.twist_to_action(out.twist, self.dtype)


def make_policy(name: Any, env: Any, dtype=np.float32) -> ControllerPolicy:
    """:class:`ControllerPolicy` of a built-in controller name (:data:`POLICIES`) or any
    controller spec."""
    return ControllerPolicy(env, name, dtype)
