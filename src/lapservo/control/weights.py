"""Per-triangle weights (thesis ch. 4-5, appendix A.4).

All functions are vectorized over triangles and return (T,) non-negative arrays.

Area unit: the continuous thesis weight of eq. A.47 depends on the unit of the projected areas.
lapservo uses **pixels^2** by default (``area_scale = f_px**2`` turns normalized areas into px^2):
then ``a0 / (1 + a0) ~ 1`` for any visible triangle and ``w ~ |a0 - a|``, the absolute area change
in px^2. In normalized units the same formula gives ``w ~ a0 |a0 - a|``, which favours large
triangles quadratically; both are available through ``area_scale``.

Rigid drift (docs/method.md conventions): eq. A.47 and the ch. 4 ratio are zero for undeformed triangles, so with
no deformation at all every weight is zero and camera drift is unobservable. lapservo keeps drift
observable with a **weight floor**: ``w = visible * roi * (w_deform + floor)`` (:func:`combine_weights`).
With no deformation all visible triangles get the floor and the solve is plain stacked IBVS on the
region of interest; as triangles deform, their weight rises above the floor and they dominate.
"""

from __future__ import annotations

import numpy as np


def _areas(a: np.ndarray, a0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=float).reshape(-1)
    a0 = np.asarray(a0, dtype=float).reshape(-1)
    if a.shape != a0.shape:
        raise ValueError(f"areas a {a.shape} and reference areas a0 {a0.shape} differ in shape")
    if not (np.isfinite(a).all() and np.isfinite(a0).all()):
        raise ValueError("non-finite triangle areas")
    return a, a0


def _nonneg(v, name: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a finite number >= 0, got {v!r}") from exc
    if not (np.isfinite(f) and f >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    return f


def uniform_weights(n_triangles: int) -> np.ndarray:
    """(T,) ones."""
    return np.ones(int(n_triangles))


def deformation_ratio_weights(a: np.ndarray, a0: np.ndarray, min_area: float = 1e-12) -> np.ndarray:
    """Ch. 4 weight ``|a - a0| / a0`` per triangle (unitless).

    The thesis writes ``W_i = (a - a0) / a0``, which is negative for a shrinking triangle; its
    magnitude is used so that shrinking and growing count alike. Triangles with ``a0 <= min_area``
    (degenerate or invisible in the reference) get weight 0.
    """
    a, a0 = _areas(a, a0)
    ok = np.abs(a0) > _nonneg(min_area, "min_area")
    w = np.zeros_like(a)
    w[ok] = np.abs(a[ok] - a0[ok]) / np.abs(a0[ok])
    return w


def thesis_weights(a: np.ndarray, a0: np.ndarray, area_scale: float = 1.0) -> np.ndarray:
    """Eq. A.47 continuous weight ``w = a0 |a0 - a| / (1 + a0)`` with areas in ``area_scale`` units.

    Args:
        a: (T,) current projected areas (normalized units^2 if ``area_scale`` converts them).
        a0: (T,) reference areas, seen from gamma(s) on the undeformed mesh; use 0 for triangles not
            visible from gamma(s) (their weight is then 0, as eq. 5.37 requires).
        area_scale: factor applied to both areas first (``f_px**2`` gives px^2, the default unit).
    """
    a, a0 = _areas(a, a0)
    scale = _nonneg(area_scale, "area_scale")
    a = np.abs(a) * scale
    a0 = np.abs(a0) * scale
    return a0 * np.abs(a0 - a) / (1.0 + a0)


def roi_weights(faces: np.ndarray, vertex_paint: np.ndarray) -> np.ndarray:
    """User-painted region-of-interest weights: the mean of the 3 vertex values of each triangle.

    Args:
        faces: (T, 3) vertex indices.
        vertex_paint: (N,) non-negative per-vertex values (e.g. 1 outside the target, 4 on it).
    """
    p = np.asarray(vertex_paint, dtype=float).reshape(-1)
    if (p < 0).any() or not np.isfinite(p).all():
        raise ValueError("vertex_paint must be finite and >= 0")
    f = np.asarray(faces)
    if f.size and f.max() >= p.size:
        raise ValueError(f"faces reference vertex {f.max()} but vertex_paint has {p.size} entries")
    return p[f].mean(axis=1)


def floor_weights(w: np.ndarray, floor: float) -> np.ndarray:
    """``max(w, floor)``: a lower bound so no visible triangle is ignored entirely."""
    return np.maximum(np.asarray(w, dtype=float), _nonneg(floor, "weight floor"))


def combine_weights(
    w_deform: np.ndarray,
    floor: float,
    roi: np.ndarray | None = None,
    visible: np.ndarray | None = None,
) -> np.ndarray:
    """Controller weights ``visible * roi * (w_deform + floor)`` (see the module note on drift).

    Args:
        w_deform: (T,) deformation weights (e.g. :func:`thesis_weights`).
        floor: added to every visible triangle, in the unit of ``w_deform`` (> 0 keeps rigid drift
            observable with no deformation).
        roi: (T,) region-of-interest multipliers (default 1).
        visible: (T,) bool, triangles with all three vertices validly tracked (default all).
    """
    w_deform = np.asarray(w_deform, dtype=float).reshape(-1)
    if not np.isfinite(w_deform).all():
        raise ValueError("w_deform must be finite (no NaN or inf)")
    w = w_deform + _nonneg(floor, "floor")
    if roi is not None:
        w = w * np.asarray(roi, dtype=float).reshape(-1)
    if visible is not None:
        w = np.where(np.asarray(visible, dtype=bool).reshape(-1), w, 0.0)
    return w
