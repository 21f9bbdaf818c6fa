"""The controller protocol and the five built-in view controllers (pure numpy).

A controller turns one frame's :class:`Measurement` into a feedback camera twist; the loop adds
the reference feed-forward, caps the scope speeds and hands the sum to the IK. The protocol is
one small interface, in the spirit of ViSP's ``vpServo`` (interaction matrix at the current,
desired or mean state; a gain; the allowed DoF as a twist basis)::

    class Controller(Protocol):
        name: str
        def reset(self) -> None: ...                         # a new episode starts
        def compute(self, m: Measurement) -> ControlOutput | np.ndarray: ...

``compute`` may return a bare (6,) twist (m/s, rad/s, camera frame); the loop wraps it. Built-in
controllers are registered by name in :data:`CONTROLLERS`; a user's controller is passed as an
object, a class, or ``"package.module:ClassName"`` (built with ``from_config(cfg)`` if the class
has it, else with no arguments).

- ``open_loop``: no feedback (what a surgeon gets without servoing).
- ``stacked``: classic IBVS on all triangle points, one pseudo-inverse (ch. 2-3, eq. 3.44 / 4.2).
- ``averaged``: one correction per triangle, averaged (ch. 3, eq. 3.45-3.46).
- ``deformation``: per-triangle corrections weighted by ``|a - a0| / a0`` (ch. 4, eq. 4.5-4.8).
- ``thesis``: ch. 5 weighted least squares with eq. A.47 weights in px^2, a floor that keeps rigid
  drift observable, and region-of-interest multipliers (:mod:`lapservo.control.weights`).

All return ``gain * dc`` where dc is the first-order pose correction that aligns the view with
the reference; with ``gain`` in 1/s the correction decays as exp(-gain t).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from lapservo.camera import PinholeCamera
from lapservo.control.config import ControllerConfig
from lapservo.control.fusion import fuse_averaged
from lapservo.control.ibvs import pinv, select_interaction
from lapservo.control.weighted_ls import weighted_ls_correction_points
from lapservo.control.weights import combine_weights, deformation_ratio_weights, thesis_weights
from lapservo.features.points import point_interaction_matrices
from lapservo.geometry import triangle_areas_2d
from lapservo.plugins import Registry, check_kind


@dataclass(frozen=True)
class Measurement:
    """One frame of controller input (N tracked vertices, T triangles over them).

    uv_px (N, 2) tracked pixels (the track the controller sees, after any latency); valid (N,)
    bool; Z_m (N,) depths of the tracked vertices; uv_ref_px (N, 2) reference projections
    IM0(t) from gamma(t) of the rest liver; Z_ref_m (N,) their reference depths; faces (T, 3)
    indices into the N vertices, positive area in the reference view; area_ref_px2 (T,)
    reference areas a0(t); roi (T,) region-of-interest multipliers (None = all 1).
    camera: the pinhole model (pixels <-> normalized coordinates). basis (6, k): the twists the
    camera may make (the trocar's 4 feasible DoF, :func:`lapservo.trocar.rcm_twist_basis`;
    columns pan/tilt/roll rotations and insertion), None = all 6. t_s: time of the frame (s);
    dt_s: the control period (s).
    """

    uv_px: np.ndarray
    valid: np.ndarray
    Z_m: np.ndarray
    uv_ref_px: np.ndarray
    Z_ref_m: np.ndarray
    faces: np.ndarray
    area_ref_px2: np.ndarray
    roi: np.ndarray | None = None
    camera: PinholeCamera | None = None
    basis: np.ndarray | None = None
    t_s: float = 0.0
    dt_s: float = 0.0


@dataclass(frozen=True)
class ControlOutput:
    """twist (6,) feedback twist (m/s, rad/s, camera frame); case: full_column | full_row |
    averaged | open_loop | fallback | custom; n_triangles used; weights (T,) per triangle
    (0 = unused); used (T,) bool; info: extra diagnostics (e.g. ``reason`` of a fallback)."""

    twist: np.ndarray
    case: str
    n_triangles: int
    weights: np.ndarray
    used: np.ndarray
    info: dict = field(default_factory=dict)

    @classmethod
    def from_twist(cls, twist: Any, n_faces: int, case: str = "custom") -> ControlOutput:
        """Wrap a bare (6,) twist from a user's controller."""
        v = np.asarray(twist, dtype=float).reshape(-1)
        if v.shape != (6,) or not np.isfinite(v).all():
            raise ValueError(
                f"a controller must return a finite (6,) twist or a ControlOutput, got {twist!r}"
            )
        return cls(v, case, 0, np.zeros(n_faces), np.zeros(n_faces, bool))


@runtime_checkable
class Controller(Protocol):
    """What the closed loop needs of a controller (see the module docstring)."""

    name: str

    def reset(self) -> None: ...

    def compute(self, m: Measurement) -> ControlOutput | np.ndarray: ...


#: Built-in controllers by name; ``CONTROLLERS.build(spec, cfg)`` makes one.
CONTROLLERS = Registry("controller")


def make_controller(spec: Any = None, cfg: ControllerConfig | None = None) -> Controller:
    """A controller from a registered name, an import path, a class, or an object (returned as
    is). ``spec`` None: ``cfg.name``."""
    cfg = cfg or ControllerConfig()
    spec = cfg.name if spec is None else spec
    return check_kind(CONTROLLERS.build(spec, cfg), "controller", ("reset", "compute"), spec)


def usable_triangles(m: Measurement, min_area_px2: float) -> tuple[np.ndarray, np.ndarray]:
    """(used (T,) bool, current areas (T,) px^2): all 3 vertices valid, not flipped or tiny."""
    f = np.asarray(m.faces)
    valid = np.asarray(m.valid, dtype=bool)
    ok = valid[f].all(axis=1) & (np.asarray(m.area_ref_px2) > min_area_px2)
    a = triangle_areas_2d(np.where(valid[:, None], m.uv_px, m.uv_ref_px), f)
    ok &= a > min_area_px2
    ok &= (np.asarray(m.Z_m)[f] > 0).all(axis=1)
    return ok, a


class BuiltinController:
    """Shared plumbing of the built-ins: the config, the area low-pass state, the usable set."""

    name = ""

    def __init__(self, cfg: ControllerConfig | None = None) -> None:
        self.cfg = cfg or ControllerConfig(name=self.name)
        self._area: np.ndarray | None = None
        self._area_used: np.ndarray | None = None

    @classmethod
    def from_config(cls, cfg: ControllerConfig, **context: Any) -> BuiltinController:
        return cls(cfg)

    def reset(self) -> None:
        self._area = self._area_used = None

    def compute(self, m: Measurement) -> ControlOutput:
        T = len(m.faces)
        used, a = usable_triangles(m, self.cfg.min_area_px2)
        n_used = int(used.sum())
        if n_used < self.cfg.min_triangles:
            return ControlOutput(
                np.zeros(6), "fallback", n_used, np.zeros(T), used, {"reason": "few triangles"}
            )
        return self._solve(m, used, a, n_used)

    def _solve(self, m, used, a, n_used) -> ControlOutput:  # pragma: no cover - abstract
        raise NotImplementedError

    def smoothed_areas(self, a_now: np.ndarray, used: np.ndarray) -> np.ndarray:
        """First-order low-pass of the triangles' current areas across frames
        (``cfg.weight_smoothing``). The areas are smoothed, not the weights: |a - a0| of a noisy
        area is biased upwards, and averaging before the absolute value removes that bias. A
        triangle not usable in the last frame restarts from its current area."""
        alpha = self.cfg.weight_smoothing
        if alpha <= 0.0:
            return a_now
        out = a_now.copy()
        if self._area is not None and self._area.shape == a_now.shape:
            keep = used & self._area_used
            out[keep] = alpha * self._area[keep] + (1.0 - alpha) * a_now[keep]
        self._area, self._area_used = out, used.copy()
        return out

    def _normalized(self, m: Measurement) -> tuple[np.ndarray, np.ndarray]:
        if m.camera is None:
            raise ValueError(f"controller {self.name!r} needs Measurement.camera")
        return m.camera.pixel_to_normalized(m.uv_px), m.camera.pixel_to_normalized(m.uv_ref_px)


@CONTROLLERS.register("open_loop")
class OpenLoop(BuiltinController):
    """No feedback: the camera follows the reference path only."""

    def compute(self, m: Measurement) -> ControlOutput:
        T = len(m.faces)
        return ControlOutput(np.zeros(6), "open_loop", 0, np.zeros(T), np.zeros(T, bool))


class _WeightedLS(BuiltinController):
    """One weighted least-squares solve over all triangle points (ch. 5, Algorithm 1)."""

    def weights(self, m: Measurement, used: np.ndarray, a: np.ndarray) -> np.ndarray:
        raise NotImplementedError  # pragma: no cover

    def _solve(self, m, used, a, n_used) -> ControlOutput:
        xy, xy0 = self._normalized(m)
        w = self.weights(m, used, a)
        res = weighted_ls_correction_points(
            xy,
            m.Z_m,
            xy - xy0,
            np.asarray(m.faces),
            w,
            self.cfg.interaction,
            xy0,
            m.Z_ref_m,
            basis=m.basis,
        )
        if res.case == "none":
            return ControlOutput(np.zeros(6), "fallback", n_used, w, used, {"reason": "rank"})
        return ControlOutput(self.cfg.gain * res.dc, res.case, n_used, w, used, {"rank": res.rank})


@CONTROLLERS.register("stacked")
class Stacked(_WeightedLS):
    """Classic IBVS: every usable triangle's points with the same weight."""

    def weights(self, m, used, a):
        return np.where(used, 1.0, 0.0)


@CONTROLLERS.register("thesis")
class Thesis(_WeightedLS):
    """Ch. 5: A.47 deformation weights (px^2) plus a floor, times the ROI multipliers."""

    def weights(self, m, used, a):
        roi = np.ones(len(m.faces)) if m.roi is None else np.asarray(m.roi, dtype=float)
        w_def = thesis_weights(self.smoothed_areas(a, used), m.area_ref_px2) * used
        return combine_weights(w_def, self.cfg.thesis_floor_px2, roi=roi, visible=used)


class _PerTriangle(BuiltinController):
    """One 6x6 correction per usable triangle, then their weighted mean (ch. 3-4)."""

    def triangle_weights(self, m, used, a) -> np.ndarray:
        raise NotImplementedError  # pragma: no cover

    def _solve(self, m, used, a, n_used) -> ControlOutput:
        cfg, f = self.cfg, np.asarray(m.faces)
        xy, xy0 = self._normalized(m)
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
        fu = f[used]
        Ls = Lv[fu].reshape(-1, 6, 6)
        es = err[fu].reshape(-1, 6)
        wu = self.triangle_weights(m, used, a)
        if m.basis is not None:
            B = np.asarray(m.basis, dtype=float)
            u_i = -cfg.gain * np.einsum("pij,pj->pi", pinv(Ls @ B), es)
            twist = B @ ((wu @ u_i) / wu.sum()) if wu.sum() > 0 else np.zeros(6)
        else:
            twist = fuse_averaged(es, Ls, cfg.gain, wu).twist
        w = np.zeros(len(f))
        w[used] = wu
        return ControlOutput(twist, "averaged", n_used, w, used)


@CONTROLLERS.register("averaged")
class Averaged(_PerTriangle):
    """Ch. 3: the plain mean of the per-triangle corrections."""

    def triangle_weights(self, m, used, a):
        return np.ones(int(used.sum()))


@CONTROLLERS.register("deformation")
class Deformation(_PerTriangle):
    """Ch. 4: per-triangle corrections weighted by ``|a - a0| / a0`` plus a floor, times ROI."""

    def triangle_weights(self, m, used, a):
        roi = np.ones(len(m.faces)) if m.roi is None else np.asarray(m.roi, dtype=float)
        a_s = self.smoothed_areas(a, used)
        wu = deformation_ratio_weights(a_s[used], m.area_ref_px2[used]) + self.cfg.deformation_floor
        return wu * roi[used]


def servo_step(
    cfg: ControllerConfig,
    m: Measurement,
    camera: PinholeCamera,
    basis: np.ndarray | None = None,
    state: dict | None = None,
) -> ControlOutput:
    """One frame of the built-in controller ``cfg.name`` (a functional form of
    ``make_controller(cfg).compute``). ``state``: a dict kept by the caller between frames that
    holds the controller object (the area low-pass needs it); None = a fresh controller."""
    ctrl = None if state is None else state.get("controller")
    if ctrl is None or ctrl.cfg != cfg:
        ctrl = make_controller(cfg.name, cfg)
        if state is not None:
            state["controller"] = ctrl
    m = Measurement(
        **{**{k: getattr(m, k) for k in Measurement.__dataclass_fields__}, "camera": camera,
           "basis": basis}
    )
    return ctrl.compute(m)
