"""The vectorized training envs: ``SubprocVecEnv`` for N > 1 (one process per env), the
in-process ``DummyVecEnv`` for N = 1.

Every env is ``gymnasium.make("lapservo/ViewHold-v0", **env_kwargs)`` wrapped in
:class:`~lapservo.learn.episodes.TrainingEpisodes` (its own seed stream) and
:class:`~lapservo.learn.observations.FlattenState`. ``env_kwargs`` pass through unchanged, so
the env's options (``action_mode="residual"``, a fast state mode) need nothing here.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from typing import Any

import gymnasium

import lapservo  # noqa: F401 - registers lapservo/ViewHold-v0
from lapservo.env import ENV_ID
from lapservo.learn.episodes import TrainingEpisodes
from lapservo.learn.observations import FlattenState
from lapservo.learn.threads import pin_threads


def make_env(env_kwargs: dict, seed: int = 0, env_index: int = 0) -> gymnasium.Env:
    """One flattened env seeded by stream ``(seed, env_index)``."""

    env = gymnasium.make(ENV_ID, **env_kwargs)
    return FlattenState(TrainingEpisodes(env, seed, env_index))


def make_eval_env(env_kwargs: dict) -> gymnasium.Env:
    """One flattened env whose ``reset(seed=s)`` plays episode seed ``s`` (evaluation)."""

    return FlattenState(gymnasium.make(ENV_ID, **env_kwargs))


def _worker_factory(env_kwargs: dict, seed: int, env_index: int, subprocess: bool) -> Callable:
    def _make() -> gymnasium.Env:

        pin_threads()
        if subprocess:  # Ctrl-C reaches the whole process group: the trainer alone handles it
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        return make_env(env_kwargs, seed, env_index)

    return _make


def make_vec_env(n_envs: int, env_kwargs: dict, seed: int = 0) -> Any:
    """``n_envs`` training envs as a stable-baselines3 VecEnv (env i: stream ``(seed, i)``)."""
    from stable_baselines3.common.vec_env import (  # stable_baselines3: deferred
        DummyVecEnv,
        SubprocVecEnv,
    )

    sub = n_envs > 1
    fns = [_worker_factory(dict(env_kwargs), seed, i, sub) for i in range(n_envs)]
    return SubprocVecEnv(fns, start_method="forkserver") if sub else DummyVecEnv(fns)
