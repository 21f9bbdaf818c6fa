"""The Gymnasium environment ``lapservo/ViewHold-v0`` and the built-in controllers as policies.

``import lapservo`` registers the environment (when gymnasium is installed); then::

    import gymnasium as gym
    env = gym.make("lapservo/ViewHold-v0")              # scenes/randomized.toml, KLT tracker
    obs, info = env.reset(seed=0)                        # a seeded scenario, no model rebuild
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

:class:`ViewHoldEnv` (:mod:`lapservo.env.view_hold`) drives the same
:class:`lapservo.loop.ClosedLoop` as ``lapservo run``; :mod:`lapservo.env.policies` maps the
loop's measurement to an action with any of the five built-in controllers. Spaces, units,
reward, termination and options: docs/env.md. The names load lazily (PEP 562,
:mod:`lapservo._lazy`): this package imports MuJoCo only when an environment is built.
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.env.registration": ["ENV_ID", "register_envs"],
    "lapservo.env.view_hold": ["ViewHoldEnv"],  # the loop: MuJoCo when an environment is built
    "lapservo.env.policies": ["ControllerPolicy", "make_policy"],
})
