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

Spaces, units, reward, termination and options: docs/env.md.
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
from gymnasium import spaces

from lapservo.config import SceneConfig, config_from_dict, load_config, with_overrides

#: Observation keys and what they are (docs/env.md).
OBS_KEYS = ("rgb", "depth", "uv", "valid", "uv_ref", "tracked")
DEFAULT_OBS = ("rgb", "uv", "valid", "uv_ref")
ACTION_MODES = ("trocar", "twist")
#: Pixel coordinates in the observation are clipped to +- this (predictions may leave the image).
UV_LIMIT_PX = 1.0e4
#: Depth observations are clipped to [0, DEPTH_MAX_M].
DEPTH_MAX_M = 10.0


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
            caps) or ``"twist"`` (6-DoF camera twist in [-1, 1], realised by the IK as far as
            the trocar allows).
        reward_fn: ``f(view, rec, env) -> float`` replacing :func:`default_reward` (``view``:
            the new frame's ground truth, ``rec``: the applied frame's FrameRecord).
        seconds: episode length (s; None: the scene's ``run.seconds``): truncation.
        max_rcm_error_mm: terminate when the shaft leaves the trocar by more (1 mm).
        min_roi_in_view: terminate when a smaller fraction of the ROI vertices projects into
            the image (the ROI leaves the view).
        roi_lost_penalty_px: the reward's error when the ROI error is undefined (None: the
            image diagonal).
        render_mode: None or ``"rgb_array"`` (``render()`` returns the scope image).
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
    ) -> None:
        super().__init__()
        self.cfg = self._load(scene, config, overrides, seconds)
        obs = tuple(observations)
        bad = [k for k in obs if k not in OBS_KEYS]
        if bad or not obs:
            raise ValueError(
                f"ViewHoldEnv: unknown observation key(s) {bad or obs!r}; choose from {OBS_KEYS}"
            )
        if action_mode not in ACTION_MODES:
            raise ValueError(
                f"ViewHoldEnv: action_mode = {action_mode!r}; choose one of {ACTION_MODES}"
            )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"ViewHoldEnv: render_mode = {render_mode!r}; allowed: None, 'rgb_array'")
        if reward_fn is not None and not callable(reward_fn):
            raise TypeError(f"ViewHoldEnv: reward_fn must be callable, got {reward_fn!r}")
        self.obs_keys, self.action_mode, self.render_mode = obs, action_mode, render_mode
        self.tracker_spec = tracker
        self.reward_fn = reward_fn or default_reward
        self.max_rcm_error_mm = float(max_rcm_error_mm)
        self.min_roi_in_view = float(min_roi_in_view)
        W, H = self.cfg.render.width, self.cfg.render.height
        self.roi_lost_penalty_px = (
            float(math.hypot(W, H)) if roi_lost_penalty_px is None else float(roi_lost_penalty_px)
        )
        self.metadata = {**self.metadata, "render_fps": self.cfg.render.fps_hz}
        self.observation_space = self._observation_space()
        n = 4 if action_mode == "trocar" else 6
        self.action_space = spaces.Box(-1.0, 1.0, (n,), np.float32)
        caps = self.cfg.ik.speed_caps
        pt, roll, ins = caps.as_si()
        #: action -> rates: (pan, tilt rad/s, roll rad/s, insertion m/s) or (v m/s, w rad/s)
        self.action_scale = (
            np.array([pt, pt, roll, ins]) if n == 4 else np.array([ins] * 3 + [pt] * 3)
        )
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
        from lapservo.resources import scene_path

        return load_config(scene_path(scene), sets)

    def _observation_space(self) -> spaces.Dict:
        W, H, N = self.cfg.render.width, self.cfg.render.height, self.cfg.tracker.n_vertices
        all_spaces = {
            "rgb": spaces.Box(0, 255, (H, W, 3), np.uint8),
            "depth": spaces.Box(0.0, DEPTH_MAX_M, (H, W), np.float32),
            "uv": spaces.Box(-UV_LIMIT_PX, UV_LIMIT_PX, (N, 2), np.float32),
            "valid": spaces.MultiBinary(N),
            "uv_ref": spaces.Box(-UV_LIMIT_PX, UV_LIMIT_PX, (N, 2), np.float32),
            "tracked": spaces.MultiBinary(N),
        }
        return spaces.Dict({k: all_spaces[k] for k in self.obs_keys})

    def _build(self) -> None:
        from lapservo.loop import ClosedLoop

        cfg = dataclasses.replace(self.cfg, recording=dataclasses.replace(self.cfg.recording, enabled=False))
        self.loop = ClosedLoop(cfg, tracker=self.tracker_spec)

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
            raise RuntimeError("ViewHoldEnv.step() before reset() or after the episode ended")
        twist = self.action_to_twist(action)
        loop = self.loop
        try:
            rec = loop.step(action_twist=twist)
            loop.sense()  # frame k + 1: the new observation
        except (FloatingPointError, RuntimeError) as e:  # the simulation or the IK failed
            self._ended = True
            info = {"failure": f"{type(e).__name__}: {e}", "termination": "simulation_failure"}
            return self._copy_obs(), -float(self.roi_lost_penalty_px), True, False, info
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
        info = {k: float(v) for k, v in rec.metrics.items()}
        info.update({f"next_{k}": float(v) for k, v in view.items()})
        info["frame"] = int(rec.index)
        if term is not None:
            info["termination"] = term
        return self._copy_obs(), reward, term is not None, truncated, info

    def render(self):
        """The scope image of the current frame (H, W, 3) uint8 (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gymnasium.logger.warn("ViewHoldEnv.render() with render_mode=None; pass render_mode='rgb_array'")
            return None
        if self.loop is None or self.loop.episode is None:
            return None
        frame, _ = self.loop.sense()
        return frame.rgb.copy()

    def close(self) -> None:
        """Free the renderer (and the loop); a second call does nothing."""
        if self.loop is not None:
            self.loop.close()
            self.loop = None
        self._ended = True

    # ------------------------------------------------------------------ actions

    def _check_action(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"ViewHoldEnv: action of shape {a.shape}; expected {self.action_space.shape} "
                f"({'pan, tilt, roll, insertion' if self.action_mode == 'trocar' else 'vx, vy, vz, wx, wy, wz'}"
                " in [-1, 1])"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"ViewHoldEnv: the action must be finite, got {a!r}")
        return np.clip(a, -1.0, 1.0)

    def _trocar_axes(self, meas) -> tuple[np.ndarray, np.ndarray]:
        """(B (6, 4) trocar twist basis, S (3, 3) scope axes x, y, z as columns, camera frame)."""
        from lapservo.trocar import rcm_twist_basis

        loop = self.loop
        B = meas.basis
        if B is None:
            T = loop.scene.T_world_cam()
            B = rcm_twist_basis(T, loop.trocar_world, T[:3, :3] @ loop.R_scope_cv.T[:, 2])
        return B, np.asarray(loop.R_scope_cv, float).T

    def action_to_twist(self, action) -> np.ndarray:
        """The feedback camera twist (6,) (m/s, rad/s, camera frame) of an action at the current
        frame. ``trocar``: pan about the scope's y axis, tilt about its x axis, roll about the
        shaft (rad/s, times the pan/tilt and roll caps) and insertion (m/s, times the insertion
        cap, > 0 deeper), all about the trocar. ``twist``: (v, w) times (insertion, pan/tilt)
        caps."""
        a = self._check_action(action)
        u = a * self.action_scale
        if self.action_mode == "twist":
            return u
        B, S = self._trocar_axes(self.loop.measurement())
        w = S[:, 1] * u[0] + S[:, 0] * u[1] + S[:, 2] * u[2]
        return B @ np.concatenate([w, [u[3]]])

    def twist_to_action(self, twist, dtype=np.float32) -> np.ndarray:
        """The action (``dtype``: the space's float32; float64 keeps the twist to 1e-16) whose :meth:`action_to_twist` is ``twist``, scaled down (its
        direction kept) into [-1, 1]: the loop would scale a faster twist to the caps anyway.
        ``trocar``: the twist's least-squares trocar rates (exact for a feasible twist)."""
        v = np.asarray(twist, dtype=float)
        if self.action_mode == "twist":
            a = v / self.action_scale
        else:
            B, S = self._trocar_axes(self.loop.measurement())
            u = np.linalg.lstsq(B, v, rcond=None)[0]
            w = u[:3]
            a = np.array([w @ S[:, 1], w @ S[:, 0], w @ S[:, 2], u[3]]) / self.action_scale
        a = a / max(1.0, float(np.abs(a).max()))
        return a.astype(dtype)

    def measurement(self):
        """The loop's :class:`lapservo.control.controllers.Measurement` of the current frame
        (what the built-in controllers see; :mod:`lapservo.env.policies`)."""
        if self.loop is None or self.loop.episode is None:
            raise RuntimeError("ViewHoldEnv.measurement() before reset()")
        return self.loop.measurement()

    # ------------------------------------------------------------------ observations

    def _observe(self) -> dict:
        loop = self.loop
        frame, track = loop.sense()
        N = self.cfg.tracker.n_vertices
        n = len(loop.episode.vertex_ids)
        out: dict = {}
        if "rgb" in self.obs_keys:
            out["rgb"] = np.ascontiguousarray(frame.rgb, dtype=np.uint8)
        if "depth" in self.obs_keys:
            d = np.nan_to_num(frame.depth_m, nan=DEPTH_MAX_M, posinf=DEPTH_MAX_M)
            out["depth"] = np.clip(d, 0.0, DEPTH_MAX_M).astype(np.float32)
        tracked = np.zeros(N, np.int8)
        tracked[:n] = 1
        if "uv" in self.obs_keys:
            out["uv"] = self._pad_uv(track.uv_px, N)
        if "valid" in self.obs_keys:
            v = np.zeros(N, np.int8)
            v[:n] = np.asarray(track.valid, bool)
            out["valid"] = v
        if "uv_ref" in self.obs_keys:
            out["uv_ref"] = self._pad_uv(loop.measurement().uv_ref_px, N)
        if "tracked" in self.obs_keys:
            out["tracked"] = tracked
        return out

    @staticmethod
    def _pad_uv(uv: np.ndarray, N: int) -> np.ndarray:
        out = np.zeros((N, 2), np.float32)
        uv = np.nan_to_num(np.asarray(uv, float), nan=0.0)
        out[: len(uv)] = np.clip(uv, -UV_LIMIT_PX, UV_LIMIT_PX)
        return out

    def _copy_obs(self) -> dict:
        return {k: v.copy() for k, v in self._obs.items()}

    def view_now(self) -> dict:
        """Ground truth of the current (sensed) frame, as the loop's metrics would give it:
        ``view_error_px``, ``roi_view_error_px``, ``roi_visible_fraction`` (visible ROI
        vertices), ``roi_in_view_fraction`` (ROI vertices projecting into the image, occlusion
        ignored), ``rcm_error_mm``."""
        from lapservo.loop.frame_metrics import view_metrics
        from lapservo.scene.ground_truth import project_vertices
        from lapservo.scene.liver import vertex_normals
        from lapservo.tracking.oracle import surface_points
        from lapservo.trocar import rcm_error_m

        loop = self.loop
        frame, _ = loop.sense()
        sc, cam, off = loop.scene, loop.camera, loop.scene.liver_surface_offset_m
        T_cam, T_ref = sc.T_world_cam(), loop.traj.T_world_cam(loop.k * loop.dt_frame)
        V_now = sc.liver_surface_vertices_world()
        N_now = vertex_normals(V_now, sc.liver.faces)
        P = surface_points(V_now, N_now, off)
        uv_gt, vis_gt = project_vertices(
            P, T_cam, cam, depth_m=frame.depth_m, surface_offset_m=off, normals_world=N_now
        )
        uv_r, vis_r = project_vertices(loop.V_rest, T_ref, cam, normals_world=loop.N_rest)
        view = view_metrics(uv_gt, vis_gt, uv_r, vis_r, loop.roi_mask_all)
        roi = loop.roi_mask_all
        in_img = np.isfinite(uv_gt[roi]).all(axis=1) & cam.in_image(np.nan_to_num(uv_gt[roi], nan=-1.0))
        return {
            "view_error_px": view["view_error_px"],
            "roi_view_error_px": view["roi_view_error_px"],
            "roi_visible_fraction": float(np.mean(vis_gt[roi])),
            "roi_in_view_fraction": float(np.mean(in_img)),
            "rcm_error_mm": rcm_error_m(T_cam, loop.R_scope_cv, loop.trocar_world) * 1e3,
        }
