"""The fast state mode (no render), the scope state keys, the residual action mode and the
termination penalty of ViewHold-v0."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.env.state import trocar_coordinates
from lapservo.env.view_hold import ViewHoldEnv
from lapservo.errors import InputError
from lapservo.loop import run_closed_loop
from lapservo.trajectory import RCMPose
from tests.env.conftest import short

STATE = ("uv", "valid", "uv_ref", "tracked", "trocar", "trocar_rate", "plan_time")


@pytest.mark.slow
def test_fast_mode_renders_nothing_and_gives_the_image_modes_pixels():
    """Same seed, same actions: the tracked and reference pixels and the scope state are the
    image mode's bit for bit; validity differs only where the depth image occludes a vertex."""
    fast = ViewHoldEnv(overrides=short(1.0), observations=STATE, tracker="truth")
    slow = ViewHoldEnv(overrides=short(1.0), observations=STATE, tracker="truth", fast=False)
    oa, _ = fast.reset(seed=5)
    ob, _ = slow.reset(seed=5)
    assert fast.fast and not slow.fast
    renders = []
    real = fast.loop.sensor.renderer.render
    fast.loop.sensor.renderer.render = lambda *a, **kw: renders.append(1) or real(*a, **kw)
    rng = np.random.default_rng(1)
    rewards = []
    for _ in range(29):
        act = rng.uniform(-0.5, 0.5, 4).astype(np.float32)
        oa, ra, ta, _, ia = fast.step(act)
        ob, rb, tb, _, ib = slow.step(act)
        assert oa in fast.observation_space
        for k in ("uv", "uv_ref", "tracked", "trocar", "trocar_rate", "plan_time"):
            np.testing.assert_array_equal(oa[k], ob[k], err_msg=k)
        assert (oa["valid"] >= ob["valid"]).all()  # no occlusion test: never fewer valid
        assert ia["rcm_error_mm"] == ib["rcm_error_mm"]
        rewards.append((ra, rb))
        if ta or tb:
            break
    assert renders == []
    r = np.array(rewards)
    assert np.abs(r[:, 0] - r[:, 1]).max() < 2.0, r  # occlusion moves the ROI error < 2 px
    assert oa["plan_time"][0] == pytest.approx(1.0)
    fast.close()
    slow.close()


def test_fast_mode_is_refused_where_the_image_is_read():
    env = ViewHoldEnv(overrides=short(0.2), observations=("rgb", "uv"), tracker="truth",
                      fast=True)
    with pytest.raises(InputError, match="observation key 'rgb'"):
        env.reset(seed=0)
    with pytest.raises(InputError, match="fast = 'yes'"):
        ViewHoldEnv(fast="yes")
    auto = ViewHoldEnv(overrides=short(0.2), observations=("uv",), tracker="klt")
    auto.reset(seed=0)
    assert not auto.fast and auto.loop.sensor.render_frames  # the KLT reads the image
    auto.close()


def test_trocar_coordinates_invert_the_rcm_frame(randomized_loop):
    frame = randomized_loop.traj.frame
    for p in (RCMPose(0.1, -0.2, 0.3, 0.07), RCMPose(-0.6, 0.4, -3.0, 0.14)):
        x = trocar_coordinates(frame.T_world_cam(p), frame)
        np.testing.assert_allclose(x, p.as_array(), atol=1e-12)


@pytest.mark.slow
def test_residual_with_zero_action_is_the_controllers_own_run():
    """Zero residual: every metric and reward of lapservo run's thesis controller, bit for bit."""
    env = ViewHoldEnv(overrides=short(1.0, "tracker.kind='truth'"), observations=("uv",),
                      action_mode="residual", fast=False)
    env.reset(seed=3)
    infos, rewards = [], []
    while True:
        obs, r, term, trunc, info = env.step(np.zeros(4, np.float32))
        infos.append(info)
        rewards.append(r)
        if term or trunc:
            break
    run = run_closed_loop(env.cfg, seed=3)
    assert not term and len(infos) == run.frames
    for k in ("roi_view_error_px", "view_error_px", "rcm_error_mm", "twist_lin_mm_s",
              "triangles_used", "pose_deviation_mm"):
        np.testing.assert_array_equal([i[k] for i in infos], run.series[k], err_msg=k)
    # the reward is the next frame's ROI error: run's frames 1.. (the last one is beyond the run)
    np.testing.assert_array_equal(rewards[:-1], -np.array(run.series["roi_view_error_px"][1:]))
    env.close()


def test_a_residual_action_adds_its_scaled_twist_to_the_controllers():
    env = ViewHoldEnv(overrides=short(0.5), observations=("uv",), tracker="truth",
                      action_mode="residual", residual_scale=0.5)
    env.reset(seed=3)
    loop = env.loop
    base = env.residual.output(loop).twist.copy()
    a = np.array([0.4, -0.2, 0.6, 0.8], np.float32)
    full = env.action_to_twist(a)  # the trocar mode's twist at the full caps
    out = env.residual.combine(loop, full)
    np.testing.assert_allclose(out.twist, base + 0.5 * full, atol=1e-15)
    np.testing.assert_allclose(env.twist_to_action(out.twist, np.float64), a, atol=1e-6)
    _, r0, *_ = env.step(np.zeros(4, np.float32))
    env.reset(seed=3)
    _, r1, *_, info = env.step(a)
    assert info["twist_lin_mm_s"] > 0 and r0 != r1
    with pytest.raises(InputError, match="residual_scale"):
        ViewHoldEnv(action_mode="residual", residual_scale=2.0)
    env.close()


def _pan_episode(**options) -> tuple[list[float], dict]:
    env = ViewHoldEnv(overrides=short(2.0), observations=("uv",), tracker="truth", **options)
    env.reset(seed=0)
    rewards = []
    while True:  # full pan: the ROI leaves the view after ~1.3 s
        _, r, term, trunc, info = env.step(np.array([1.0, 0, 0, 0], np.float32))
        rewards.append(r)
        if term or trunc:
            env.close()
            return rewards, {**info, "penalty": env.termination_penalty, "term": term}


@pytest.mark.slow
def test_terminating_early_never_pays():
    """The terminating step adds the worst step's reward for every step left: the return is
    below that of the same episode going on (min_roi_in_view = 0: no termination)."""
    rewards, info = _pan_episode()
    assert info["term"] and info["termination"] == "roi_left_view"
    n_frames = 59  # 2 s at 30 Hz (34 ms frames)
    left = n_frames - len(rewards)
    worst = info["penalty"]
    assert left > 10 and worst == pytest.approx(np.hypot(320, 240))
    step_reward = -info["next_roi_view_error_px"]
    assert rewards[-1] == pytest.approx(step_reward - worst * left)
    going_on, info_on = _pan_episode(min_roi_in_view=0.0)
    assert not info_on["term"] and len(going_on) == n_frames
    assert going_on[: len(rewards) - 1] == rewards[:-1]
    assert sum(rewards) < sum(going_on)
    unpenalized, _ = _pan_episode(termination_penalty=0.0)
    assert unpenalized[-1] == pytest.approx(step_reward)
    assert sum(unpenalized) > sum(going_on)  # without the penalty, ending early pays


@pytest.mark.slow
def test_the_estimate_key_holds_the_estimated_roi_where_the_truth_is():
    """With the deform estimator (no depth image: the fast mode), the ROI's estimated pixels lie
    within a pixel of its true pixels, and the depths are those of the scope's view."""
    with pytest.raises(InputError, match="estimator.name"):
        ViewHoldEnv(overrides=short(0.3), observations=("estimate",))
    env = ViewHoldEnv(overrides=short(0.7, "estimator.name='deform'"),
                      observations=("uv", "estimate"), tracker="truth")
    env.reset(seed=3)
    loop = env.loop
    roi = np.flatnonzero(loop.truth.roi_mask)
    assert env.fast and env.observation_space["estimate"].shape == (roi.size, 4)
    half = np.array([160.0, 120.0])
    for _ in range(20):
        obs, *_ = env.step(np.zeros(4, np.float32))
        assert obs in env.observation_space
        e = obs["estimate"]
        T = loop.scene.T_world_cam()
        tf = loop.truth.frame(loop.scene.liver_surface_vertices_world(), T,
                              loop.traj.T_world_cam(loop.k * loop.dt_frame), None)
        seen = (e[:, 3] > 0) & tf.visible[roi]
        assert seen.mean() > 0.5
        err_px = np.linalg.norm(e[seen, :2] * half + half - tf.uv_px[roi][seen], axis=1)
        assert np.median(err_px) < 1.0 and err_px.max() < 10.0
        Z_true = ((tf.P_world[roi] - T[:3, 3]) @ T[:3, :3])[:, 2]
        np.testing.assert_allclose(e[seen, 2], Z_true[seen], atol=5e-3)  # m
    env.close()
