"""Learning on ``lapservo/ViewHold-v0``: PPO (stable-baselines3, CPU torch) on vectorized envs.

Needs the optional extra ``pip install 'lapservo[rl]'``. One concept per module:

    threads.py       one BLAS / torch thread per process
    seeds.py         training seed streams (one per env) and the held-out evaluation seeds
    observations.py  the Dict observation's state keys flattened for an MLP policy
    episodes.py      per-episode return and view errors in ``info["episode"]``
    vec.py           the vectorized training envs (SubprocVecEnv, DummyVecEnv for one)
    policy_files.py  a policy's zip and its JSON (how to rebuild its env)
    monitor.py       the training callback: progress/ETA, CSV log, checkpoints, stop on signal
    curve.py         the learning-curve PNG
    stats.py         95 % t-intervals and paired differences
    evaluate.py      a saved policy beside the built-in controllers on the same seeds
    trainer.py       ``train(TrainSettings)``: the whole training run
    commands.py      the ``lapservo train`` and ``lapservo evaluate`` subcommands

Only ``commands.py`` is imported by the CLI at start; torch and stable-baselines3 are imported
when a training or a policy evaluation runs. Guide: docs/learning.md.
"""

from __future__ import annotations

from lapservo.errors import InputError

RL_HINT = "pip install 'lapservo[rl]' (stable-baselines3 and CPU torch)"


def require_rl(what: str) -> None:
    """Raise :class:`InputError` naming ``what`` when stable-baselines3 or torch cannot be
    imported (as ``lapservo sweep`` does for Ray)."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError as e:
        raise InputError(f"{what} needs stable-baselines3 and torch ({e.name or e} is missing): "
                         f"{RL_HINT}") from None
