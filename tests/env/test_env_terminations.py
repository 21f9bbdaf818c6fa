"""The environment's ``roi_left_view`` termination (issue 21: no test pinned it): panning the
scope away at full rate ends the episode once less than ``min_roi_in_view`` of the ROI projects
into the image, with that reason; with the bound at 0 the same actions never end it so."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import lapservo  # noqa: F401 - registers lapservo/ViewHold-v0

PAN = np.array([1.0, 0.0, 0.0, 0.0], np.float32)  # full pan rate, nothing else


def _pan_away(min_roi_in_view: float, steps: int = 60):
    env = gym.make("lapservo/ViewHold-v0", scene="combined", seconds=6.0, tracker="truth",
                   action_mode="trocar", min_roi_in_view=min_roi_in_view)
    try:
        env.reset(seed=0)
        for k in range(steps):
            _, _, term, trunc, info = env.step(PAN)
            if term or trunc:
                return k + 1, term, info.get("termination")
        return steps, False, None
    finally:
        env.close()


@pytest.mark.slow
def test_panning_the_roi_out_of_view_terminates_with_its_reason():
    n, term, why = _pan_away(0.5)
    assert term and why == "roi_left_view"
    assert 10 < n < 60  # not at once: the ROI starts in view
    n0, term0, why0 = _pan_away(0.0, steps=n + 10)
    assert why0 != "roi_left_view" and n0 > n
