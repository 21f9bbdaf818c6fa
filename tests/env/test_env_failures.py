"""ViewHoldEnv: options outside their ranges are refused; a failed step says why (a plug-in's
error naming its class, diverged physics), and the ROI leaving the view terminates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lapservo.env import ViewHoldEnv
from lapservo.errors import InputError
from tests.env.conftest import short


@pytest.mark.parametrize(("option", "value", "match"), [
    ("min_roi_in_view", 5.0, r"min_roi_in_view = 5\.0; allowed: a fraction in \[0, 1\]"),
    ("min_roi_in_view", -0.1, "min_roi_in_view"),
    ("min_roi_in_view", math.nan, "min_roi_in_view = nan"),
    ("max_rcm_error_mm", -1, r"max_rcm_error_mm = -1; allowed: a finite number of mm > 0"),
    ("max_rcm_error_mm", 0.0, "max_rcm_error_mm"),
    ("max_rcm_error_mm", math.nan, "max_rcm_error_mm = nan"),
    ("max_rcm_error_mm", math.inf, "max_rcm_error_mm = inf"),
    ("max_rcm_error_mm", "1", "a number"),
    ("seconds", 0.0, r"seconds = 0\.0; allowed: None"),
    ("seconds", math.nan, "seconds = nan"),
    ("roi_lost_penalty_px", -5.0, "roi_lost_penalty_px"),
    ("roi_lost_penalty_px", math.inf, "roi_lost_penalty_px"),
])
def test_out_of_range_options_are_refused_naming_the_option(option, value, match):
    with pytest.raises(InputError, match=match):
        ViewHoldEnv(**{option: value})


class FailsAtFrame3:
    """A truth tracker that raises on its fourth update (a bug of the plug-in)."""

    def __init__(self):
        self.n = 0

    @classmethod
    def from_config(cls, cfg, scene=None, surface_offset_m=0.0, **ctx):
        from lapservo.tracking.oracle import OracleTracker

        t = cls()
        t.inner = OracleTracker(scene.liver_surface_vertices_world, surface_offset_m)
        return t

    def register(self, frame, ids, uv0, mesh_faces=None):
        self.n = 0
        return self.inner.register(frame, ids, uv0, mesh_faces)

    def update(self, frame):
        self.n += 1
        if self.n == 4:
            raise ZeroDivisionError("bad frame")
        return self.inner.update(frame)


def test_a_plugin_error_and_diverged_physics_are_told_apart():
    env = ViewHoldEnv(overrides=short(1.0), observations=("uv",), tracker=FailsAtFrame3)
    env.reset(seed=0)  # the first update is at reset (frame 0 is sensed)
    steps = [env.step(np.zeros(4, np.float32)) for _ in range(2)]
    assert all(not term for _, _, term, _, _ in steps)
    obs, r, term, trunc, info = env.step(np.zeros(4, np.float32))  # frame 3 is tracked: fails
    assert term and not trunc and info["termination"] == "plugin_error"
    assert info["plugin"].endswith(":FailsAtFrame3") and "ZeroDivisionError" in info["failure"]
    left = env.loop.n_frames - 3  # the steps after the failed third one: the terminal penalty
    assert r == -env.roi_lost_penalty_px - env.termination_penalty * left
    assert left == 26 and obs in env.observation_space

    env.reset(seed=0)
    loop = env.unwrapped.loop
    real = loop.scene.step_many

    def diverging(*a, **kw):  # this frame's physics blows up
        real(*a, **kw)
        loop.scene.data.qpos[-1] = np.nan

    loop.scene.step_many = diverging
    try:
        obs, r, term, trunc, info = env.step(np.zeros(4, np.float32))
    finally:
        del loop.scene.step_many
    assert term and info["termination"] == "simulation_diverged" and "plugin" not in info
    assert "SimulationDiverged" in info["failure"]

    import mujoco

    env.reset(seed=0)
    d = loop.scene.data
    q = loop.scene.arm.q(d).copy()
    q[0] = loop.ik.q_upper[0] + 0.5  # the arm pushed past joint 1's limit: no joint command
    loop.scene.arm.set_q(d, q)
    mujoco.mj_forward(loop.scene.model, d)
    obs, r, term, trunc, info = env.step(np.zeros(4, np.float32))
    assert term and info["termination"] == "ik_infeasible" and "IKInfeasible" in info["failure"]
    env.close()


def test_the_roi_leaving_the_view_terminates():
    env = ViewHoldEnv(overrides=short(2.0), observations=("uv",), tracker="truth")
    env.reset(seed=0)
    fractions = []
    for _ in range(60):  # full pan about the trocar: the ROI drifts out of the image (~1.3 s)
        obs, r, term, trunc, info = env.step(np.array([1.0, 0, 0, 0], np.float32))
        fractions.append(info["next_roi_in_view_fraction"])
        if term or trunc:
            break
    assert term and info["termination"] == "roi_left_view", fractions
    assert fractions[-1] < env.min_roi_in_view == 0.5 <= min(fractions[:-1]), fractions
    assert len(fractions) > 10 and not trunc
    env.close()
