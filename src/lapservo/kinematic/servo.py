"""A generic visual-servo loop for the free camera, with a recorded trace (pure numpy).

The loop is: observe -> (twist, error) from a controller callback -> stop test -> move by
``T_world_cam @ se3_exp(twist * dt)``. Chapter experiments plug in their features and fusion
rules through the callback; the loop only integrates, records and decides when to stop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lapservo.kinematic.camera import FreeCamera

#: controller(T_world_cam, iteration) -> (twist (6,), error (k,), metrics {name: float})
Controller = Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray, dict]]


@dataclass
class ServoTrace:
    """What happened in one servo run.

    Attributes:
        poses: (K+1, 4, 4) camera poses (T_world_cam), the first one the start.
        twists: (K, 6) commanded body twists [m/s, rad/s].
        errors: list of K error vectors s - s* (feature units).
        metrics: name -> (K,) per-iteration scalars (e.g. ``err_px_mean``).
        n_iter: iterations run. stop_reason: "converged", "stalled", "max_iter", "diverged",
        "lost" (a point went behind the camera) or "infeasible".
    """

    poses: np.ndarray
    twists: np.ndarray
    errors: list[np.ndarray]
    metrics: dict[str, np.ndarray] = field(default_factory=dict)
    n_iter: int = 0
    stop_reason: str = "max_iter"

    @property
    def converged(self) -> bool:
        return self.stop_reason == "converged"

    @property
    def mean_abs_error(self) -> np.ndarray:
        """(K,) mean |s - s*| per iteration."""
        return np.array([float(np.mean(np.abs(e))) for e in self.errors])


def run_servo(
    T_world_cam0: np.ndarray,
    controller: Controller,
    *,
    dt_s: float,
    max_iter: int,
    stop_mean_abs_error: float | None = None,
    stop_mean_abs_change: float | None = None,
    diverge_factor: float = 1e3,
    f_px: float = 1500.0,
) -> ServoTrace:
    """Run a free-camera servo until a stop condition.

    Args:
        T_world_cam0: (4, 4) start pose.
        controller: callback, see :data:`Controller`.
        dt_s: integration step [s] (the twist is applied for dt_s).
        max_iter: iteration cap.
        stop_mean_abs_error: converged when mean |s - s*| falls below it.
        stop_mean_abs_change: stalled when the mean |s_k - s_{k-1}| between two iterations
            falls below it (used where a deformation makes zero error unreachable).
        diverge_factor: diverged when mean |s - s*| exceeds this many times its first value.

    Returns:
        :class:`ServoTrace`.
    """
    if max_iter < 1 or not dt_s > 0:
        raise ValueError(f"need max_iter >= 1 and dt_s > 0, got {max_iter}, {dt_s}")
    cam = FreeCamera(T_world_cam0, f_px=f_px)
    twists: list[np.ndarray] = []
    errors: list[np.ndarray] = []
    metrics: dict[str, list[float]] = {}
    reason = "max_iter"
    e0 = None
    prev = None
    k = 0
    for k in range(max_iter):
        try:
            v, e, m = controller(cam.T_world_cam, k)
        except ValueError:
            reason = "lost"
            break
        e = np.asarray(e, dtype=float).reshape(-1)
        v = np.asarray(v, dtype=float).reshape(6)
        errors.append(e)
        for name, val in m.items():
            metrics.setdefault(name, []).append(float(val))
        mae = float(np.mean(np.abs(e)))
        if e0 is None:
            e0 = max(mae, 1e-300)
        if not np.isfinite(mae) or not np.isfinite(v).all() or mae > diverge_factor * e0:
            reason = "diverged"
            twists.append(np.zeros(6))
            break
        if stop_mean_abs_error is not None and mae < stop_mean_abs_error:
            reason = "converged"
            twists.append(np.zeros(6))
            break
        if (
            stop_mean_abs_change is not None
            and prev is not None
            and prev.shape == e.shape
            and float(np.mean(np.abs(e - prev))) < stop_mean_abs_change
        ):
            reason = "stalled"
            twists.append(np.zeros(6))
            break
        prev = e
        twists.append(v)
        cam.step(v, dt_s)
    n = len(errors)
    return ServoTrace(
        poses=np.array(cam.path),
        twists=np.array(twists).reshape(-1, 6),
        errors=errors,
        metrics={name: np.array(vals) for name, vals in metrics.items()},
        n_iter=n if reason != "max_iter" else k + 1,
        stop_reason=reason,
    )
