"""The Gymnasium environment ``lapservo/ViewHold-v0`` and the built-in controllers as policies.

``import lapservo`` registers the environment (when gymnasium is installed); then::

    import gymnasium as gym
    env = gym.make("lapservo/ViewHold-v0")              # scenes/randomized.toml, KLT tracker
    obs, info = env.reset(seed=0)                        # a seeded scenario, no model rebuild
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

:class:`ViewHoldEnv` (:mod:`lapservo.env.view_hold`) drives the same
:class:`lapservo.loop.ClosedLoop` as ``lapservo run``; :mod:`lapservo.env.policies` maps the
loop's measurement to an action with any of the five built-in controllers. Spaces, units,
reward, termination and options: docs/env.md. This package imports MuJoCo only when an
environment is built.
"""

from __future__ import annotations

from typing import Any

from lapservo.env.registration import ENV_ID, register_envs

__all__ = ["ENV_ID", "ControllerPolicy", "ViewHoldEnv", "make_policy", "register_envs"]


def __getattr__(name: str) -> Any:  # lazy: the environment module imports the loop
    if name == "ViewHoldEnv":
        from lapservo.env.view_hold import ViewHoldEnv

        return ViewHoldEnv
    if name in ("ControllerPolicy", "make_policy"):
        from lapservo.env import policies

        return getattr(policies, name)
    raise AttributeError(f"module 'lapservo.env' has no attribute {name!r}")
