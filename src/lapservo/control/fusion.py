"""Fusing many primitives (triangles) into one camera twist (thesis ch. 3-4).

- stacked: one pseudo-inverse of all rows (eq. 3.44 / 4.2), rows optionally scaled by weights;
- averaged: one correction per primitive ``v_i = -lambda L_i^+ e_i``, then their weighted mean
  ``v = sum w_i v_i / sum w_i`` (eq. 3.45-3.46, and with deformation weights eq. 4.5-4.8).

Both use the ViSP pseudo-inverse of :func:`lapservo.control.ibvs.pinv` (singular values
``<= RANK_RTOL * s_max`` dropped, per matrix).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lapservo.control.ibvs import RANK_RTOL, check_gain, pinv


@dataclass(frozen=True)
class FusionResult:
    """twist: (6,) camera twist; twists: (P, 6) per-primitive corrections (averaged only) or None;
    weights: (P,) weights used."""

    twist: np.ndarray
    twists: np.ndarray | None
    weights: np.ndarray


def _check(errors: np.ndarray, Ls: np.ndarray, weights: np.ndarray | None):
    e = np.asarray(errors, dtype=float)
    L = np.asarray(Ls, dtype=float)
    if e.ndim != 2 or L.ndim != 3 or L.shape[:2] != e.shape or L.shape[2] != 6:
        raise ValueError(f"need errors (P, k) and Ls (P, k, 6); got {e.shape} and {L.shape}")
    if weights is None:
        w = np.ones(e.shape[0])
    else:
        w = np.asarray(weights, dtype=float).reshape(-1)
        if w.shape != (e.shape[0],):
            raise ValueError(f"weights must have shape ({e.shape[0]},), got {w.shape}")
        if (w < 0).any() or not np.isfinite(w).all():
            raise ValueError("weights must be finite and >= 0")
    if not np.isfinite(e).all():
        raise ValueError("errors must be finite (no NaN or inf)")
    if not np.isfinite(L).all():
        raise ValueError("Ls (interaction matrices) must be finite (no NaN or inf)")
    return e, L, w


def fuse_stacked(
    errors: np.ndarray,
    Ls: np.ndarray,
    gain: float,
    weights: np.ndarray | None = None,
    rtol: float = RANK_RTOL,
) -> FusionResult:
    """``v = -gain (W L)^+ (W e)`` with all primitives' rows stacked, W = diag(weights per row)."""
    e, L, w = _check(errors, Ls, weights)
    g = check_gain(gain)
    Lw = (L * w[:, None, None]).reshape(-1, 6)
    ew = (e * w[:, None]).reshape(-1)
    return FusionResult(-g * (pinv(Lw, rtol) @ ew), None, w)


def fuse_averaged(
    errors: np.ndarray,
    Ls: np.ndarray,
    gain: float,
    weights: np.ndarray | None = None,
    rtol: float = RANK_RTOL,
) -> FusionResult:
    """Weighted mean of per-primitive corrections ``v_i = -gain L_i^+ e_i`` (batched pinv, each
    L_i with its own ViSP threshold).

    With all weights zero the twist is zero (nothing to follow).
    """
    e, L, w = _check(errors, Ls, weights)
    g = check_gain(gain)
    v_i = -g * np.einsum("pij,pj->pi", pinv(L, rtol), e)
    sw = float(w.sum())
    twist = (w @ v_i) / sw if sw > 0 else np.zeros(6)
    return FusionResult(twist, v_i, w)
