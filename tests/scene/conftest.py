"""Shared scene fixtures: one compiled scene per configuration and test module."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

SCENES = Path(__file__).resolve().parents[2] / "scenes"


@pytest.fixture(scope="module")
def breathing_scene():
    from lapservo.scene import build_scene

    return build_scene(SCENES / "breathing.toml")
