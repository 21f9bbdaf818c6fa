"""Closed-loop view controllers selectable by name (one camera frame in, a feedback twist out).

Every controller sees the same measurement (:class:`ServoMeasurement`): tracked vertex pixels with
validity, their depths, the reference projections IM0(t) of the same vertices from gamma(t) on the
rest liver, triangles over the tracked vertices and their reference areas a0(t). It returns the
*feedback* part of the camera twist; the loop adds the reference feed-forward.

- ``open_loop``: no feedback (the baseline a surgeon gets without servoing).
- ``stacked``: classic IBVS on all triangle points, one pseudo-inverse (ch. 2-3, eq. 3.44 / 4.2).
- ``averaged``: one correction per triangle, averaged (ch. 3, eq. 3.45-3.46).
- ``deformation``: per-triangle corrections weighted by ``|a - a0| / a0`` (ch. 4, eq. 4.5-4.8).
- ``thesis``: ch. 5 weighted least squares with eq. A.47 weights in px^2, a floor that keeps rigid
  drift observable, and region-of-interest multipliers (:mod:`lapservo.control.weights`).

All return a twist ``gain * dc`` where dc is the (first-order) pose correction that aligns the view
with the reference; with ``gain`` in 1/s the correction decays as exp(-gain t). Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lapservo.camera import PinholeCamera
from lapservo.control.fusion import fuse_averaged
from lapservo.control.ibvs import INTERACTION_MODES, select_interaction
from lapservo.control.weighted_ls import weighted_ls_correction_points
from lapservo.control.weights import combine_weights, deformation_ratio_weights, thesis_weights
from lapservo.features.points import point_interaction_matrices
from lapservo.geometry import triangle_areas_2d

CONTROLLERS = ("open_loop", "stacked", "averaged", "deformation", "thesis")


@dataclass(frozen=True)
class ServoConfig:
    """Controller settings.

    name: one of CONTROLLERS. gain: 1/s. interaction: current | desired | mean.
    thesis_floor_px2: floor added to the A.47 weights (px^2; about the area change of a barely
    deformed triangle). deformation_floor: floor added to the ch. 4 ratio weights (unitless).
    min_triangles: below this many usable triangles the controller falls back to no feedback
    (the thesis requires at least two visible triangles).
    min_area_px2: triangles smaller than this in the current view (or flipped) are not used.
    weight_smoothing: alpha in [0, 1) of a first-order low-pass on the triangle areas that the
    deformation weights are computed from, ``a <- alpha a_prev + (1 - alpha) a_now`` per frame
    (needs a ``state`` dict passed to :func:`servo_step`); the thesis asks for weights continuous
    in s, and area changes measured from noisy pixels are not. alpha = exp(-dt / tau): 0.9 at
    30 Hz is tau = 0.3 s. 0 = off.
    """

    name: str = "thesis"
    gain: float = 6.0
    interaction: str = "current"
    thesis_floor_px2: float = 2.0
    deformation_floor: float = 0.02
    min_triangles: int = 2
    min_area_px2: float = 2.0
    weight_smoothing: float = 0.0

    def __post_init__(self) -> None:
        if self.name not in CONTROLLERS:
            raise ValueError(f"controller {self.name!r} is not one of {CONTROLLERS}")
        if self.interaction not in INTERACTION_MODES:
            raise ValueError(f"interaction {self.interaction!r} is not one of {INTERACTION_MODES}")
        if not self.gain >= 0:
            raise ValueError(f"controller gain must be >= 0 (1/s), got {self.gain}")
        if not 0.0 <= self.weight_smoothing < 1.0:
            raise ValueError(f"weight_smoothing must be in [0, 1), got {self.weight_smoothing}")
        if self.min_triangles < 1:
            raise ValueError(f"min_triangles must be >= 1, got {self.min_triangles}")


@dataclass
class ServoMeasurement:
    """One frame of controller input (N tracked vertices, T triangles over them).

    uv_px (N,2) tracked pixels; valid (N,) bool; Z_m (N,) depths of the tracked vertices;
    uv_ref_px (N,2) reference projections from gamma(t); Z_ref_m (N,) their reference depths;
    faces (T,3) indices into the N tracked vertices, oriented with positive area in the reference
    view; area_ref_px2 (T,) reference areas a0(t); roi (T,) region-of-interest multipliers.
    """

    uv_px: np.ndarray
    valid: np.ndarray
    Z_m: np.ndarray
    uv_ref_px: np.ndarray
    Z_ref_m: np.ndarray
    faces: np.ndarray
    area_ref_px2: np.ndarray
    roi: np.ndarray | None = None


@dataclass
class ServoOutput:
    """twist (6,) feedback twist (m/s, rad/s, camera frame); case: full_column | full_row |
    averaged | open_loop | fallback; n_triangles used; weights (T,) per triangle (0 unused);
    used (T,) bool."""

    twist: np.ndarray
    case: str
    n_triangles: int
    weights: np.ndarray
    used: np.ndarray
    info: dict = field(default_factory=dict)


def _smooth(cfg: ServoConfig, state: dict | None, a_now: np.ndarray, used: np.ndarray):
    """First-order low-pass of the triangles' current areas across frames (see ServoConfig).

    The areas are smoothed, not the weights: |a - a0| of a noisy area is biased upwards, and
    averaging before the absolute value removes that bias. A triangle that was not usable in the
    last frame restarts from its current area.
    """
    if cfg.weight_smoothing <= 0.0 or state is None:
        return a_now
    prev, prev_used = state.get("area"), state.get("used")
    out = a_now.copy()
    if prev is not None and prev.shape == a_now.shape:
        keep = used & prev_used
        out[keep] = cfg.weight_smoothing * prev[keep] + (1.0 - cfg.weight_smoothing) * a_now[keep]
    state["area"], state["used"] = out, used.copy()
    return out


def usable_triangles(m: ServoMeasurement, min_area_px2: float) -> tuple[np.ndarray, np.ndarray]:
    """(used (T,) bool, current areas (T,) px^2): all 3 vertices valid, not flipped or tiny."""
    f = np.asarray(m.faces)
    valid = np.asarray(m.valid, dtype=bool)
    ok = valid[f].all(axis=1) & (np.asarray(m.area_ref_px2) > min_area_px2)
    a = triangle_areas_2d(np.where(valid[:, None], m.uv_px, m.uv_ref_px), f)
    ok &= a > min_area_px2
    ok &= (np.asarray(m.Z_m)[f] > 0).all(axis=1)
    return ok, a


def servo_step(
    cfg: ServoConfig,
    m: ServoMeasurement,
    camera: PinholeCamera,
    basis: np.ndarray | None = None,
    state: dict | None = None,
) -> ServoOutput:
    """Feedback twist for one frame (see the module docstring for the controllers).

    ``basis`` (6, k) restricts the twist to the motions the camera can make; for a scope through a
    trocar use :func:`lapservo.control.weighted_ls.rcm_twist_basis` (4 DoF: pan, tilt, roll,
    insertion). Without it the controllers command a free 6-DoF twist, as in the thesis; through a
    trocar the IK would then realize only its RCM-feasible part, which need not reduce the error.
    ``state``: a dict kept by the caller between frames (weight smoothing).
    """
    T = len(m.faces)
    zeros = np.zeros(T)
    if cfg.name == "open_loop":
        return ServoOutput(np.zeros(6), "open_loop", 0, zeros, np.zeros(T, bool))
    used, a = usable_triangles(m, cfg.min_area_px2)
    n_used = int(used.sum())
    if n_used < cfg.min_triangles:
        return ServoOutput(
            np.zeros(6), "fallback", n_used, zeros, used, {"reason": "few triangles"}
        )
    f = np.asarray(m.faces)
    xy = camera.pixel_to_normalized(m.uv_px)
    xy0 = camera.pixel_to_normalized(m.uv_ref_px)
    roi = np.ones(T) if m.roi is None else np.asarray(m.roi, dtype=float)
    if cfg.name in ("stacked", "thesis"):
        if cfg.name == "stacked":
            w = np.where(used, 1.0, 0.0)
        else:
            w_def = thesis_weights(_smooth(cfg, state, a, used), m.area_ref_px2) * used
            w = combine_weights(w_def, cfg.thesis_floor_px2, roi=roi, visible=used)
        res = weighted_ls_correction_points(
            xy, m.Z_m, xy - xy0, f, w, cfg.interaction, xy0, m.Z_ref_m, basis=basis
        )
        if res.case == "none":
            return ServoOutput(np.zeros(6), "fallback", n_used, w, used, {"reason": "rank"})
        return ServoOutput(cfg.gain * res.dc, res.case, n_used, w, used, {"rank": res.rank})
    verts = np.unique(f[used])
    # Per-vertex L only where a used triangle needs it (depths elsewhere may be invalid).
    Lv = np.zeros((len(xy), 2, 6))
    L_cur = L_des = None
    if cfg.interaction in ("current", "mean"):
        L_cur = point_interaction_matrices(xy[verts], np.asarray(m.Z_m)[verts])
    if cfg.interaction in ("desired", "mean"):
        L_des = point_interaction_matrices(xy0[verts], np.asarray(m.Z_ref_m)[verts])
    Lv[verts] = select_interaction(L_cur, L_des, cfg.interaction)
    err = np.zeros_like(xy)
    err[verts] = xy[verts] - xy0[verts]
    # averaged / deformation: one 6x6 correction per used triangle, then the weighted mean.
    fu = f[used]
    Ls = Lv[fu].reshape(-1, 6, 6)
    es = err[fu].reshape(-1, 6)
    if cfg.name == "averaged":
        wu = np.ones(n_used)
    else:
        a_s = _smooth(cfg, state, a, used)
        wu = deformation_ratio_weights(a_s[used], m.area_ref_px2[used]) + cfg.deformation_floor
        wu = wu * roi[used]
    if basis is not None:
        B = np.asarray(basis, dtype=float)
        u_i = -cfg.gain * np.einsum("pij,pj->pi", np.linalg.pinv(Ls @ B), es)
        twist = B @ ((wu @ u_i) / wu.sum()) if wu.sum() > 0 else np.zeros(6)
    else:
        twist = fuse_averaged(es, Ls, cfg.gain, wu).twist
    w = zeros.copy()
    w[used] = wu
    return ServoOutput(twist, "averaged", n_used, w, used)
