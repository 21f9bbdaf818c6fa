"""The Dict observation of ``ViewHold-v0`` flattened into one float32 vector for an MLP.

Only state keys are used (images are for a CNN policy, not built here). Pixel keys (``uv``,
``uv_ref``: shape (N, 2), px) are normalized to the image, ``(u - W/2) / (W/2)`` and
``(v - H/2) / (H/2)``, and clipped to +-``PIXEL_CLIP``; every other key (``valid``,
``tracked``, and the scope keys ``trocar``, ``trocar_rate``, ``plan_time``, which the env
gives normalized) is raveled as it is. The vector is the
keys in the order of the observation space, each raveled in C order.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

from lapservo.errors import ConfigError

#: Keys that hold an image: refused by the flattening.
IMAGE_KEYS = ("rgb", "depth")
#: Keys that hold pixel coordinates (N, 2) in px: normalized to the image.
PIXEL_KEYS = ("uv", "uv_ref")
#: Normalized pixel coordinates are clipped to +- this (tracker predictions may leave the image).
PIXEL_CLIP = 5.0
#: The default observation keys for learning (state only: the env's fast state mode with the
#: ``truth`` tracker renders nothing).
STATE_KEYS = ("uv", "valid", "uv_ref", "tracked", "trocar", "trocar_rate", "plan_time")


class FlattenState(gymnasium.ObservationWrapper):
    """``Dict`` of state keys -> ``Box(low, high, (D,), float32)`` (see the module docstring)."""

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict):
            raise ConfigError(f"FlattenState: the observation space is {space}, not a Dict")
        images = [k for k in space.spaces if k in IMAGE_KEYS]
        if images:
            raise ConfigError(f"observation keys {images}: images cannot be flattened for the "
                              f"MLP policy; use state keys, e.g. {','.join(STATE_KEYS)}")
        cfg = env.unwrapped.cfg
        self.half_wh = np.array([cfg.render.width, cfg.render.height], np.float64) / 2.0
        self.keys = tuple(space.spaces)
        lows, highs = [], []
        for k in self.keys:
            s = space.spaces[k]
            n = int(np.prod(s.shape))
            if k in PIXEL_KEYS:
                lo, hi = np.full(n, -PIXEL_CLIP), np.full(n, PIXEL_CLIP)
            elif isinstance(s, spaces.MultiBinary):
                lo, hi = np.zeros(n), np.ones(n)
            else:
                lo, hi = np.broadcast_to(s.low, s.shape).ravel(), np.broadcast_to(s.high, s.shape).ravel()
            lows.append(lo)
            highs.append(hi)
        self.observation_space = spaces.Box(np.concatenate(lows).astype(np.float32),
                                            np.concatenate(highs).astype(np.float32),
                                            dtype=np.float32)

    def observation(self, observation: dict) -> np.ndarray:
        parts = []
        for k in self.keys:
            x = np.asarray(observation[k], np.float64)
            if k in PIXEL_KEYS:
                x = np.clip((x - self.half_wh) / self.half_wh, -PIXEL_CLIP, PIXEL_CLIP)
            parts.append(x.ravel())
        return np.concatenate(parts).astype(np.float32)
