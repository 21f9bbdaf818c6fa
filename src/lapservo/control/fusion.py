"""Fusing many primitives (triangles) into one camera twist (thesis ch. 3-4).

- stacked: one pseudo-inverse of all rows (eq. 3.44 / 4.2), rows optionally scaled by weights;
- averaged: one correction per primitive ``v_i = -lambda L_i^+ e_i``, then their weighted mean
  ``v = sum w_i v_i / sum w_i`` (eq. 3.45-3.46, and with deformation weights eq. 4.5-4.8).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    if not (np.isfinite(e).all() and np.isfinite(L).all()):
        raise ValueError("non-finite errors or interaction matrices")
    return e, L, w


def fuse_stacked(
    errors: np.ndarray, Ls: np.ndarray, gain: float, weights: np.ndarray | None = None
) -> FusionResult:
    """``v = -gain (W L)^+ (W e)`` with all primitives' rows stacked, W = diag(weights per row)."""
    e, L, w = _check(errors, Ls, weights)
    Lw = (L * w[:, None, None]).reshape(-1, 6)
    ew = (e * w[:, None]).reshape(-1)
    return FusionResult(-float(gain) * (np.linalg.pinv(Lw) @ ew), None, w)


def fuse_averaged(
    errors: np.ndarray, Ls: np.ndarray, gain: float, weights: np.ndarray | None = None
) -> FusionResult:
    """Weighted mean of per-primitive corrections ``v_i = -gain L_i^+ e_i`` (batched pinv).

    With all weights zero the twist is zero (nothing to follow).
    """
    e, L, w = _check(errors, Ls, weights)
    v_i = -float(gain) * np.einsum("pij,pj->pi", np.linalg.pinv(L), e)
    sw = float(w.sum())
    twist = (w @ v_i) / sw if sw > 0 else np.zeros(6)
    return FusionResult(twist, v_i, w)
