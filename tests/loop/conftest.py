"""Shared closed-loop configurations (the 1500-vertex liver and 2 ms step of scenes/*.toml)."""

from __future__ import annotations

from lapservo.config import config_from_dict

BASE = {
    "name": "t_breathing",
    "liver": {"target_vertices": 1500},
    "physics": {"timestep_s": 0.002},
    "breathing": {"enabled": True},
    "plan": {"kind": "hold", "duration_s": 5.0},
    "recording": {"enabled": False},
}


def make_cfg(seconds: float, *overrides: str, **tables):
    """The breathing test scene for ``seconds`` with ``--set``-style overrides."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in BASE.items()}
    for k, v in tables.items():
        data[k] = {**data.get(k, {}), **v}
    return config_from_dict(data, "<test>", ".", [f"run.seconds={seconds}", *overrides])
