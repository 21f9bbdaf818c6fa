"""The built-in controllers as policies; the thesis policy through the environment gives the
metrics of run_closed_loop with the same scene, seed and tracker (to rounding)."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.env import make_policy
from lapservo.env.policies import POLICIES
from lapservo.env.view_hold import ViewHoldEnv
from lapservo.loop import run_closed_loop
from lapservo.trocar import cap_scope_speed
from tests.env.conftest import short

KEYS = ("roi_view_error_px", "view_error_px", "rcm_error_mm", "tracker_error_px",
        "pose_deviation_mm", "pose_deviation_deg", "twist_lin_mm_s", "twist_ang_deg_s",
        "tracker_valid_fraction", "joint_speed_max_rad_s")


def _through_env(env, name, seed, dtype=np.float32):
    policy = make_policy(name, env, dtype)
    obs, _ = env.reset(seed=seed)
    infos, ret = [], 0.0
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        infos.append(info)
        ret += r
        if term or trunc:
            return infos, ret, term


# float32 actions (the action space) round the twist to 1e-7: with the truth tracker the metrics
# stay within 1e-7 of the run. The KLT amplifies rounding: with float64 actions (the twist to
# 1e-16) the first frames agree to 1e-13, then a rendered pixel flips (the camera pose differs
# at 1e-16) and the track differs by 1e-8 px, growing to ~0.01 px within 1 s; with float32
# actions ~0.1 px. The tracker's accept/reject decisions (the affine re-fit's NCC threshold) can
# flip on such a difference, one vertex more or less in a frame, and the closed loop carries it
# on: 0.06 px of tracker error and 0.11 px of ROI error in single frames after 0.7 s (seed 3).
# With the KLT the frames are therefore compared until 0.5 s, the whole run by its means.
@pytest.mark.slow
@pytest.mark.parametrize("tracker,dtype,tol", [("truth", np.float32, 1e-6), ("klt", np.float64, 0.05)])
def test_thesis_policy_through_the_env_equals_run_closed_loop(tracker, dtype, tol):
    # fast=False: the run renders and tests occlusion in the depth image; the fast state mode
    # does not (tests/env/test_fast_and_residual.py)
    env = ViewHoldEnv(overrides=short(1.0, f"tracker.kind='{tracker}'"), observations=("uv",),
                      fast=False)
    infos, _, term = _through_env(env, "thesis", seed=3, dtype=dtype)
    run = run_closed_loop(env.cfg, seed=3)
    env.close()
    assert not term and len(infos) == run.frames == len(run.series["t_s"])
    for k in KEYS:
        a = np.array([i[k] for i in infos])
        b = np.array(run.series[k])
        n = len(a) if tracker == "truth" else 15
        np.testing.assert_allclose(a[:n], b[:n], rtol=1e-6, atol=tol, err_msg=k)
        np.testing.assert_allclose(a.mean(), b.mean(), rtol=0.02, atol=tol, err_msg=k)
        if dtype is np.float64:  # bit-level agreement until the first flipped pixel
            np.testing.assert_allclose(a[:5], b[:5], rtol=0, atol=1e-9, err_msg=k)
    assert run.metrics["scenario"]["seed"] == 3


def test_every_builtin_policy_acts_within_the_action_space():
    env = ViewHoldEnv(overrides=short(0.3), observations=("uv", "valid"), tracker="truth")
    assert set(POLICIES) == {"open_loop", "stacked", "averaged", "deformation", "thesis"}
    for name in POLICIES:
        policy = make_policy(name, env)
        env.reset(seed=0)
        a = policy(None)
        assert a.shape == (4,) and a.dtype == np.float32 and np.abs(a).max() <= 1.0
        assert (name == "open_loop") == (not a.any())
        if name != "open_loop":
            # the action's twist is the controller's feedback, both within the scope speed caps
            B, caps = env.measurement().basis, env.cfg.ik.speed_caps
            np.testing.assert_allclose(
                cap_scope_speed(env.action_to_twist(a), B, caps),
                cap_scope_speed(policy.last_output.twist, B, caps), rtol=1e-6, atol=1e-9)
    env.close()
