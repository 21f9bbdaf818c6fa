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
    rl.py            the optional extra's check (``require_rl``)

Only ``commands.py`` is imported by the CLI at start; torch and stable-baselines3 are imported
when a training or a policy evaluation runs. Guide: docs/learning.md.
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.learn.rl": ["RL_HINT", "require_rl"],
})
