"""Classic image-based visual servoing (thesis ch. 2): ``v = -lambda L^+ (s - s*)``.

The pseudo-inverse and rank rule of all of :mod:`lapservo.control` is ViSP's
(``vpMatrix::pseudoInverse``, svThreshold 1e-6): a singular value ``s_k`` of L counts, and is
inverted, only when ``s_k > RANK_RTOL * s_max``; the others are dropped (set to zero in L^+) and
do not count towards the rank. numpy's default cutoff (``max(M, N) * eps * s_max``) keeps
directions a million times weaker than the best one and turns a tiny error into a huge twist
(docs/method.md, "Hardened math").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Relative singular-value tolerance of every pseudo-inverse and rank test in lapservo.control
#: (ViSP's svThreshold): singular values <= RANK_RTOL * s_max are dropped.
RANK_RTOL = 1e-6

#: Names of the interaction-matrix choices (ViSP: CURRENT, DESIRED, MEAN).
INTERACTION_MODES = ("current", "desired", "mean")


def check_gain(gain, name: str = "gain") -> float:
    """A finite, non-negative control gain as a float; ValueError naming ``name`` otherwise."""
    try:
        g = float(gain)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a finite number >= 0, got {gain!r}") from exc
    if not (np.isfinite(g) and g >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {gain!r}")
    return g


def _check_rtol(rtol: float) -> float:
    r = float(rtol)
    if not (np.isfinite(r) and 0.0 <= r < 1.0):
        raise ValueError(f"rtol must be in [0, 1), got {rtol!r}")
    return r


def pinv(L: np.ndarray, rtol: float = RANK_RTOL) -> np.ndarray:
    """Pseudo-inverse with ViSP's relative threshold: singular values ``<= rtol * s_max`` dropped.

    Args:
        L: (k, n) matrix or a stack (..., k, n) (each matrix gets its own s_max).
        rtol: relative tolerance (default :data:`RANK_RTOL`, ViSP's 1e-6).

    Returns:
        (n, k) pseudo-inverse (or (..., n, k)); an all-zero matrix gives zeros.
    """
    return np.linalg.pinv(np.asarray(L, dtype=float), rtol=_check_rtol(rtol))


def rank_of_singular_values(s: np.ndarray, rtol: float = RANK_RTOL) -> int:
    """Rank from singular values (any order): the number of ``s_k > rtol * max(s)``; 0 if all 0."""
    s = np.asarray(s, dtype=float).reshape(-1)
    smax = float(s.max()) if s.size else 0.0
    return int(np.sum(s > rtol * smax)) if smax > 0 else 0


def matrix_rank(L: np.ndarray, rtol: float = RANK_RTOL) -> int:
    """Rank of a (k, n) matrix with the rule of :func:`pinv` (the same singular values count)."""
    return rank_of_singular_values(
        np.linalg.svd(np.asarray(L, dtype=float), compute_uv=False), _check_rtol(rtol)
    )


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


def _check_ibvs(error, L, gain):
    e = np.asarray(error, dtype=float).reshape(-1)
    L = np.asarray(L, dtype=float)
    if L.shape != (e.size, 6):
        raise ValueError(f"L must have shape ({e.size}, 6) to match the error, got {L.shape}")
    if not np.isfinite(e).all():
        raise ValueError("error must be finite (no NaN or inf)")
    if not np.isfinite(L).all():
        raise ValueError("L (interaction matrix) must be finite (no NaN or inf)")
    return e, L, check_gain(gain)


def ibvs_twist(
    error: np.ndarray, L: np.ndarray, gain: float, rtol: float = RANK_RTOL
) -> np.ndarray:
    """Camera twist (6,) = ``-gain * L^+ @ error`` with the ViSP pseudo-inverse (:func:`pinv`).

    Args:
        error: (k,) feature error s - s*, finite.
        L: (k, 6) interaction matrix, finite.
        gain: lambda >= 0 (1/s for a velocity, unitless for a per-iteration step).
        rtol: singular values ``<= rtol * s_max`` of L are dropped (default :data:`RANK_RTOL`).
    """
    e, L, g = _check_ibvs(error, L, gain)
    return -g * (pinv(L, rtol) @ e)


@dataclass(frozen=True)
class IBVSResult:
    """twist (6,); error_norm ||e||; rank of L (singular values > RANK_RTOL * s_max, the ones the
    pseudo-inverse inverts); cond: s_max over the smallest of those (inf if rank 0)."""

    twist: np.ndarray
    error_norm: float
    rank: int
    cond: float


def ibvs_step(error: np.ndarray, L: np.ndarray, gain: float, rtol: float = RANK_RTOL) -> IBVSResult:
    """:func:`ibvs_twist` with diagnostics (error norm, rank and conditioning of L), one rule."""
    e, L, g = _check_ibvs(error, L, gain)
    twist = -g * (pinv(L, rtol) @ e)
    s = np.linalg.svd(L, compute_uv=False)
    rank = rank_of_singular_values(s, rtol)
    cond = float(s[0] / s[rank - 1]) if rank else float("inf")
    return IBVSResult(twist, float(np.linalg.norm(e)), rank, cond)
