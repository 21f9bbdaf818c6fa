"""Thesis ch. 3: image moments of triangles (a, xg, yg, alpha) against lines, 4-DoF servo.

Experiments (thesis 3.6):
- ``one_triangle``: the thesis's triangle p0 at Z = 2 m, fronto-parallel (A = B = 0); the camera
  starts 0.5 m along x and 5 deg about its optical axis away; moments vs the three edge lines;
  no noise and 2 / 3 px Gaussian noise on the vertices at every iteration.
- ``multi_triangles``: p0 and p1 (and a third of ours) moved by different rigid motions (ours;
  the thesis does not give T1, T2): one stacked pseudo-inverse (eq. 3.44) vs the mean of
  per-triangle corrections (eq. 3.45-3.46).
- ``deformed_triangle``: one vertex of p0 pushed 0.5 m along z (towards the camera).

The thesis controls 4 DoF (vx, vy, vz, wz) with the 4 moment features, L taken at the desired
pose (eq. 3.43): we do the same (wx = wy = 0), for moments and lines alike. Gain lambda = 1 (thesis),
time step dt = 0.1 s (ours: the thesis does not state it), stop when the mean |s - s*| < 0.01
(thesis) or, where that is unreachable, when the features stop changing (mean change < 1e-6).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from lapservo.control import fuse_averaged, fuse_stacked
from lapservo.features import (
    line_error,
    line_features,
    line_interaction_matrix,
    plane_from_points,
    triangle_moment_features,
    triangle_moment_interaction_matrix,
)
from lapservo.geometry import make_T, se3_inv, so3_exp
from lapservo.kinematic import (
    CH3_TRIANGLE_0,
    CH3_TRIANGLE_1,
    CH3_TRIANGLE_2,
    THESIS_F_PX,
    add_pixel_noise,
    project_points,
    rigid_transform,
    run_servo,
)
from lapservo.replicate._common import (
    draw_segments,
    image_axes,
    plot_curves,
    plot_twists,
    savefig,
    write_json,
)

GAIN = 1.0
DT_S = 0.1
STOP = 0.01
#: Controlled DoF (vx, vy, vz, wz): the 4 moment features cannot observe wx, wy (thesis 3.4).
DOF = np.array([0, 1, 2, 5])


def thesis_start() -> np.ndarray:
    """Initial camera pose: 0.5 m along x, 5 deg about the optical axis (thesis 3.6.1)."""
    return make_T(so3_exp(np.array([0.0, 0.0, np.radians(5.0)])), np.array([0.5, 0.0, 0.0]))


def _cam_points(T_world_cam: np.ndarray, P_world: np.ndarray) -> np.ndarray:
    T = se3_inv(T_world_cam)
    return P_world @ T[:3, :3].T + T[:3, 3]


def _orientation(P_cam: np.ndarray) -> np.ndarray:
    """Vertex order (3,) giving the camera-frame triangle a positive shoelace area in the image."""
    xy = P_cam[:, :2] / P_cam[:, 2:3]
    d1, d2 = xy[1] - xy[0], xy[2] - xy[0]
    return np.array([0, 1, 2]) if d1[0] * d2[1] - d1[1] * d2[0] > 0 else np.array([0, 2, 1])


def moment_features_of(xy: np.ndarray) -> np.ndarray:
    return triangle_moment_features(xy)


def moment_error(s: np.ndarray, s_star: np.ndarray) -> np.ndarray:
    """``s - s*`` of [a, xg, yg, alpha]; alpha is defined modulo pi, its error wrapped to
    [-pi/2, pi/2)."""
    e = np.asarray(s, dtype=float) - np.asarray(s_star, dtype=float)
    e[3] = (e[3] + np.pi / 2) % np.pi - np.pi / 2
    return e


def line_features_of_triangle(xy: np.ndarray) -> np.ndarray:
    """(6,) [rho, theta] of the three edges, from (possibly noisy) image vertices xy (3, 2)."""
    s = []
    for a, b in ((0, 1), (1, 2), (2, 0)):
        # Back-project the image vertices at unit depth: the image line is what matters.
        X1 = np.array([xy[a, 0], xy[a, 1], 1.0])
        X2 = np.array([xy[b, 0], xy[b, 1], 1.0])
        s += list(line_features(X1, X2))
    return np.array(s)


def line_interaction_of_triangle(P_cam: np.ndarray) -> np.ndarray:
    """(6, 6) stacked line interaction matrices of the triangle's edges (its own plane)."""
    n = np.cross(P_cam[1] - P_cam[0], P_cam[2] - P_cam[0])
    n /= np.linalg.norm(n)
    plane = np.concatenate([n, [-n @ P_cam[0]]])
    xy = P_cam[:, :2] / P_cam[:, 2:3]
    s = line_features_of_triangle(xy)
    return np.vstack([line_interaction_matrix(s[2 * k], s[2 * k + 1], plane) for k in range(3)])


class TriangleTask:
    """Features and desired-pose interaction matrix of one triangle (moments or lines).

    Args:
        P_ref: (3, 3) world vertices [m] at rest. Their order is fixed once (``perm``) so the
            image from the reference camera has positive shoelace area (docs/method.md conventions); moved
            or deformed copies passed to :func:`servo_triangles` use the same raw order.
        kind: ``"moments"`` (a, xg, yg, alpha) or ``"lines"`` (rho, theta of the 3 edges).
        T_ref: (4, 4) reference camera pose (default: identity).
    """

    def __init__(self, P_ref: np.ndarray, kind: str, T_ref: np.ndarray | None = None):
        if kind not in ("moments", "lines"):
            raise ValueError(f"feature kind must be 'moments' or 'lines', got {kind!r}")
        self.kind = kind
        T_ref = np.eye(4) if T_ref is None else T_ref
        P_raw = np.asarray(P_ref, dtype=float)
        self.perm = _orientation(_cam_points(T_ref, P_raw))
        self.P_ref = P_raw[self.perm]
        Pc = _cam_points(T_ref, self.P_ref)
        xy = Pc[:, :2] / Pc[:, 2:3]
        if kind == "moments":
            self.s_star = moment_features_of(xy)
            self.L_star = triangle_moment_interaction_matrix(xy, plane_from_points(Pc))
        else:
            self.s_star = line_features_of_triangle(xy)
            self.L_star = line_interaction_of_triangle(Pc)
        self.xy_ref = xy

    def error(self, xy: np.ndarray) -> np.ndarray:
        if self.kind == "moments":
            return moment_error(moment_features_of(xy), self.s_star)
        return line_error(line_features_of_triangle(xy), self.s_star)


def _restrict(L: np.ndarray) -> np.ndarray:
    """Zero the wx, wy columns: the pseudo-inverse then only commands (vx, vy, vz, wz)."""
    Lr = np.zeros_like(L)
    Lr[..., DOF] = L[..., DOF]
    return Lr


def servo_triangles(
    tasks: list[TriangleTask],
    P_current: list[np.ndarray],
    T0: np.ndarray,
    fusion: str = "stacked",
    sigma_px: float = 0.0,
    seed: int = 0,
    max_iter: int = 300,
    stop: float | None = STOP,
    stop_change: float | None = None,
):
    """Servo the camera on triangles towards their reference views.

    ``P_current``: per task, the moved/deformed (3, 3) world vertices in the task's raw vertex
    order, or None for the rest triangle. fusion: ``"stacked"`` (eq. 3.44) or ``"averaged"``
    (eq. 3.45-3.46). Noise of ``sigma_px`` is added to the image vertices at every iteration.
    """
    if fusion not in ("stacked", "averaged"):
        raise ValueError(f"fusion must be 'stacked' or 'averaged', got {fusion!r}")
    rng = np.random.default_rng(seed)
    P_cur = [
        t.P_ref if P is None else np.asarray(P, dtype=float)[t.perm]
        for t, P in zip(tasks, P_current, strict=True)
    ]

    def controller(T, k):
        errs, px = [], []
        for t, P in zip(tasks, P_cur, strict=True):
            xy, _ = project_points(T, P)
            px.append(np.linalg.norm(xy - t.xy_ref, axis=1).mean() * THESIS_F_PX)
            errs.append(t.error(add_pixel_noise(xy, sigma_px, THESIS_F_PX, rng)))
        E = np.array(errs)
        Ls = _restrict(np.array([t.L_star for t in tasks]))
        res = (fuse_stacked if fusion == "stacked" else fuse_averaged)(E, Ls, GAIN)
        return res.twist, E.reshape(-1), {"err_px": float(np.mean(px))}

    return run_servo(
        T0,
        controller,
        dt_s=DT_S,
        max_iter=max_iter,
        stop_mean_abs_error=stop,
        stop_mean_abs_change=stop_change,
        f_px=THESIS_F_PX,
    )


def _plot_triangles(path: Path, title: str, views: list[tuple[np.ndarray, list, str, str]]):
    fig, ax = plt.subplots(figsize=(4.5, 4))
    edges = np.array([[0, 1], [1, 2], [2, 0]])
    for T, tris, color, label in views:
        for n, P in enumerate(tris):
            xy, _ = project_points(T, P)
            draw_segments(ax, xy * THESIS_F_PX, edges, color, label if n == 0 else None)
    image_axes(ax, title)
    fig.tight_layout()
    return savefig(fig, path)


def _summary(tr) -> dict:
    mae = tr.mean_abs_error
    inc = np.diff(mae) > 0
    hit = np.flatnonzero(mae < STOP)
    return {
        "stop_reason": tr.stop_reason,
        "iterations": tr.n_iter,
        "iterations_to_thesis_stop": int(hit[0]) + 1 if hit.size else None,
        "err_px_at_thesis_stop": float(tr.metrics["err_px"][hit[0]]) if hit.size else None,
        "steady_err_px": float(np.mean(tr.metrics["err_px"][-20:])),
        "initial_err_px": float(tr.metrics["err_px"][0]),
        "final_err_px": float(tr.metrics["err_px"][-1]),
        "final_mean_abs_error": float(mae[-1]),
        "fraction_error_increases": float(inc.mean()) if inc.size else 0.0,
    }


def exp_one_triangle(out: Path, quick: bool) -> dict:
    T0 = thesis_start()
    res: dict = {"gain": GAIN, "dt_s": DT_S, "stop_mean_abs_error": STOP, "runs": {}}
    curves, figs = {}, {}
    seeds = range(3) if not quick else range(1)
    for kind in ("moments", "lines"):
        task = TriangleTask(CH3_TRIANGLE_0, kind)
        for sigma in (0.0, 2.0, 3.0):
            # Tight stop (1e-6) to see where each run ends; the thesis's 0.01 stop is read off
            # the trace (iterations_to_thesis_stop). Noisy runs go to max_iter.
            runs = [
                servo_triangles([task], [None], T0, sigma_px=sigma, seed=s, max_iter=150, stop=1e-6)
                for s in (seeds if sigma > 0 else [0])
            ]
            tr = runs[0]
            key = f"{kind}_noise{int(sigma)}px"
            summ = _summary(tr)
            summ["iterations_to_thesis_stop_over_seeds"] = [
                _summary(r)["iterations_to_thesis_stop"] for r in runs
            ]
            summ["steady_err_px_over_seeds"] = [_summary(r)["steady_err_px"] for r in runs]
            res["runs"][key] = summ
            curves[key] = tr.metrics["err_px"]
            if sigma == 0.0:
                figs[f"image_{kind}"] = _plot_triangles(
                    out / f"image_{kind}.png",
                    f"ch3 one triangle, {kind}: {tr.n_iter} it.",
                    [
                        (np.eye(4), [task.P_ref], "g", "desired"),
                        (T0, [task.P_ref], "r", "initial"),
                        (tr.poses[-1], [task.P_ref], "b", "final"),
                    ],
                )
                figs[f"velocity_{kind}"] = plot_twists(
                    tr.twists,
                    out / f"velocity_{kind}.png",
                    f"ch3 one triangle, {kind}: camera twist",
                )
    figs["error"] = plot_curves(
        curves,
        out / "error.png",
        "ch3 one triangle: vertex error",
        "mean vertex error [px]",
        logy=True,
    )
    res["figures"] = figs
    return res


#: Our rigid motions of the ch. 3.6.2 triangles (the thesis: "a translation followed by a
#: rotation", values not given): translation in the plane, then a rotation about the optical axis.
MOTIONS = (
    (np.array([0.3, 0.1, 0.0]), 5.0),
    (np.array([-0.2, 0.2, 0.0]), -8.0),
    (np.array([0.1, -0.3, 0.0]), 3.0),
)


def _motion(t: np.ndarray, deg: float) -> np.ndarray:
    return make_T(so3_exp(np.array([0.0, 0.0, np.radians(deg)]))) @ make_T(t=t)


def exp_multi(out: Path, quick: bool) -> dict:
    T0 = thesis_start()
    tris = [CH3_TRIANGLE_0, CH3_TRIANGLE_1, CH3_TRIANGLE_2]
    res: dict = {
        "motions": [{"translation_m": t, "rotation_z_deg": d} for t, d in MOTIONS],
        "runs": {},
    }
    figs, curves = {}, {}
    for n in (2, 3):
        tasks = [TriangleTask(P, "moments") for P in tris[:n]]
        moved = [rigid_transform(P, _motion(*MOTIONS[i])) for i, P in enumerate(tris[:n])]
        for fusion in ("stacked", "averaged"):
            tr = servo_triangles(
                tasks, moved, T0, fusion=fusion, max_iter=600, stop=STOP, stop_change=1e-6
            )
            key = f"{n}_triangles_{fusion}"
            res["runs"][key] = _summary(tr)
            curves[key] = tr.metrics["err_px"]
            figs[f"image_{key}"] = _plot_triangles(
                out / f"image_{key}.png",
                f"ch3 {n} triangles, {fusion}: {tr.n_iter} it.",
                [
                    (np.eye(4), [t.P_ref for t in tasks], "g", "reference"),
                    (T0, moved, "r", "initial (moved)"),
                    (tr.poses[-1], moved, "b", "final"),
                ],
            )
    figs["error"] = plot_curves(
        curves, out / "error.png", "ch3 multiple triangles", "mean vertex error [px]"
    )
    res["figures"] = figs
    return res


def exp_deformed(out: Path, quick: bool) -> dict:
    T0 = thesis_start()
    P_def = CH3_TRIANGLE_0.copy()
    P_def[1, 2] -= 0.5  # vertex (3, -3, 2), the image top-right one, moves 0.5 m towards the camera
    res: dict = {"moved_vertex": CH3_TRIANGLE_0[1], "displacement_m": [0.0, 0.0, -0.5], "runs": {}}
    figs, curves = {}, {}
    for kind in ("moments", "lines"):
        task = TriangleTask(CH3_TRIANGLE_0, kind)
        tr = servo_triangles([task], [P_def], T0, max_iter=600, stop=STOP, stop_change=1e-6)
        res["runs"][kind] = _summary(tr)
        curves[kind] = tr.metrics["err_px"]
        figs[f"image_{kind}"] = _plot_triangles(
            out / f"image_{kind}.png",
            f"ch3 deformed triangle, {kind}: {tr.n_iter} it.",
            [
                (np.eye(4), [task.P_ref], "g", "reference"),
                (T0, [P_def], "r", "initial (deformed)"),
                (tr.poses[-1], [P_def], "b", "final"),
            ],
        )
    figs["error"] = plot_curves(
        curves, out / "error.png", "ch3 deformed triangle", "mean vertex error [px]"
    )
    res["figures"] = figs
    return res


def run(out_dir: Path, quick: bool = False) -> dict:
    """Run every ch. 3 experiment; figures and results.json under ``out_dir``/ch3."""
    out = Path(out_dir) / "ch3"
    results = {
        "one_triangle": exp_one_triangle(out / "one_triangle", quick),
        "multi_triangles": exp_multi(out / "multi_triangles", quick),
        "deformed_triangle": exp_deformed(out / "deformed_triangle", quick),
    }
    for name, r in results.items():
        write_json(out / name / "results.json", r)
    write_json(out / "results.json", results)
    return results
