"""A signal during a real PPO training keeps a loadable checkpoint and exits 128 + N (with one
env, and with two env processes)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

SRC = Path(__file__).resolve().parents[2] / "src"


def _train_with_signal(tmp_path, signame: str, n_envs: int, at: int):
    out = tmp_path / "t"
    env = {**os.environ, "PYTHONPATH": str(SRC), "LAPSERVO_FAULT": f"train_step:{at}={signame}"}
    args = ["--timesteps", "5000", "--envs", str(n_envs), "--seconds", "1", "--tracker",
            "truth", "--n-steps", "100", "--batch-size", "50", "--epochs", "2",
            "--checkpoint-every", "0", "--baseline-episodes", "0", "--quiet"]
    p = subprocess.run([sys.executable, "-m", "lapservo.cli", "train", *args, "--out", str(out)],
                       env=env, capture_output=True, text=True, timeout=300)
    return p, out


def _check_kept(out: Path, at: int) -> None:
    meta = json.loads((out / "policy.json").read_text())
    assert meta["status"] == "interrupted" and meta["env_steps"] == at
    ckpt = out / "checkpoints" / f"ppo_{at}_steps.zip"
    assert ckpt.is_file()
    from stable_baselines3 import PPO

    model = PPO.load(str(ckpt), device="cpu")
    # the flattened default state: 120 tracked vertices x (uv, uv_ref, valid, tracked) and the
    # scope's 9 (trocar 4, trocar_rate 4, plan_time 1)
    assert model.observation_space.shape == (6 * 120 + 9,)
    action, _ = model.predict(np.zeros(6 * 120 + 9, np.float32), deterministic=True)
    assert action.shape == (4,) and np.all(np.isfinite(action))
    rows = list(csv.DictReader((out / "train_log.csv").open()))
    assert int(rows[-1]["env_steps"]) == at  # the partial rollout's episodes are logged


@pytest.mark.slow
def test_sigint_during_training_keeps_a_loadable_checkpoint_and_exits_130(tmp_path):
    p, out = _train_with_signal(tmp_path, "SIGINT", 1, 150)
    assert p.returncode == 130, p.stderr[-2000:]
    _check_kept(out, 150)


@pytest.mark.slow
def test_sigterm_with_two_env_processes_keeps_the_checkpoint_and_exits_143(tmp_path):
    p, out = _train_with_signal(tmp_path, "SIGTERM", 2, 240)
    assert p.returncode == 143, p.stderr[-2000:]
    _check_kept(out, 240)
    assert json.loads((out / "train.json").read_text())["signal"] == "SIGTERM"
