"""A real PPO training (stable-baselines3, CPU torch, the real env): the 2,000-step smoke run
saves a policy that loads and acts through ``lapservo evaluate``; the same seed repeats a
training (signals: test_train_signals.py, a file of its own so the two workers share them)."""

from __future__ import annotations

import csv
import json
import math

import pytest

from lapservo.cli import main
from tests.learn.conftest import SMOKE


@pytest.mark.slow
def test_smoke_training_saves_a_policy_that_evaluate_loads_and_runs(tmp_path, capsys):
    out = tmp_path / "train"
    assert main(["train", *SMOKE, "--out", str(out)]) == 0
    meta = json.loads((out / "policy.json").read_text())
    assert meta["status"] == "completed" and meta["env_steps"] == 1000
    assert meta["env_kwargs"]["tracker"] == "truth"
    with (out / "train_log.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in rows] == [250, 500, 750, 1000]
    # 1 s episodes are 29 steps: every rollout of 250 steps ends episodes with finite errors
    assert all(int(r["episodes"]) >= 8 for r in rows)
    assert all(0 < float(r["roi_view_error_px_mean"]) < 400 for r in rows)
    assert (out / "checkpoints" / "ppo_500_steps.zip").is_file()
    assert (out / "checkpoints" / "ppo_1000_steps.zip").is_file()
    assert (out / "learning_curve.png").stat().st_size > 10_000
    summary = json.loads((out / "train.json").read_text())
    base = summary["baseline"]
    assert base["name"] == "thesis" and base["n"] == 2
    assert all(s >= 1_000_000 for s in base["seeds"])  # training seeds, not evaluation ones
    assert 0 < base["roi_view_error_px_mean"] < 100
    assert summary["episodes"] >= 30

    capsys.readouterr()
    res = tmp_path / "eval.json"
    assert main(["evaluate", "--policy", str(out / "policy.zip"), "--controllers", "thesis",
                 "--seeds", "3", "--seconds", "0.5", "--quiet", "--out", str(res)]) == 0
    table = capsys.readouterr().out
    assert "roi_view_error_px_minus_thesis" in table
    data = json.loads(res.read_text())
    pol, thesis = data["episodes"]["policy"], data["episodes"]["thesis"]
    assert [e["seed"] for e in pol] == [e["seed"] for e in thesis] == [0, 1, 2]
    for e in pol:
        assert e["steps"] == 15 or e["end"] != "truncated"
        assert all(math.isfinite(e[k]) for k in ("roi_view_error_px", "view_error_px", "return"))
    # the policy acts: its episodes differ from the thesis controller's on the same scenarios
    assert [e["return"] for e in pol] != [e["return"] for e in thesis]
    d = data["table"]["policy"]["roi_view_error_px_minus_thesis"]
    assert d["n"] == 3 and d["half"] is not None and d["half"] > 0

    # scripts/record_policy.py: the policy and thesis on one seed, in one recording and figure
    import importlib.util
    from pathlib import Path

    from lapservo.recording_read import read_rows

    path = Path(__file__).resolve().parents[2] / "scripts" / "record_policy.py"
    spec = importlib.util.spec_from_file_location("record_policy", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    record_policy = mod.main

    rrd, png = tmp_path / "p.rrd", tmp_path / "p.png"
    assert record_policy(["--policy", str(out / "policy.zip"), "--seed", "1", "--seconds", "0.3",
                          "--out", str(rrd), "--png", str(png)]) == 0
    rows = read_rows(rrd)
    for name in ("policy", "thesis"):  # 9 steps each: errors, trocar coordinates, images
        assert rows.get(f"/plots/roi_view_error_px/{name}") == 9, sorted(rows)
        assert rows.get(f"/plots/pan_deg/{name}") == 9 and rows.get(f"/scope/{name}") == 9
    assert rows.get("/plots/insertion_mm/plan") == 9
    assert png.stat().st_size > 10_000
    episodes = capsys.readouterr().out
    assert episodes.count(" steps (truncated)") == 2  # policy and thesis lines
    with pytest.raises(SystemExit) as bad:  # a file that is not a policy: one line, exit 2
        record_policy(["--policy", str(tmp_path / "nowhere.zip"), "--out", str(rrd)])
    assert bad.value.code == 2 and "not a policy file" in capsys.readouterr().err


@pytest.mark.slow
def test_the_same_seed_gives_the_same_training(tmp_path):
    """Deterministic given the settings and the seed: the log (but its wall times) and the
    policy's parameters repeat; another seed gives another training."""
    import torch
    from stable_baselines3 import PPO

    def run(name: str, seed: int):
        out = tmp_path / name
        args = ["train", "--timesteps", "128", "--envs", "1", "--seed", str(seed), "--seconds",
                "0.5", "--n-steps", "64", "--batch-size", "32", "--epochs", "2",
                "--checkpoint-every", "0", "--baseline-episodes", "0", "--quiet", "--out", str(out)]
        assert main(args) == 0
        rows = [{k: v for k, v in r.items() if k != "wall_s"}
                for r in csv.DictReader((out / "train_log.csv").open())]
        params = PPO.load(str(out / "policy.zip"), device="cpu").policy.state_dict()
        return rows, params

    rows_a, pa = run("a", 3)
    rows_b, pb = run("b", 3)
    rows_c, pc = run("c", 4)
    assert rows_a == rows_b and len(rows_a) == 2
    assert all(torch.equal(pa[k], pb[k]) for k in pa)
    assert rows_c != rows_a and not all(torch.equal(pa[k], pc[k]) for k in pa)
