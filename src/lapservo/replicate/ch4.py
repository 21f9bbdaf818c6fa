"""Thesis ch. 4: servoing on a deforming triangle mesh, uniform vs deformation-weighted fusion.

The thesis's set-up (4.4): an 11 x 11 grid (121 points, 200 triangles), 1 m side, pushed into a hill
of 0.5 m along z; camera fronto-parallel at 1.5 m, f = 1500 px, 6 DoF. Features: the 6 point
coordinates of every triangle, interaction matrices at the desired (reference) pose (4.3.1).
Fusion rules compared:
- ``uniform``: mean of per-triangle corrections ``v_i = -lambda L_i^+ e_i`` (eq. 4.3-4.4);
- ``weighted``: their weighted mean with ``W_i = |a - a0| / a0`` (eq. 4.5-4.8), a the deformed
  and a0 the rest 3-D triangle areas (eq. 4.6);
- ``weighted_image``: same with projected (image) areas, current vs reference, recomputed each
  iteration (our variant: the only areas a real camera measures);
- ``stacked``: one pseudo-inverse of all rows (eq. 4.2), for reference.
Unstated in the thesis, our choices: the hill is a Gaussian centred on the grid with sigma = 0.2 m
and rises towards the camera; lambda = 1 with dt = 0.1 s; 150 iterations; the camera starts at
the reference pose (the deformation happens, then the servo runs).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from lapservo.control import deformation_ratio_weights, fuse_averaged, fuse_stacked
from lapservo.features import triangle_point_features, triangle_point_interaction_matrices
from lapservo.geometry import look_at, triangle_areas_2d, triangle_areas_3d
from lapservo.kinematic import THESIS_F_PX, gaussian_bump_z, project_points, run_servo, thesis_grid
from lapservo.replicate._common import (
    draw_segments,
    image_axes,
    mesh_edges,
    plot_camera_paths,
    plot_curves,
    plot_twists,
    savefig,
    write_json,
)

GAIN = 1.0
DT_S = 0.1
HILL_M = 0.5
SIGMA_M = 0.2
DISTANCE_M = 1.5
RULES = ("uniform", "weighted", "weighted_image", "stacked")


def grid_scene(n: int = 11, side_m: float = 1.0, hill_m: float = HILL_M, sigma_m: float = SIGMA_M):
    """(rest vertices (N, 3), deformed vertices (N, 3), faces (T, 3), reference pose (4, 4))."""
    V, F = thesis_grid(n, side_m)
    V_def = gaussian_bump_z(V, hill_m, sigma_m)
    T_ref = look_at(np.array([0.0, 0.0, DISTANCE_M]), np.zeros(3), up=np.array([0.0, 1.0, 0.0]))
    return V, V_def, F, T_ref


def hill_triangles(V: np.ndarray, F: np.ndarray, radius_m: float = SIGMA_M) -> np.ndarray:
    """(T,) bool: triangles whose rest centroid lies within ``radius_m`` of the hill's axis."""
    c = V[F].mean(axis=1)
    return np.hypot(c[:, 0], c[:, 1]) < radius_m


def servo_mesh(V, V_def, F, T_ref, rule: str, max_iter: int, T0=None, gain: float = GAIN):
    """Servo the free camera on the deformed mesh towards the reference view of the rest mesh."""
    if rule not in RULES:
        raise ValueError(f"fusion rule {rule!r} is not one of {RULES}")
    xy_ref, Z_ref = project_points(T_ref, V)
    s_star = triangle_point_features(xy_ref, F)
    L_star = triangle_point_interaction_matrices(xy_ref, Z_ref, F)
    a0_img = np.abs(triangle_areas_2d(xy_ref, F))
    w3d = deformation_ratio_weights(triangle_areas_3d(V_def, F), triangle_areas_3d(V, F))
    hill_v = np.unique(F[hill_triangles(V, F)])

    def controller(T, k):
        xy, _ = project_points(T, V_def)
        E = triangle_point_features(xy, F) - s_star
        if rule == "uniform":
            res = fuse_averaged(E, L_star, gain)
        elif rule == "weighted":
            res = fuse_averaged(E, L_star, gain, w3d)
        elif rule == "weighted_image":
            w = deformation_ratio_weights(np.abs(triangle_areas_2d(xy, F)), a0_img)
            res = fuse_averaged(E, L_star, gain, w)
        else:
            res = fuse_stacked(E, L_star, gain)
        d_px = THESIS_F_PX * np.linalg.norm(xy - xy_ref, axis=1)
        return (
            res.twist,
            E.reshape(-1),
            {
                "err_norm_px": float(THESIS_F_PX * np.linalg.norm(E)),
                "err_mean_px": float(d_px.mean()),
                "err_max_px": float(d_px.max()),
                "err_hill_mean_px": float(d_px[hill_v].mean()),
            },
        )

    return run_servo(
        T_ref if T0 is None else T0,
        controller,
        dt_s=DT_S,
        max_iter=max_iter,
        diverge_factor=1e4,
        f_px=THESIS_F_PX,
    )


def _plot_mesh_views(path, title, V, V_def, F, T_ref, T_final):
    fig, ax = plt.subplots(figsize=(4.5, 4.2))
    edges = mesh_edges(F)
    for T, P, c, lab in (
        (T_ref, V, "r", "reference"),
        (T_ref, V_def, "0.6", "deformed, start"),
        (T_final, V_def, "g", "deformed, final"),
    ):
        try:
            xy, _ = project_points(T, P)
        except ValueError:
            continue
        draw_segments(ax, xy * THESIS_F_PX, edges, c, lab, lw=0.6)
    image_axes(ax, title)
    fig.tight_layout()
    return savefig(fig, path)


def exp_grid(out: Path, quick: bool) -> dict:
    V, V_def, F, T_ref = grid_scene()
    max_iter = 150 if not quick else 100
    res: dict = {
        "n_vertices": V.shape[0],
        "n_triangles": F.shape[0],
        "hill_m": HILL_M,
        "sigma_m": SIGMA_M,
        "distance_m": DISTANCE_M,
        "gain": GAIN,
        "dt_s": DT_S,
        "max_iter": max_iter,
        "rules": {},
    }
    curves_norm, curves_mean, curves_hill, figs, paths = {}, {}, {}, {}, {}
    for rule in RULES:
        tr = servo_mesh(V, V_def, F, T_ref, rule, max_iter)
        m = tr.metrics
        k_peak = int(np.argmax(m["err_norm_px"]))
        tail = m["err_norm_px"][-20:]
        d = np.linalg.norm(tr.poses[-1][:3, 3] - T_ref[:3, 3])
        res["rules"][rule] = {
            "stop_reason": tr.stop_reason,
            "iterations": tr.n_iter,
            "initial_err_norm_px": float(m["err_norm_px"][0]),
            "peak_err_norm_px": float(m["err_norm_px"][k_peak]),
            "peak_iteration": k_peak,
            "final_err_norm_px": float(m["err_norm_px"][-1]),
            "min_err_norm_px": float(m["err_norm_px"].min()),
            "initial_err_mean_px": float(m["err_mean_px"][0]),
            "final_err_mean_px": float(m["err_mean_px"][-1]),
            "final_err_max_px": float(m["err_max_px"][-1]),
            "initial_err_hill_mean_px": float(m["err_hill_mean_px"][0]),
            "final_err_hill_mean_px": float(m["err_hill_mean_px"][-1]),
            "settled": bool(np.ptp(tail) < 0.01 * max(float(tail.mean()), 1e-9)),
            "iterations_to_within_5pct_of_final": int(
                np.flatnonzero(
                    np.abs(m["err_norm_px"] - m["err_norm_px"][-1]) > 0.05 * m["err_norm_px"][-1]
                ).max(initial=-1)
                + 1
            ),
            "final_camera_displacement_m": float(d),
            "final_camera_position_m": tr.poses[-1][:3, 3],
        }
        curves_norm[rule] = m["err_norm_px"]
        curves_mean[rule] = m["err_mean_px"]
        curves_hill[rule] = m["err_hill_mean_px"]
        paths[rule] = tr.poses[:, :3, 3]
        if rule in ("uniform", "weighted") or not quick:
            figs[f"image_{rule}"] = _plot_mesh_views(
                out / f"image_{rule}.png",
                f"ch4 grid, {rule}: after {tr.n_iter} it.",
                V,
                V_def,
                F,
                T_ref,
                tr.poses[-1],
            )
            figs[f"velocity_{rule}"] = plot_twists(
                tr.twists, out / f"velocity_{rule}.png", f"ch4 grid, {rule}: camera twist"
            )
    figs["error_norm"] = plot_curves(
        curves_norm,
        out / "error_norm.png",
        "ch4 grid: ||s - s*|| over all triangles",
        "||e|| [px]",
        logy=True,
    )
    figs["error_mean"] = plot_curves(
        curves_mean,
        out / "error_mean.png",
        "ch4 grid: mean vertex error",
        "mean error [px]",
        logy=True,
    )
    figs["error_hill"] = plot_curves(
        curves_hill,
        out / "error_hill.png",
        "ch4 grid: mean vertex error on the hill (r < sigma)",
        "mean error [px]",
        logy=True,
    )
    figs["camera_paths"] = plot_camera_paths(
        paths, out / "camera_paths.png", "ch4 grid: camera centre paths", points=V_def
    )
    res["figures"] = figs
    return res


def exp_sensitivity(out: Path, quick: bool) -> dict:
    """Final errors vs the hill's unstated width and height (the thesis gives 0.5 m only)."""
    sigmas = [0.1, 0.2, 0.3] if not quick else [0.2]
    hills = [0.25, 0.5]
    rows = []
    for h in hills:
        for sg in sigmas:
            V, V_def, F, T_ref = grid_scene(hill_m=h, sigma_m=sg)
            row = {"hill_m": h, "sigma_m": sg}
            for rule in RULES:
                tr = servo_mesh(V, V_def, F, T_ref, rule, 80)
                row[f"{rule}_initial_norm_px"] = float(tr.metrics["err_norm_px"][0])
                row[f"{rule}_final_norm_px"] = float(tr.metrics["err_norm_px"][-1])
                row[f"{rule}_final_hill_px"] = float(tr.metrics["err_hill_mean_px"][-1])
            rows.append(row)
    return {"iterations": 80, "rows": rows}


def run(out_dir: Path, quick: bool = False) -> dict:
    """Run the ch. 4 experiments; figures and results.json under ``out_dir``/ch4."""
    out = Path(out_dir) / "ch4"
    results = {
        "grid": exp_grid(out / "grid", quick),
        "sensitivity": exp_sensitivity(out / "sensitivity", quick),
    }
    for name, r in results.items():
        write_json(out / name / "results.json", r)
    write_json(out / "results.json", results)
    return results
