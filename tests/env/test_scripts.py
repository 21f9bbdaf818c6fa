"""scripts/example_gym.py and scripts/evaluate_controllers.py run (short episodes)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))


def _run(*args: str) -> str:
    p = subprocess.run([sys.executable, *args], cwd=ROOT, env=ENV, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-4000:]
    return p.stdout


@pytest.mark.slow
def test_example_gym_prints_both_returns():
    out = _run(str(ROOT / "scripts/example_gym.py"), "--seconds", "0.5", "--seed", "1")
    lines = [ln for ln in out.splitlines() if "return" in ln]
    assert [ln.split(":")[0].strip() for ln in lines] == ["random", "thesis"], out
    assert "scenario of seed 1" in out


@pytest.mark.slow
def test_evaluate_controllers_writes_a_table(tmp_path):
    out = tmp_path / "e.json"
    text = _run(str(ROOT / "scripts/evaluate_controllers.py"), "--seeds", "2", "--seconds", "0.3",
                "--controllers", "open_loop,thesis", "--tracker", "truth", "--out", str(out))
    assert "| thesis |" in text and "| open_loop |" in text
    doc = json.loads(out.read_text())
    assert set(doc["table"]) == {"open_loop", "thesis"} and doc["table"]["thesis"]["n"] == 2
    assert [e["seed"] for e in doc["episodes"]["thesis"]] == [0, 1]
