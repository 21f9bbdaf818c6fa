"""The observation space of ``ViewHold-v0`` and the observations made from the loop's frame.

Keys (docs/env.md): ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 m clipped to
[0, DEPTH_MAX_M], ``uv`` / ``uv_ref`` (N, 2) float32 px (tracked and reference pixels, padded
to ``tracker.n_vertices`` rows, clipped to +-UV_LIMIT_PX), ``valid`` / ``tracked`` (N,) int8,
the scope's state (``trocar``, ``trocar_rate``, ``plan_time``; :mod:`lapservo.env.state`) and
the estimated ROI (``estimate``; :mod:`lapservo.env.estimate_obs`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from lapservo.env.estimate_obs import estimate_space, observe_estimate, roi_size
from lapservo.env.state import STATE_KEYS, state_spaces

#: Observation keys and what they are (docs/env.md).
OBS_KEYS = ("rgb", "depth", "uv", "valid", "uv_ref", "tracked") + STATE_KEYS + ("estimate",)
DEFAULT_OBS = ("rgb", "uv", "valid", "uv_ref")
#: The keys that need a rendered image (the others allow the fast state mode).
IMAGE_KEYS = ("rgb", "depth")
#: Pixel coordinates in the observation are clipped to +- this (predictions may leave the image).
UV_LIMIT_PX = 1.0e4
#: Depth observations are clipped to [0, DEPTH_MAX_M].
DEPTH_MAX_M = 10.0


def check_keys(observations: Any) -> tuple[str, ...]:
    """The observation keys as a tuple; ValueError naming the unknown ones."""
    obs = tuple(observations)
    bad = [k for k in obs if k not in OBS_KEYS]
    if bad or not obs:
        raise ValueError(
            f"ViewHoldEnv: unknown observation key(s) {bad or obs!r}; choose from {OBS_KEYS}"
        )
    return obs


def observation_space(cfg: Any, keys: tuple[str, ...]) -> spaces.Dict:
    """The ``Dict`` space of ``keys`` for a scene (render size, ``tracker.n_vertices``)."""
    W, H, N = cfg.render.width, cfg.render.height, cfg.tracker.n_vertices
    all_spaces = {
        "rgb": spaces.Box(0, 255, (H, W, 3), np.uint8),
        "depth": spaces.Box(0.0, DEPTH_MAX_M, (H, W), np.float32),
        "uv": spaces.Box(-UV_LIMIT_PX, UV_LIMIT_PX, (N, 2), np.float32),
        "valid": spaces.MultiBinary(N),
        "uv_ref": spaces.Box(-UV_LIMIT_PX, UV_LIMIT_PX, (N, 2), np.float32),
        "tracked": spaces.MultiBinary(N),
        **state_spaces(),
    }
    if "estimate" in keys:  # sized by the mesh's ROI (the mesh is loaded for it)
        all_spaces["estimate"] = estimate_space(roi_size(cfg))
    return spaces.Dict({k: all_spaces[k] for k in keys})


def pad_uv(uv: np.ndarray, N: int) -> np.ndarray:
    """(N, 2) float32: ``uv`` (n, 2) in the first rows (NaN -> 0, clipped), zeros after."""
    out = np.zeros((N, 2), np.float32)
    uv = np.nan_to_num(np.asarray(uv, float), nan=0.0)
    out[: len(uv)] = np.clip(uv, -UV_LIMIT_PX, UV_LIMIT_PX)
    return out


def observe(loop: Any, keys: tuple[str, ...], N: int, scope: Any = None,
            estimate: tuple | None = None) -> dict:
    """The observation of the loop's current (sensed) frame: the keys asked for (``scope``: the
    :class:`lapservo.env.state.ScopeState` of the state keys; ``estimate``: (the
    :class:`lapservo.env.estimate_obs.EstimateTap`, R) of the ``estimate`` key)."""
    frame, track = loop.sense()
    n = len(loop.episode.vertex_ids)
    out: dict = {}
    if "rgb" in keys:
        out["rgb"] = np.ascontiguousarray(frame.rgb, dtype=np.uint8)
    if "depth" in keys:
        d = np.nan_to_num(frame.depth_m, nan=DEPTH_MAX_M, posinf=DEPTH_MAX_M)
        out["depth"] = np.clip(d, 0.0, DEPTH_MAX_M).astype(np.float32)
    tracked = np.zeros(N, np.int8)
    tracked[:n] = 1
    if "uv" in keys:
        out["uv"] = pad_uv(track.uv_px, N)
    if "valid" in keys:
        v = np.zeros(N, np.int8)
        v[:n] = np.asarray(track.valid, bool)
        out["valid"] = v
    if "uv_ref" in keys:
        out["uv_ref"] = pad_uv(loop.measurement(tracked_reference=True), N)
    if "tracked" in keys:
        out["tracked"] = tracked
    if scope is not None and any(k in keys for k in STATE_KEYS):
        out.update(scope.observe(loop, keys))
    if "estimate" in keys:
        out["estimate"] = observe_estimate(loop, *estimate)
    return out
