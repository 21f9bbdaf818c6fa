"""Thesis ch. 5: Algorithm 1, the trajectory-following weighted least-squares correction.

For every sample gamma(s) of a reference camera path (10 Hz): the reference image im0 of the
undeformed mesh seen from gamma(s), per-vertex interaction matrices there, triangle weights; then
the servo loop (at most ``max_iter`` = 100 iterations): image of the deformed mesh from the current
pose, weighted LS correction ``dc = -W^+ (IM - IM0)`` (eq. 5.20-5.22, 5.38-5.40, sign per
docs/method.md conventions), ``T <- T @ se3_exp(dc)``. Stop test (ours; the thesis's line 25 is the LS
residual, which a deformation keeps away from zero): the correction moves the weighted image by
less than ``eps_px`` = 0.01 px RMS. Each sample starts from gamma(s) (Algorithm 1, line 7).

Objects: the 11 x 11 grid with the ch. 4 hill (straight path, weights 1 vs 4 on the hill top),
and a procedural liver (lapservo.scene.liver, 12,226 vertices like the thesis's) with the
"linear" 6 mm and "non-linear" 22 mm deformations of its superior medial part, the lower posterior
part pinned, on a straight and a circular path, weights 1 vs 1..5, with and without noise.
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from lapservo.control import (
    combine_weights,
    thesis_weights,
    weighted_ls_correction_mesh,
)
from lapservo.features import point_interaction_matrices
from lapservo.geometry import se3_exp, se3_log, triangle_areas_2d
from lapservo.kinematic import (
    THESIS_F_PX,
    add_pixel_noise,
    project_points,
)
from lapservo.replicate._common import (
    draw_segments,
    image_axes,
    mesh_edges,
    plot_camera_paths,
    plot_curves,
    pose_offset,
    savefig,
    write_json,
)
from lapservo.replicate.ch5_scenes import (  # noqa: F401 - re-exported
    LINEAR_MM,
    LIVER_CIRCLE_R_M,
    LIVER_HEIGHT_M,
    LIVER_STRAIGHT_HALF_M,
    NONLINEAR_MM,
    NONLINEAR_VERTICES_OF_12226,
    Scene5,
    bump_scene,
    circle_path,
    front_facing,
    liver_scene,
    straight_path,
)

MAX_ITER = 100
EPS_PX = 0.01
RATE_HZ = 10.0
#: Image noise of the noisy runs (thesis: randn added to the image coordinates; we read it as
#: sigma = 1 px).
NOISE_PX = 1.0


def algorithm1(
    scene: Scene5,
    path: np.ndarray,
    weights: str,
    *,
    sigma_px: float = 0.0,
    seed: int = 0,
    max_iter: int = MAX_ITER,
    eps_px: float = EPS_PX,
    V_current: np.ndarray | None = None,
    jacobian: str = "current",
) -> dict:
    """Run Algorithm 1 along ``path`` (S, 4, 4); returns per-sample arrays and the corrected path.

    weights: ``"uniform"`` (all 1, thesis test 1), ``"roi4"`` (4 on the region, 1 elsewhere: the
    thesis's hill-top test), ``"graded"`` (1..5 growing with the triangle's deformation: the
    thesis's liver test 2) or ``"a47"`` (eq. A.47 in px^2 plus a floor of 1 px^2, computed at
    gamma(s)). ``V_current`` overrides the deformed vertices (e.g. a rigidly moved object).
    """
    rng = np.random.default_rng(seed)
    V, F = scene.V, scene.F
    V_cur = scene.V_def if V_current is None else V_current
    S = path.shape[0]
    out = {
        k: np.zeros(S)
        for k in (
            "iterations",
            "err_before_px",
            "err_after_px",
            "roi_before_px",
            "roi_after_px",
            "corr_mm",
            "corr_deg",
        )
    }
    out["converged"] = np.zeros(S, dtype=bool)
    out["diverged"] = np.zeros(S, dtype=bool)
    corrected = np.empty_like(path)
    dcs = np.zeros((S, 6))
    roi_v = np.zeros(V.shape[0], dtype=bool)
    roi_v[F[scene.roi].ravel()] = True
    t0 = time.perf_counter()
    n_solves = 0
    for i, T_ref in enumerate(path):
        vis = front_facing(V, F, T_ref[:3, 3])
        xy0, Z0 = project_points(T_ref, V)
        L0 = point_interaction_matrices(xy0, Z0)
        w = np.where(vis, _sample_weights(scene, weights, T_ref, xy0, V_cur), 0.0)
        used_v = np.zeros(V.shape[0], dtype=bool)
        used_v[F[vis].ravel()] = True
        roi_used = used_v & roi_v
        xy_true, _ = project_points(T_ref, V_cur)
        err0 = THESIS_F_PX * np.linalg.norm(xy_true - xy0, axis=1)
        out["err_before_px"][i] = err0[used_v].mean()
        out["roi_before_px"][i] = err0[roi_used].mean() if roi_used.any() else np.nan
        T, it, conv, out["diverged"][i] = _servo_sample(
            T_ref, V_cur, F, xy0, L0, w, used_v, rng, sigma_px, max_iter, eps_px, jacobian
        )
        n_solves += it
        xy_true, _ = project_points(T, V_cur)
        err1 = THESIS_F_PX * np.linalg.norm(xy_true - xy0, axis=1)
        out["err_after_px"][i] = err1[used_v].mean()
        out["roi_after_px"][i] = err1[roi_used].mean() if roi_used.any() else np.nan
        out["iterations"][i] = it
        out["converged"][i] = conv
        tm, rd = pose_offset(T_ref, T)
        out["corr_mm"][i], out["corr_deg"][i] = 1000.0 * tm, rd
        corrected[i] = T
        dcs[i] = se3_log(np.linalg.inv(T_ref) @ T)
    elapsed = time.perf_counter() - t0
    out["corrected"] = corrected
    out["correction_twists"] = dcs
    out["solves_per_s"] = n_solves / max(elapsed, 1e-9)
    out["samples_per_s"] = S / max(elapsed, 1e-9)
    return out


def _sample_weights(
    scene: Scene5, weights: str, T_ref: np.ndarray, xy0: np.ndarray, V_cur: np.ndarray
) -> np.ndarray:
    """(T,) triangle weights of one sample (see :func:`algorithm1`), before visibility."""
    F, d = scene.F, scene.deformation_m
    if weights == "uniform":
        return np.ones(F.shape[0])
    if weights == "roi4":
        return np.where(scene.roi, 4.0, 1.0)
    if weights == "graded":
        return 1.0 + 4.0 * d / max(float(d.max()), 1e-12)
    if weights == "a47":
        xy_d, _ = project_points(T_ref, V_cur)
        a0 = np.abs(triangle_areas_2d(xy0, F))
        a = np.abs(triangle_areas_2d(xy_d, F))
        return combine_weights(thesis_weights(a, a0, area_scale=THESIS_F_PX**2), floor=1.0)
    raise ValueError(f"unknown weights {weights!r}: uniform, roi4, graded or a47")


def _servo_sample(
    T_ref: np.ndarray,
    V_cur: np.ndarray,
    F: np.ndarray,
    xy0: np.ndarray,
    L0: np.ndarray,
    w: np.ndarray,
    used_v: np.ndarray,
    rng: np.random.Generator,
    sigma_px: float,
    max_iter: int,
    eps_px: float,
    jacobian: str,
) -> tuple[np.ndarray, int, bool, bool]:
    """The servo loop of one sample from gamma(s) = ``T_ref`` (4, 4): weighted LS corrections
    until the weighted image moves by less than ``eps_px``. Returns the corrected pose, the
    iterations (= LS solves), converged, diverged (then the pose is ``T_ref``)."""
    T = T_ref.copy()
    it = 0
    while it < max_iter:
        try:
            xy, Z = project_points(T, V_cur)
        except ValueError:  # the correction ran behind the object: keep gamma(s)
            return T_ref.copy(), it, False, True
        xy = add_pixel_noise(xy, sigma_px, THESIS_F_PX, rng)
        if jacobian == "reference":
            L = L0
        else:
            L = point_interaction_matrices(xy, Z)
            if jacobian == "mean":
                L = 0.5 * (L + L0)
        corr = weighted_ls_correction_mesh(L, xy - xy0, F, w)
        T = T @ se3_exp(corr.dc)
        it += 1
        if not np.isfinite(T).all() or np.linalg.norm(T[:3, 3] - T_ref[:3, 3]) > 1e3:
            return T_ref.copy(), it, False, True
        step = THESIS_F_PX * np.sqrt(np.mean(np.sum((L[used_v] @ corr.dc) ** 2, axis=1)))
        if step < eps_px:
            return T, it, True, False
    return T, it, False, False


def _summary(r: dict) -> dict:
    return {
        "samples": int(r["iterations"].size),
        "mean_iterations": float(r["iterations"].mean()),
        "max_iterations": int(r["iterations"].max()),
        "fraction_converged": float(r["converged"].mean()),
        "fraction_diverged": float(r["diverged"].mean()),
        "err_before_px": float(r["err_before_px"].mean()),
        "err_after_px": float(r["err_after_px"].mean()),
        "roi_before_px": float(np.nanmean(r["roi_before_px"])),
        "roi_after_px": float(np.nanmean(r["roi_after_px"])),
        "mean_correction_mm": float(r["corr_mm"].mean()),
        "max_correction_mm": float(r["corr_mm"].max()),
        "mean_correction_deg": float(r["corr_deg"].mean()),
        "samples_per_s": float(r["samples_per_s"]),
        "solves_per_s": float(r["solves_per_s"]),
    }


def _plot_view(path: Path, title: str, scene: Scene5, T_ref, T_corr):
    fig, ax = plt.subplots(figsize=(4.5, 4.2))
    vis = front_facing(scene.V, scene.F, T_ref[:3, 3])
    edges = mesh_edges(scene.F[vis & scene.roi])
    for T, P, c, lab in (
        (T_ref, scene.V, "r", "reference"),
        (T_ref, scene.V_def, "0.6", "deformed, from gamma(s)"),
        (T_corr, scene.V_def, "g", "deformed, corrected"),
    ):
        xy, _ = project_points(T, P)
        draw_segments(ax, xy * THESIS_F_PX, edges, c, lab, lw=0.5)
    image_axes(ax, title + " (region of interest)")
    fig.tight_layout()
    return savefig(fig, path)


def experiment(
    out: Path,
    scene: Scene5,
    path: np.ndarray,
    weight_sets: tuple[str, ...],
    sigma_px: float = 0.0,
    label: str = "",
    jacobian: str = "current",
) -> dict:
    res: dict = {
        "object": scene.name,
        "n_vertices": scene.V.shape[0],
        "n_triangles": scene.F.shape[0],
        "n_roi_triangles": int(scene.roi.sum()),
        "max_deformation_mm": float(1000 * np.linalg.norm(scene.V_def - scene.V, axis=1).max()),
        "samples": path.shape[0],
        "noise_px": sigma_px,
        "jacobian": jacobian,
        "weights": {},
    }
    runs = {}
    for ws in weight_sets:
        r = algorithm1(scene, path, ws, sigma_px=sigma_px, jacobian=jacobian)
        runs[ws] = r
        res["weights"][ws] = _summary(r)
    figs = {}
    paths3d = {"reference": path[:, :3, 3]}
    paths3d.update({f"corrected ({ws})": r["corrected"][:, :3, 3] for ws, r in runs.items()})
    figs["camera_paths"] = plot_camera_paths(
        paths3d, out / "camera_paths.png", f"ch5 {label}: camera paths", points=scene.V_def
    )
    curves = {}
    for ws, r in runs.items():
        curves[f"{ws}: region, after"] = r["roi_after_px"]
    first = next(iter(runs.values()))
    curves["region, at gamma(s)"] = first["roi_before_px"]
    figs["roi_error"] = plot_curves(
        curves,
        out / "roi_error.png",
        f"ch5 {label}: region-of-interest error per sample",
        "mean vertex error [px]",
        xlabel="trajectory sample",
    )
    fig, axs = plt.subplots(1, 2, figsize=(8, 3))
    for ws, r in runs.items():
        dc = r["correction_twists"]
        axs[0].plot(1000 * np.linalg.norm(dc[:, :3], axis=1), label=ws)
        axs[1].plot(np.degrees(np.linalg.norm(dc[:, 3:], axis=1)), label=ws)
    axs[0].set_ylabel("|correction translation| [mm]")
    axs[1].set_ylabel("|correction rotation| [deg]")
    for ax in axs:
        ax.set_xlabel("trajectory sample")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(f"ch5 {label}: camera correction per sample", fontsize=9)
    fig.tight_layout()
    figs["corrections"] = savefig(fig, out / "corrections.png")
    mid = path.shape[0] // 2
    last_ws = weight_sets[-1]
    figs["image_mid"] = _plot_view(
        out / "image_mid.png",
        f"ch5 {label}, {last_ws}, sample {mid}",
        scene,
        path[mid],
        runs[last_ws]["corrected"][mid],
    )
    res["figures"] = figs
    return res


def exp_rigid_translation(scene: Scene5, path: np.ndarray) -> dict:
    """A rigid translation d of the object must be compensated by a camera translation d."""
    d = np.array([0.005, -0.003, 0.004])
    r = algorithm1(scene, path, "uniform", V_current=scene.V + d)
    expected = path[:, :3, 3] + d
    pos_err = np.linalg.norm(r["corrected"][:, :3, 3] - expected, axis=1)
    rot_err = [pose_offset(a, b)[1] for a, b in zip(path, r["corrected"], strict=True)]
    return {
        "object": scene.name,
        "translation_m": d,
        "max_position_error_m": float(pos_err.max()),
        "max_rotation_error_deg": float(np.max(rot_err)),
        "mean_iterations": float(r["iterations"].mean()),
        "err_after_px": float(r["err_after_px"].max()),
    }


def run(out_dir: Path, quick: bool = False) -> dict:
    """Run every ch. 5 experiment; figures and results.json under ``out_dir``/ch5."""
    out = Path(out_dir) / "ch5"
    n_line = 11 if quick else 51  # 1 s / 5 s of path at 10 Hz
    n_circle = 16 if quick else 126  # theta step 0.4 / 0.05 rad
    n_liver = 2000 if quick else 12226
    bump = bump_scene()
    bump_path = straight_path(0.4, 1.5, n_line)
    results = {
        "bump_straight": experiment(
            out / "bump_straight",
            bump,
            bump_path,
            ("uniform", "roi4", "a47"),
            label="bump, straight",
        ),
        "bump_straight_reference_jacobian": experiment(
            out / "bump_straight_reference_jacobian",
            bump,
            bump_path,
            ("uniform", "roi4"),
            label="bump, straight, L at gamma(s)",
            jacobian="reference",
        ),
        "rigid_translation": exp_rigid_translation(bump, bump_path),
    }
    lin = liver_scene("linear", n_liver)
    non = liver_scene("nonlinear", n_liver)
    lp = straight_path(LIVER_STRAIGHT_HALF_M, LIVER_HEIGHT_M, n_line)
    cp = circle_path(LIVER_CIRCLE_R_M, LIVER_HEIGHT_M, n_circle)
    ws = ("uniform", "graded")
    results["liver_linear_straight"] = experiment(
        out / "liver_linear_straight", lin, lp, ws, label="liver 6 mm, straight"
    )
    results["liver_nonlinear_straight"] = experiment(
        out / "liver_nonlinear_straight", non, lp, ws, label="liver 22 mm, straight"
    )
    results["liver_nonlinear_circle"] = experiment(
        out / "liver_nonlinear_circle", non, cp, ws, label="liver 22 mm, circle"
    )
    # Noisy samples never meet the 0.01 px stop and run all 100 iterations: every other sample
    # of the circle (theta step 0.1) keeps the whole run within its time budget.
    results["liver_nonlinear_circle_noise"] = experiment(
        out / "liver_nonlinear_circle_noise",
        non,
        cp[::2],
        ws,
        sigma_px=NOISE_PX,
        label=f"liver 22 mm, circle, {NOISE_PX:g} px noise",
    )
    results["liver_rigid_translation"] = exp_rigid_translation(non, lp)
    for name, r in results.items():
        write_json(out / name / "results.json", r)
    write_json(out / "results.json", results)
    return results
