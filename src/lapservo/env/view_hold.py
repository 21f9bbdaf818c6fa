"""``lapservo/ViewHold-v0``: keep the laparoscope's view of a breathing, pushed liver steady.

The environment drives the same :class:`lapservo.loop.ClosedLoop` as ``lapservo run``: the Jaco
arm holds the scope through a trocar, mink IK turns the camera twist into joint commands, the
liver breathes and is retracted, a tracker follows liver vertices in the rendered image. The
agent replaces the controller: its action is the feedback that the loop shapes (speed caps, rate
limit) and adds to the reference plan's feed-forward.

One ``step`` is one camera frame (``render.fps_hz``): the action decided on the observation of
frame k is applied to frame k, the physics runs to frame k + 1, and the observation, reward and
termination describe frame k + 1. ``info`` holds every per-frame metric of metrics.json for
frame k (the frame the action was applied to, the same values ``lapservo run`` records).

The observations are made in :mod:`lapservo.env.observations`, the actions mapped in
:mod:`lapservo.env.actions`, the reward and termination read the loop's ground truth
(:class:`lapservo.loop.truth.GroundTruthView`). Spaces, units, reward, termination and options:
docs/env.md.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from lapservo.config import SceneConfig, config_from_dict, load_config, with_overrides
from lapservo.env.actions import ACTION_MODES, ActionMap
from lapservo.env.estimate_obs import EstimateTap
from lapservo.env.fast import apply_fast_mode
from lapservo.env.observations import (  # noqa: F401 - the names importable here as before
    DEFAULT_OBS,
    DEPTH_MAX_M,
    IMAGE_KEYS,
    OBS_KEYS,
    UV_LIMIT_PX,
    check_keys,
    observation_space,
    observe,
)
from lapservo.env.residual import RESIDUAL_SCALE, ResidualBase, check_scale
from lapservo.env.state import ScopeState
from lapservo.errors import (
    IKInfeasible,
    InputError,
    PluginFailure,
    PluginOutputError,
    ResetNeeded,
    SimulationDiverged,
)
from lapservo.loop import ClosedLoop
from lapservo.resources import scene_path

__all__ = ["ACTION_MODES", "DEFAULT_OBS", "OBS_KEYS", "ViewHoldEnv", "default_reward"]

#: ``info["termination"]`` of a step that failed, by the error's family.
FAILURES = ((SimulationDiverged, "simulation_diverged"), (IKInfeasible, "ik_infeasible"),
            (PluginOutputError, "plugin_error"), (PluginFailure, "plugin_error"))


def _check_options(max_rcm_error_mm: float, min_roi_in_view: float, seconds: float | None,
                   roi_lost_penalty_px: float | None, termination_penalty: float | None,
                   fast: Any) -> None:
    """The constructor's numeric options in their ranges (InputError naming the option)."""
    def bad(name: str, value: Any, allowed: str) -> InputError:
        return InputError(f"ViewHoldEnv: {name} = {value!r}; allowed: {allowed}")

    def num(name: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise bad(name, value, "a number")
        return float(value)

    if not 0.0 <= num("min_roi_in_view", min_roi_in_view) <= 1.0:
        raise bad("min_roi_in_view", min_roi_in_view, "a fraction in [0, 1]")
    x = num("max_rcm_error_mm", max_rcm_error_mm)
    if not (math.isfinite(x) and x > 0.0):
        raise bad("max_rcm_error_mm", max_rcm_error_mm, "a finite number of mm > 0")
    if seconds is not None:
        x = num("seconds", seconds)
        if not (math.isfinite(x) and x > 0.0):
            raise bad("seconds", seconds, "None (the scene's run.seconds) or a finite number > 0")
    if roi_lost_penalty_px is not None:
        x = num("roi_lost_penalty_px", roi_lost_penalty_px)
        if not (math.isfinite(x) and x >= 0.0):
            raise bad("roi_lost_penalty_px", roi_lost_penalty_px,
                      "None (the image diagonal) or a finite number of px >= 0")
    if termination_penalty is not None:
        x = num("termination_penalty", termination_penalty)
        if not (math.isfinite(x) and x >= 0.0):
            raise bad("termination_penalty", termination_penalty,
                      "None (the worst step's reward) or a finite number >= 0 per step left")
    if fast not in (None, True, False):
        raise bad("fast", fast, "None (when nothing reads the image), True or False")


def default_reward(view: dict, rec: Any, env: ViewHoldEnv) -> float:
    """Minus the ROI view error (px) of the new frame; minus ``roi_lost_penalty_px`` when it
    is undefined (no ROI vertex seen both now and from the reference)."""
    e = view["roi_view_error_px"]
    return -float(e) if math.isfinite(e) else -float(env.roi_lost_penalty_px)


class ViewHoldEnv(gymnasium.Env):
    """Hold the view of the liver's region of interest through the trocar.

    Args (all keyword; ``gymnasium.make("lapservo/ViewHold-v0", **kwargs)``):
        scene: a packaged scene name or a TOML path (default ``"randomized"``: a new scenario
            at every seed); ignored when ``config`` is given.
        config: a :class:`lapservo.config.SceneConfig` or a table (dict) of one.
        overrides: ``--set``-style ``"key=value"`` strings applied to the scene.
        observations: the observation keys, a subset of :data:`OBS_KEYS`.
        tracker: ``"klt"``, ``"truth"``, ``"package.module:Class"``, a class or an object
            (None: the scene's ``tracker.kind``).
        action_mode: ``"trocar"`` (4 rates pan, tilt, roll, insertion in [-1, 1] of the speed
            caps), ``"twist"`` (6-DoF camera twist in [-1, 1], realised by the IK as far as
            the trocar allows) or ``"residual"`` (the trocar rates times ``residual_scale``,
            added to ``residual_controller``'s twist; :mod:`lapservo.env.residual`).
        reward_fn: ``f(view, rec, env) -> float`` replacing :func:`default_reward` (``view``:
            the new frame's ground truth, ``rec``: the applied frame's FrameRecord).
        seconds: episode length (s; None: the scene's ``run.seconds``): truncation.
        max_rcm_error_mm: terminate when the shaft leaves the trocar by more (1 mm).
        min_roi_in_view: terminate when a smaller fraction of the ROI vertices projects into
            the image (the ROI leaves the view).
        roi_lost_penalty_px: the reward's error when the ROI error is undefined (None: the
            image diagonal).
        render_mode: None or ``"rgb_array"`` (``render()`` returns the scope image).
        residual_controller, residual_scale: the controller under a residual action (default
            ``"thesis"``) and the share of the speed caps an action of 1.0 adds (0.25).
        termination_penalty: reward added on a terminating step per step left in the episode
            (None: the worst step's reward, ``max(image diagonal, roi_lost_penalty_px)``; 0: none).
        fast: the fast state mode (:mod:`lapservo.env.fast`): None renders nothing when nothing
            reads the image, False always renders, True requires the fast mode.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        scene: str | Path = "randomized",
        config: SceneConfig | dict | None = None,
        overrides: Sequence[str] = (),
        observations: Sequence[str] = DEFAULT_OBS,
        tracker: Any = None,
        action_mode: str = "trocar",
        reward_fn: Callable[[dict, Any, ViewHoldEnv], float] | None = None,
        seconds: float | None = None,
        max_rcm_error_mm: float = 1.0,
        min_roi_in_view: float = 0.5,
        roi_lost_penalty_px: float | None = None,
        render_mode: str | None = None,
        residual_controller: Any = "thesis",
        residual_scale: float = RESIDUAL_SCALE,
        termination_penalty: float | None = None,
        fast: bool | None = None,
    ) -> None:
        super().__init__()
        _check_options(max_rcm_error_mm, min_roi_in_view, seconds, roi_lost_penalty_px,
                       termination_penalty, fast)
        self.cfg = self._load(scene, config, overrides, seconds)
        self.obs_keys = check_keys(observations)
        self.actions = ActionMap(action_mode, self.cfg.ik.speed_caps)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"ViewHoldEnv: render_mode = {render_mode!r}; allowed: None, 'rgb_array'")
        if reward_fn is not None and not callable(reward_fn):
            raise TypeError(f"ViewHoldEnv: reward_fn must be callable, got {reward_fn!r}")
        self.action_mode, self.render_mode = action_mode, render_mode
        self.tracker_spec = tracker
        self.reward_fn = reward_fn or default_reward
        self.max_rcm_error_mm = float(max_rcm_error_mm)
        self.min_roi_in_view = float(min_roi_in_view)
        W, H = self.cfg.render.width, self.cfg.render.height
        self.roi_lost_penalty_px = (
            float(math.hypot(W, H)) if roi_lost_penalty_px is None else float(roi_lost_penalty_px)
        )
        worst = max(float(math.hypot(W, H)), self.roi_lost_penalty_px)
        self.termination_penalty = worst if termination_penalty is None else float(termination_penalty)
        self.fast_option, self.fast = fast, False
        self.residual = None
        if action_mode == "residual":
            self.residual = ResidualBase(residual_controller, self.cfg.controller,
                                         check_scale(residual_scale))
        self.scope_state = ScopeState(self.cfg.ik.speed_caps)
        self.metadata = {**self.metadata, "render_fps": self.cfg.render.fps_hz}
        self.observation_space = observation_space(self.cfg, self.obs_keys)
        self.action_space = self.actions.space
        self.action_scale = self.actions.scale
        self.loop = None  # built on the first reset (cheap construction, vector envs)
        self._obs: dict | None = None
        self._ended = True
        self.last_reset_s = float("nan")

    # ------------------------------------------------------------------ construction

    @staticmethod
    def _load(scene, config, overrides, seconds) -> SceneConfig:
        sets = list(overrides) + ([f"run.seconds={float(seconds)!r}"] if seconds is not None else [])
        if isinstance(config, SceneConfig):
            return with_overrides(config, sets)
        if isinstance(config, dict):
            return config_from_dict(config, "<ViewHoldEnv config>", ".", sets)
        if config is not None:
            raise TypeError(f"ViewHoldEnv: config must be a SceneConfig or a dict, got {config!r}")
        return load_config(scene_path(scene), sets)

    def _build(self) -> None:
        cfg = dataclasses.replace(self.cfg, recording=dataclasses.replace(self.cfg.recording, enabled=False))
        self.loop = ClosedLoop(cfg, tracker=self.tracker_spec)
        if "estimate" in self.obs_keys:
            self.loop.estimator = EstimateTap(self.loop.estimator, self.loop)
        try:
            self.fast = apply_fast_mode(self.loop, self.fast_option, self.obs_keys, IMAGE_KEYS)
        except BaseException:
            self.loop.close()
            self.loop = None
            raise

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new episode: ``seed`` (None: drawn from the env's generator) seeds the scenario
        and the tracker noise (the loop's ``reset(seed)``, no model rebuild). ``options``:
        ``{"episode_seed": int}`` overrides the episode seed alone."""
        super().reset(seed=seed)
        options = dict(options or {})
        ep_seed = options.pop("episode_seed", None)
        if options:
            raise ValueError(f"ViewHoldEnv.reset: unknown options {sorted(options)}; allowed: episode_seed")
        if ep_seed is None:
            ep_seed = seed if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        if self.loop is None:
            self._build()
        t0 = time.perf_counter()
        if self.residual is not None:
            self.residual.clear()
        episode = self.loop.reset(int(ep_seed))
        frame, _track = self.loop.sense()
        self.last_reset_s = time.perf_counter() - t0
        self._ended = False
        self._obs = self._observe()
        info = {
            "episode_seed": int(ep_seed),
            "scenario": dict(episode.info.get("scenario", {})),
            "n_tracked": int(len(episode.vertex_ids)),
            "reset_time_s": self.last_reset_s,
        }
        return self._copy_obs(), info

    def step(self, action):
        if self.loop is None or self._ended:
            raise ResetNeeded("ViewHoldEnv.step() before reset() or after the episode ended")
        loop, k0 = self.loop, self.loop.k
        try:
            twist = self.action_to_twist(action)
            if self.residual is not None:
                twist = self.residual.combine(loop, twist)
            rec = loop.step(action_twist=twist)
            loop.sense()  # frame k + 1: the new observation
        except (SimulationDiverged, IKInfeasible, PluginOutputError, PluginFailure) as e:
            return self._failed(e, k0)
        self._obs = self._observe()
        view = self.view_now()
        reward = float(self.reward_fn(view, rec, self))
        term = None
        if not view["rcm_error_mm"] <= self.max_rcm_error_mm:
            term = "rcm_error"
        elif not view["roi_in_view_fraction"] >= self.min_roi_in_view:
            term = "roi_left_view"
        truncated = term is None and loop.done
        self._ended = term is not None or truncated
        if term is not None:
            reward -= self.termination_penalty * self.steps_left()
        info = {k: float(v) for k, v in rec.metrics.items()}
        info.update({f"next_{k}": float(v) for k, v in view.items()})
        info["frame"] = int(rec.index)
        if term is not None:
            info["termination"] = term
        return self._copy_obs(), reward, term is not None, truncated, info

    def _failed(self, e: BaseException, k0: int):
        """The step's answer when the physics, the IK or a plug-in failed: terminated, the last
        observation, the reason (``simulation_diverged``, ``ik_infeasible``, ``plugin_error``
        with ``info["plugin"]`` the plug-in's class) and the error in ``info["failure"]``."""
        self._ended = True
        term = next(name for cls, name in FAILURES if isinstance(e, cls))
        info = {"failure": f"{type(e).__name__}: {e}", "termination": term}
        if term == "plugin_error":
            info["plugin"] = e.plugin
        left = max(0, self.loop.n_frames - (k0 + 1))
        reward = -float(self.roi_lost_penalty_px) - self.termination_penalty * left
        return self._copy_obs(), reward, True, False, info

    def steps_left(self) -> int:
        """The steps still to come in the episode after the one just taken (the terminal
        penalty counts them)."""
        return max(0, self.loop.n_frames - self.loop.k)

    def render(self):
        """The scope image of the current frame (H, W, 3) uint8 (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gymnasium.logger.warn("ViewHoldEnv.render() with render_mode=None; pass render_mode='rgb_array'")
            return None
        if self.loop is None or self.loop.episode is None:
            return None
        frame, _ = self.loop.sense()
        if frame.rgb is None:  # the fast state mode renders on demand only
            return self.loop.sensor.renderer.render(self.loop.scene.data, index=frame.index).rgb
        return frame.rgb.copy()

    def close(self) -> None:
        """Free the renderer (and the loop); a second call does nothing."""
        if self.loop is not None:
            self.loop.close()
            self.loop = None
        self._ended = True

    # ------------------------------------------------------------------ actions

    def action_to_twist(self, action) -> np.ndarray:
        """The feedback camera twist (6,) (m/s, rad/s, camera frame) of an action at the current
        frame. ``trocar``: pan about the scope's y axis, tilt about its x axis, roll about the
        shaft (rad/s, times the pan/tilt and roll caps) and insertion (m/s, times the insertion
        cap, > 0 deeper), all about the trocar. ``twist``: (v, w) times (insertion, pan/tilt)
        caps (:class:`lapservo.env.actions.ActionMap`)."""
        return self.actions.to_twist(action, self.loop)

    def twist_to_action(self, twist, dtype=np.float32) -> np.ndarray:
        """The action (``dtype``: the space's float32; float64 keeps the twist to 1e-16) whose
        :meth:`action_to_twist` is ``twist``, scaled down (its direction kept) into [-1, 1]: the
        loop would scale a faster twist to the caps anyway. ``trocar``: the twist's
        least-squares trocar rates (exact for a feasible twist). ``residual``: the action whose
        residual, added to the controller's twist of this frame, gives ``twist``."""
        if self.residual is not None:
            base = self.residual.output(self.loop).twist
            twist = (np.asarray(twist, float) - base) / self.residual.scale
        return self.actions.to_action(twist, self.loop, dtype)

    def measurement(self):
        """The loop's :class:`lapservo.control.controllers.Measurement` of the current frame
        (what the built-in controllers see; :mod:`lapservo.env.policies`)."""
        if self.loop is None or self.loop.episode is None:
            raise ResetNeeded("ViewHoldEnv.measurement() before reset()")
        return self.loop.measurement()

    # ------------------------------------------------------------------ observations

    def _observe(self) -> dict:
        est = None
        if "estimate" in self.obs_keys:
            est = (self.loop.estimator, self.observation_space["estimate"].shape[0])
        return observe(self.loop, self.obs_keys, self.cfg.tracker.n_vertices, self.scope_state, est)

    def _copy_obs(self) -> dict:
        return {k: v.copy() for k, v in self._obs.items()}

    def view_now(self) -> dict:
        """Ground truth of the current (sensed) frame, as the loop's metrics would give it:
        ``view_error_px``, ``roi_view_error_px``, ``roi_visible_fraction`` (visible ROI
        vertices), ``roi_in_view_fraction`` (ROI vertices projecting into the image, occlusion
        ignored), ``rcm_error_mm``."""
        loop = self.loop
        frame, _ = loop.sense()
        T_cam, T_ref = loop.scene.T_world_cam(), loop.traj.T_world_cam(loop.k * loop.dt_frame)
        tf = loop.truth.frame(loop.scene.liver_surface_vertices_world(), T_cam, T_ref, frame.depth_m)
        return {
            "view_error_px": tf.view_error_px,
            "roi_view_error_px": tf.roi_view_error_px,
            "roi_visible_fraction": tf.roi_visible_fraction,
            "roi_in_view_fraction": tf.roi_in_view_fraction,
            "rcm_error_mm": tf.rcm_error_m * 1e3,
        }
