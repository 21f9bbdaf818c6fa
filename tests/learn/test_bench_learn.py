"""scripts/bench_learn.py runs briefly and writes its table's JSON."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_bench_learn_writes_rates_for_each_configuration(tmp_path):
    out = tmp_path / "b.json"
    p = subprocess.run([sys.executable, str(ROOT / "scripts/bench_learn.py"), "--steps", "64",
                        "--n-steps", "32", "--envs", "1", "--seconds", "0.5", "--out", str(out)],
                       env={**os.environ, "PYTHONPATH": str(ROOT / "src")}, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    rows = json.loads(out.read_text())["rows"]
    assert [(r["config"], r["envs"]) for r in rows] == [("env only", 1), ("PPO", 1)]
    assert all(r["steps"] == 64 and 1 < r["steps_per_s"] < 10_000 for r in rows)
    assert "| PPO | 1 |" in p.stdout
