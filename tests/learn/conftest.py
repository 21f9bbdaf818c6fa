"""Shared settings of the learning tests: skip without the ``rl`` extra; short episodes."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import pytest  # noqa: E402

pytest.importorskip("stable_baselines3", reason="needs the rl extra: pip install 'lapservo[rl]'")
pytest.importorskip("torch", reason="needs the rl extra: pip install 'lapservo[rl]'")

#: The smoke training: truth tracker, 1 s episodes (29 steps), 1 env in-process, 4 rollouts of
#: 250 steps, a checkpoint every 500.
SMOKE = ["--timesteps", "1000", "--envs", "1", "--seconds", "1", "--tracker", "truth",
         "--n-steps", "250", "--batch-size", "50", "--epochs", "4",
         "--checkpoint-every", "500", "--baseline-episodes", "2", "--quiet"]
