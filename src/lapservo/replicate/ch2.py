"""Thesis ch. 2: IBVS on four image lines, the three interaction-matrix choices.

Experiments (thesis section 2.5-2.6):
- ``rigid``: four lines on the plane X + Y + Z = 20 mm, camera aligned with the reference and then
  rotated 5 deg about its optical axis; lambda = 0.001 per iteration, stop when the mean
  |s - s*| < 0.01 (the thesis's "average change in visual cues"); L at current, desired, mean.
- ``gain_sweep``: the thesis says larger lambda "prohibits convergence": we sweep lambda.
- ``basin``: the thesis says convergence fails beyond 10 deg of rotation or 300 mm of
  translation: we sweep rotations about the optical axis and translations along x.
- ``nonrigid``: a fronto-parallel 1 m square at 1.5 m whose four edges are the lines, deformed by
  the affine map of appendix A.3 so that its top edge moves 250 mm (the thesis's figure).

Features are (rho, theta) per line in normalized coordinates; the plane of each line's
interaction matrix is the object plane when the lines are coplanar, otherwise a plane built from
the 3-D line itself (any plane containing the line gives the same matrix).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from lapservo.geometry import make_T, so3_exp
from lapservo.kinematic import (
    CH2_PLANE_M,
    THESIS_F_PX,
    affine_deformation,
    ch2_lines_m,
    project_points,
    square_polygon,
)
from lapservo.replicate._common import (
    plot_curves,
    plot_twists,
    pose_offset,
    savefig,
    write_json,
)
from lapservo.replicate.ch2_lines import (  # noqa: F401 - re-exported
    GAIN,
    MODES,
    STOP,
    _line_plane,
    _plane_in_cam,
    _plot_lines,
    _rot_z,
    _segments_px,
    line_state,
    servo_lines,
)


def exp_rigid(out: Path, quick: bool) -> dict:
    lines = ch2_lines_m()
    T0 = _rot_z(5.0)
    max_iter = 3000
    res: dict = {
        "initial_rotation_deg": 5.0,
        "gain": GAIN,
        "stop_mean_abs_error": STOP,
        "max_iter": max_iter,
        "modes": {},
    }
    curves, figs = {}, {}
    for mode in MODES:
        tr = servo_lines(T0, lines, lines, mode, GAIN, max_iter, CH2_PLANE_M, CH2_PLANE_M)
        t_err, r_err = pose_offset(np.eye(4), tr.poses[-1])
        res["modes"][mode] = {
            "converged": tr.converged,
            "iterations": tr.n_iter,
            "final_mean_abs_error": float(tr.mean_abs_error[-1]),
            "final_pose_error_mm": 1000.0 * t_err,
            "final_pose_error_deg": r_err,
            "stop_reason": tr.stop_reason,
        }
        curves[mode] = tr.mean_abs_error
        if mode == "mean" or not quick:
            figs[f"image_{mode}"] = _plot_lines(
                out / f"image_{mode}.png",
                f"ch2 rigid, L={mode}: {tr.n_iter} it.",
                {
                    "desired": (np.eye(4), lines, "g"),
                    "initial": (T0, lines, "r"),
                    "final": (tr.poses[-1], lines, "b"),
                },
            )
            figs[f"velocity_{mode}"] = plot_twists(
                tr.twists, out / f"velocity_{mode}.png", f"ch2 rigid, L={mode}: camera twist"
            )
    figs["error"] = plot_curves(
        curves,
        out / "error.png",
        "ch2 rigid: mean |s - s*|",
        "mean |s - s*| (rho, theta)",
        logy=True,
    )
    res["figures"] = figs
    return res


#: A harder start than the thesis's (ours): 5 deg about a skew axis plus a 2 mm offset, where the
#: three L choices differ (for a pure optical-axis rotation they give the same path, see docs).
GENERAL_AXIS = np.array([1.0, -1.0, 2.0]) / np.sqrt(6.0)
GENERAL_T_MM = np.array([2.0, -1.0, 1.0])


def exp_rigid_general(out: Path, quick: bool) -> dict:
    lines = ch2_lines_m()
    T0 = make_T(so3_exp(np.radians(5.0) * GENERAL_AXIS), GENERAL_T_MM / 1000.0)
    gain, max_iter = 0.01, 2000
    res: dict = {
        "initial_axis": GENERAL_AXIS,
        "initial_rotation_deg": 5.0,
        "initial_translation_mm": GENERAL_T_MM,
        "gain": gain,
        "modes": {},
    }
    curves, paths = {}, {}
    for mode in MODES:
        tr = servo_lines(
            T0, lines, lines, mode, gain, max_iter, CH2_PLANE_M, CH2_PLANE_M, stop=1e-4
        )
        t_err, r_err = pose_offset(np.eye(4), tr.poses[-1])
        pos = tr.poses[:, :3, 3]
        straight = float(np.linalg.norm(pos[-1] - pos[0]))
        length = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())
        res["modes"][mode] = {
            "converged": tr.converged,
            "iterations": tr.n_iter,
            "stop_reason": tr.stop_reason,
            "final_pose_error_mm": 1000.0 * t_err,
            "final_pose_error_deg": r_err,
            "path_length_mm": 1000.0 * length,
            "path_length_over_straight": length / max(straight, 1e-12),
        }
        curves[mode] = tr.mean_abs_error
        paths[mode] = pos * 1000.0
    figs = {
        "error": plot_curves(
            curves,
            out / "error.png",
            "ch2 rigid, skew start: mean |s - s*|",
            "mean |s - s*|",
            logy=True,
        )
    }
    fig, ax = plt.subplots(figsize=(4.5, 3.5))
    for mode, P in paths.items():
        ax.plot(P[:, 0], P[:, 1], label=mode)
    ax.set_xlabel("camera x [mm]")
    ax.set_ylabel("camera y [mm]")
    ax.set_title("ch2 skew start: camera centre path", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    figs["path"] = savefig(fig, out / "path.png")
    res["figures"] = figs
    return res


def exp_gain_sweep(out: Path, quick: bool) -> dict:
    lines = ch2_lines_m()
    T0 = _rot_z(5.0)
    gains = [0.001, 0.01, 0.1, 0.5, 1.0, 1.5, 1.9, 2.1, 3.0] if not quick else [0.001, 1.0, 2.1]
    table = {}
    for mode in MODES:
        table[mode] = []
        for g in gains:
            max_iter = 3000 if g < 0.01 else 400
            tr = servo_lines(T0, lines, lines, mode, g, max_iter, CH2_PLANE_M, CH2_PLANE_M)
            table[mode].append(
                {
                    "gain": g,
                    "converged": tr.converged,
                    "iterations": tr.n_iter,
                    "stop_reason": tr.stop_reason,
                }
            )
    largest = {m: max([r["gain"] for r in table[m] if r["converged"]], default=None) for m in MODES}
    return {"gains": gains, "results": table, "largest_converging_gain": largest}


#: Initial camera offsets of the basin sweep (mm): along x up to 19 mm (at 20 mm the camera
#: centre lies in the object plane X + Y + Z = 20 mm, which then projects to a single line), one
#: beyond it, and backwards along -z up to 1 m.
BASIN_OFFSETS_MM = {
    "0": (0, 0, 0),
    "x5": (5, 0, 0),
    "x10": (10, 0, 0),
    "x15": (15, 0, 0),
    "x19": (19, 0, 0),
    "x30": (30, 0, 0),
    "-z30": (0, 0, -30),
    "-z100": (0, 0, -100),
    "-z300": (0, 0, -300),
    "-z1000": (0, 0, -1000),
}


def exp_basin(out: Path, quick: bool) -> dict:
    """Convergence vs initial rotation about the optical axis and initial translation."""
    lines = ch2_lines_m()
    rots = [5, 10, 20, 45, 90, 135, 170] if not quick else [5, 10, 45, 170]
    offsets = (
        BASIN_OFFSETS_MM
        if not quick
        else {k: BASIN_OFFSETS_MM[k] for k in ("0", "x10", "x30", "-z300")}
    )
    gain, max_iter = 0.1, 600  # faster gain than the thesis's 0.001, same flow (see docs)
    names = list(offsets)
    grid = {m: np.zeros((len(rots), len(names)), dtype=bool) for m in MODES}
    reasons = {m: [["" for _ in names] for _ in rots] for m in MODES}
    for m in MODES:
        for i, r in enumerate(rots):
            for j, name in enumerate(names):
                T0 = _rot_z(r)
                T0[:3, 3] = np.array(offsets[name], dtype=float) / 1000.0
                tr = servo_lines(
                    T0, lines, lines, m, gain, max_iter, CH2_PLANE_M, CH2_PLANE_M, stop=1e-5
                )
                t_err, r_err = pose_offset(np.eye(4), tr.poses[-1])
                grid[m][i, j] = bool(tr.converged and t_err < 1e-4 and r_err < 0.1)
                reasons[m][i][j] = (
                    tr.stop_reason
                    if tr.stop_reason != "converged" or grid[m][i, j]
                    else "wrong_pose"
                )
    fig, axs = plt.subplots(1, 3, figsize=(11, 3.4))
    for ax, m in zip(axs, MODES, strict=True):
        ax.imshow(grid[m], cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
        ax.set_xticks(range(len(names)), names, rotation=60, fontsize=7)
        ax.set_yticks(range(len(rots)), [str(r) for r in rots])
        ax.set_xlabel("initial translation [mm]")
        ax.set_ylabel("initial rotation about z [deg]")
        ax.set_title(f"L = {m} (green: converged)", fontsize=9)
    fig.tight_layout()
    fig_path = savefig(fig, out / "basin.png")

    def largest(m, prefix):
        ok = [
            abs(float(np.linalg.norm(offsets[n])))
            for j, n in enumerate(names)
            if (n == "0" or n.startswith(prefix)) and grid[m][:, j].all()
        ]
        return max(ok, default=None)

    return {
        "rotations_deg": rots,
        "offsets_mm": offsets,
        "gain": gain,
        "max_iter": max_iter,
        "converged": {m: grid[m].tolist() for m in MODES},
        "stop_reasons": reasons,
        "max_converging_rotation_deg_at_zero_translation": {
            m: max([r for i, r in enumerate(rots) if grid[m][i, 0]], default=None) for m in MODES
        },
        "largest_x_offset_mm_converging_at_all_rotations": {m: largest(m, "x") for m in MODES},
        "largest_backward_offset_mm_converging_at_all_rotations": {
            m: largest(m, "-z") for m in MODES
        },
        "figures": {"basin": fig_path},
    }


#: Appendix A.3 affine map of the non-rigid polygon (our constants; the thesis does not list
#: them): x stretched by 10 %, y sheared by 5 % of x, and the top edge (image y = -0.5 m) pushed
#: 250 mm towards the camera by a z-shear; fixed point: the middle of the bottom edge.
NONRIGID_M = np.array([[1.10, 0.0, 0.0], [0.05, 1.0, 0.0], [0.0, 0.25, 1.0]])


def nonrigid_polygon() -> tuple[np.ndarray, np.ndarray]:
    """(rest corners (4, 3), deformed corners (4, 3)) of the ch. 2.6 polygon, metres."""
    P = square_polygon(1.0, 1.5)
    o = np.array([0.0, 0.5, 1.5])
    return P, affine_deformation(P, NONRIGID_M, o)


def _poly_lines(P: np.ndarray) -> np.ndarray:
    return np.stack([P, np.roll(P, -1, axis=0)], axis=1)


def exp_nonrigid(out: Path, quick: bool) -> dict:
    P0, P1 = nonrigid_polygon()
    lines0, lines1 = _poly_lines(P0), _poly_lines(P1)
    T0 = _rot_z(5.0)
    max_iter = 3000 if not quick else 1500
    res: dict = {
        "max_vertex_displacement_mm": float(1000 * np.linalg.norm(P1 - P0, axis=1).max()),
        "affine_matrix": NONRIGID_M,
        "gain": GAIN,
        "max_iter": max_iter,
        "modes": {},
    }
    curves, figs = {}, {}
    for mode in MODES:
        tr = servo_lines(
            T0, lines0, lines1, mode, GAIN, max_iter, None, None, stop=STOP, stop_change=1e-9
        )
        xy_f, _ = project_points(tr.poses[-1], P1)
        xy_r, _ = project_points(np.eye(4), P0)
        xy_i, _ = project_points(T0, P1)
        res["modes"][mode] = {
            "stop_reason": tr.stop_reason,
            "iterations": tr.n_iter,
            "initial_mean_abs_error": float(tr.mean_abs_error[0]),
            "final_mean_abs_error": float(tr.mean_abs_error[-1]),
            "initial_corner_error_px": float(
                THESIS_F_PX * np.linalg.norm(xy_i - xy_r, axis=1).mean()
            ),
            "final_corner_error_px": float(
                THESIS_F_PX * np.linalg.norm(xy_f - xy_r, axis=1).mean()
            ),
        }
        curves[mode] = tr.mean_abs_error
        if mode == "current":
            figs["image_current"] = _plot_lines(
                out / "image_current.png",
                f"ch2 non-rigid polygon, L=current, {tr.n_iter} it.",
                {
                    "reference": (np.eye(4), lines0, "g"),
                    "initial (deformed)": (T0, lines1, "r"),
                    "final": (tr.poses[-1], lines1, "b"),
                },
            )
            figs["velocity_current"] = plot_twists(
                tr.twists, out / "velocity_current.png", "ch2 non-rigid polygon, L=current"
            )
    figs["error"] = plot_curves(
        curves,
        out / "error.png",
        "ch2 non-rigid polygon: mean |s - s*|",
        "mean |s - s*|",
        logy=True,
    )
    res["figures"] = figs
    return res


def run(out_dir: Path, quick: bool = False) -> dict:
    """Run every ch. 2 experiment; figures and results.json under ``out_dir``/ch2."""
    out = Path(out_dir) / "ch2"
    results = {
        "rigid": exp_rigid(out / "rigid", quick),
        "rigid_general": exp_rigid_general(out / "rigid_general", quick),
        "gain_sweep": exp_gain_sweep(out / "gain_sweep", quick),
        "basin": exp_basin(out / "basin", quick),
        "nonrigid": exp_nonrigid(out / "nonrigid", quick),
    }
    for name, r in results.items():
        write_json(out / name / "results.json", r)
    write_json(out / "results.json", results)
    return results
