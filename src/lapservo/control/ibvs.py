"""Classic image-based visual servoing (thesis ch. 2): ``v = -lambda L^+ (s - s*)``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Names of the interaction-matrix choices (ViSP: CURRENT, DESIRED, MEAN).
INTERACTION_MODES = ("current", "desired", "mean")


def select_interaction(
    L_current: np.ndarray | None, L_desired: np.ndarray | None, mode: str
) -> np.ndarray:
    """The interaction matrix used by the control law.

    Args:
        L_current: L(s, Z) at the current state (k, 6) (or a stack (..., k, 6)).
        L_desired: L(s*, Z*) at the desired state, same shape.
        mode: ``"current"``, ``"desired"`` or ``"mean"`` (the mean of the two matrices, as ViSP).
    """
    if mode not in INTERACTION_MODES:
        raise ValueError(f"interaction mode {mode!r} is not one of {INTERACTION_MODES}")
    if mode == "current":
        if L_current is None:
            raise ValueError("mode 'current' needs L_current")
        return np.asarray(L_current, dtype=float)
    if mode == "desired":
        if L_desired is None:
            raise ValueError("mode 'desired' needs L_desired")
        return np.asarray(L_desired, dtype=float)
    if L_current is None or L_desired is None:
        raise ValueError("mode 'mean' needs both L_current and L_desired")
    return 0.5 * (np.asarray(L_current, dtype=float) + np.asarray(L_desired, dtype=float))


def ibvs_twist(error: np.ndarray, L: np.ndarray, gain: float) -> np.ndarray:
    """Camera twist (6,) = ``-gain * pinv(L) @ error``.

    Args:
        error: (k,) feature error s - s*.
        L: (k, 6) interaction matrix.
        gain: lambda (1/s for a velocity, unitless for a per-iteration step).
    """
    e = np.asarray(error, dtype=float).reshape(-1)
    L = np.asarray(L, dtype=float)
    if L.shape != (e.size, 6):
        raise ValueError(f"L must have shape ({e.size}, 6) to match the error, got {L.shape}")
    if not (np.isfinite(e).all() and np.isfinite(L).all()):
        raise ValueError("non-finite error or interaction matrix")
    return -float(gain) * (np.linalg.pinv(L) @ e)


@dataclass(frozen=True)
class IBVSResult:
    """twist (6,); error_norm ||e||; rank of L (relative tolerance 1e-9); cond: condition number
    of L over its non-zero singular values (inf if rank 0)."""

    twist: np.ndarray
    error_norm: float
    rank: int
    cond: float


def ibvs_step(error: np.ndarray, L: np.ndarray, gain: float) -> IBVSResult:
    """:func:`ibvs_twist` with diagnostics (error norm, rank and conditioning of L)."""
    twist = ibvs_twist(error, L, gain)
    s = np.linalg.svd(np.asarray(L, dtype=float), compute_uv=False)
    rank = int(np.sum(s > 1e-9 * s[0])) if s.size and s[0] > 0 else 0
    cond = float(s[0] / s[rank - 1]) if rank else float("inf")
    return IBVSResult(twist, float(np.linalg.norm(error)), rank, cond)
