"""lapservo/ViewHold-v0: Gymnasium's env checker, determinism, the vector env, bad options."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import lapservo  # noqa: F401 - registers the environment
from lapservo.env import ENV_ID, ViewHoldEnv
from lapservo.env.view_hold import OBS_KEYS
from tests.env.conftest import short


@pytest.mark.slow
def test_registered_on_import_and_check_env_passes():
    assert ENV_ID in gym.registry
    env = gym.make(ENV_ID, overrides=short(0.3, "estimator.name='deform'"), observations=OBS_KEYS,
                   render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not [str(w.message) for w in caught if "lapservo" in str(w.message) or "ViewHold" in str(w.message)]
    u = env.unwrapped
    obs, info = env.reset(seed=2)
    assert set(obs) == set(OBS_KEYS) and obs in env.observation_space
    assert info["scenario"]["seed"] == 2 and info["reset_time_s"] < 30
    assert (obs["tracked"].sum() == info["n_tracked"]) and not obs["valid"][info["n_tracked"]:].any()
    img = env.render()
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    state = [k for k in OBS_KEYS if k not in ("rgb", "depth", "estimate")]
    fast = gym.make(ENV_ID, overrides=short(0.3), observations=state, tracker="truth",
                    render_mode="rgb_array")
    check_env(fast.unwrapped)  # the fast state mode: no image, render() still draws one
    fast.reset(seed=2)
    assert fast.unwrapped.fast and fast.render().shape == (240, 320, 3)
    fast.close()
    np.testing.assert_array_equal(img, obs["rgb"])
    env.close()
    assert u.loop is None  # the renderer is freed
    env.close()


def _episode(env, seed, n, actions):
    obs, info = env.reset(seed=seed)
    info.pop("reset_time_s")  # wall clock
    out = [(obs, info)]
    for a in actions[:n]:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            break
    return out


def test_same_seed_identical_observations_rewards_infos_over_30_steps():
    env = gym.make(ENV_ID, overrides=short(1.2), observations=("rgb", "uv", "valid", "uv_ref"))
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.3, 0.3, (30, 4)).astype(np.float32)
    a = _episode(env, 21, 30, actions)
    other = _episode(env, 22, 30, actions)
    b = _episode(env, 21, 30, actions)
    assert len(a) == len(b) == 31
    for x, y in zip(a, b, strict=True):
        for k in x[0]:
            np.testing.assert_array_equal(x[0][k], y[0][k])
        assert repr(x[1:]) == repr(y[1:])  # rewards, flags, infos (NaN-safe, bit for bit)
    assert a[0][1]["scenario"] != other[0][1]["scenario"]
    assert a[0][1]["scenario"]["breathing_amplitude_m"] != other[0][1]["scenario"]["breathing_amplitude_m"]
    assert not np.array_equal(a[5][0]["rgb"], other[5][0]["rgb"])
    # the reward is minus the ROI view error of the new frame: next frame's metric
    for i in range(1, 30):
        assert a[i][1] == -a[i + 1][4]["roi_view_error_px"] == -a[i][4]["next_roi_view_error_px"]
    env.close()


def test_reset_without_seed_follows_the_env_generator():
    env = gym.make(ENV_ID, overrides=short(0.3), observations=("uv",), tracker="truth")
    _, i1 = env.reset(seed=5)
    _, i2 = env.reset()
    _, i3 = env.reset(seed=5)
    _, i4 = env.reset()
    assert i1["scenario"] == i3["scenario"] and i2["scenario"] == i4["scenario"]
    assert i2["episode_seed"] != 5
    _, i5 = env.reset(options={"episode_seed": 5})
    assert i5["scenario"] == i1["scenario"]
    env.close()


def test_bad_options_give_clear_errors():
    with pytest.raises(ValueError, match=r"unknown observation key.*'rbg'.*choose from"):
        gym.make(ENV_ID, observations=("rbg", "uv"))
    with pytest.raises(ValueError, match="action_mode"):
        ViewHoldEnv(action_mode="joints")
    with pytest.raises(Exception, match="controller.gian"):
        ViewHoldEnv(overrides=["controller.gian=3"])
    env = ViewHoldEnv(overrides=short(0.3), observations=("uv",), tracker="truth")
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(4))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action of shape \(6,\); expected \(4,\)"):
        env.step(np.zeros(6))
    with pytest.raises(ValueError, match="must be finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="unknown options"):
        env.reset(options={"sed": 1})
    obs, r, term, trunc, info = env.step(np.zeros(4, np.float32))  # still usable
    assert np.isfinite(r)
    env.close()


def test_twist_action_mode_reward_fn_and_termination_on_rcm():
    calls = []

    def reward(view, rec, env):
        calls.append(rec.index)
        return -view["view_error_px"]

    env = ViewHoldEnv(overrides=short(0.5), observations=("uv", "valid"), tracker="truth",
                      action_mode="twist", reward_fn=reward, max_rcm_error_mm=1e-9)
    assert env.action_space.shape == (6,)
    env.reset(seed=1)
    obs, r, term, trunc, info = env.step(np.zeros(6, np.float32))
    left = env.loop.n_frames - 1  # the terminal penalty: the worst step's reward per step left
    assert calls == [0] and r == -info["next_view_error_px"] - env.termination_penalty * left
    assert term and info["termination"] == "rcm_error" and left == 14
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step(np.zeros(6))
    env.close()


@pytest.mark.slow
def test_async_vector_env_with_two_envs():
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="async",
                        vector_kwargs={"context": "spawn"}, overrides=short(0.2),
                        observations=("uv", "valid"), tracker="truth")
    try:
        obs, info = venv.reset(seed=[1, 2])
        assert obs["uv"].shape == (2, 120, 2) and list(info["episode_seed"]) == [1, 2]
        dones = 0
        for _ in range(7):
            obs, r, term, trunc, info = venv.step(venv.action_space.sample())
            assert r.shape == (2,) and np.isfinite(r).all()
            dones += int(trunc.sum())
        assert dones == 2  # 0.2 s = 5 frames: both truncated, then auto-reset
    finally:
        venv.close()


def test_module_prefix_registers_without_importing_lapservo_first():
    import subprocess
    import sys

    code = ("import gymnasium as gym; e = gym.make('lapservo:lapservo/ViewHold-v0'); "
            "print(type(e.unwrapped).__name__, e.action_space.shape)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and "ViewHoldEnv (4,)" in p.stdout, p.stderr[-2000:]
