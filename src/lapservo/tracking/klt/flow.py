"""Frame-to-frame pyramidal LK of the KLT tracker (stage 1 of :meth:`KLTTracker.update`)."""

from __future__ import annotations

import cv2
import numpy as np

from lapservo.tracking.klt.config import KLTConfig
from lapservo.tracking.klt.image import roi_around


def lk_previous(
    prev_gray: np.ndarray,
    gray: np.ndarray,
    uv: np.ndarray,
    vel: np.ndarray,
    valid: np.ndarray,
    cfg: KLTConfig,
    criteria: tuple,
) -> tuple[np.ndarray, np.ndarray]:
    """Pyramidal LK ``prev_gray`` -> ``gray`` (H, W uint8) of the ``valid`` (N,) vertices at
    ``uv`` (N, 2) px, from a constant-velocity start (``uv + vel``: last frame's image motion,
    repeated). Returns positions (N, 2) (NaN where not tracked) and ok (N,)."""
    n = valid.size
    p = np.full((n, 2), np.nan)
    ok = np.zeros(n, bool)
    iv = np.flatnonzero(valid)
    if iv.size == 0:
        return p, ok
    p0 = uv[iv]
    p_init = p0 + vel[iv]
    # Only the window the tracks can reach: the pyramids are built over what LK is given.
    # The margin covers the LK basin (window at the top level) and the pyramid filters.
    scale = 2**cfg.max_level
    h, w = gray.shape
    u0, v0, u1, v1 = roi_around(
        np.concatenate([p0, p_init]), (cfg.ff_win_px + 4) * scale, w, h, align=scale
    )
    o = np.array([u0, v0], np.float32)
    p1, st, _ = cv2.calcOpticalFlowPyrLK(
        prev_gray[v0:v1, u0:u1],
        gray[v0:v1, u0:u1],
        (p0 - o).astype(np.float32).reshape(-1, 1, 2),
        (p_init - o).astype(np.float32).reshape(-1, 1, 2),
        winSize=(cfg.ff_win_px, cfg.ff_win_px),
        maxLevel=cfg.max_level,
        criteria=criteria,
        flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
    )
    p1 = p1.reshape(-1, 2).astype(float) + o
    good = (st.ravel() == 1) & np.isfinite(p1).all(axis=1)
    p[iv[good]] = p1[good]
    ok[iv[good]] = True
    return p, ok
