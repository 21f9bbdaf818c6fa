"""Shared settings of the environment tests: short episodes of the packaged randomized scene."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402


def short(seconds: float, *more: str) -> list[str]:
    """Overrides for a short episode of scenes/randomized.toml."""
    return [f"run.seconds={seconds}", *more]


@pytest.fixture(scope="module")
def randomized_loop():
    """One ClosedLoop of scenes/randomized.toml (1 s episodes), shared by a test module."""
    from lapservo.config import load_config
    from lapservo.loop import ClosedLoop
    from lapservo.resources import scene_path

    loop = ClosedLoop(load_config(scene_path("randomized"), short(1.0)))
    yield loop
    loop.close()
