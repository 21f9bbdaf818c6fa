"""Thesis ch. 2's line servo: (rho, theta) features of 3-D lines, their interaction matrices and
the IBVS loop on them, with the figure helpers of the experiments.

Features are (rho, theta) per line in normalized coordinates; a line's interaction matrix uses
the object plane when given, otherwise a plane built from the 3-D line itself.
:mod:`lapservo.replicate.ch2` re-exports these names.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from lapservo.control import ibvs_twist, select_interaction
from lapservo.features import line_error, line_features, line_interaction_matrix
from lapservo.geometry import make_T, se3_inv, so3_exp
from lapservo.kinematic import (
    THESIS_F_PX,
    project_points,
    run_servo,
)
from lapservo.replicate._common import (
    draw_segments,
    image_axes,
    savefig,
)

MODES = ("current", "desired", "mean")
#: Thesis 2.5: lambda = 0.001, stop when the mean feature difference < 0.01.
GAIN = 0.001
STOP = 0.01


def _plane_in_cam(T_world_cam: np.ndarray, plane_world: np.ndarray) -> np.ndarray:
    """Plane (A, B, C, D) in world -> the same plane in camera coordinates."""
    n, d = plane_world[:3], plane_world[3]
    R, t = T_world_cam[:3, :3], T_world_cam[:3, 3]
    n_c = R.T @ n
    return np.concatenate([n_c, [d + n @ t]])

def _line_plane(X1: np.ndarray, X2: np.ndarray) -> np.ndarray:
    """A plane (A, B, C, D) containing the 3-D line X1-X2 and not the optical centre."""
    d = X2 - X1
    m = np.cross(X1, d)  # normal of the interpretation plane (through the centre)
    n = np.cross(d, m)  # the plane containing the line, perpendicular to the interpretation plane
    n /= np.linalg.norm(n)
    return np.concatenate([n, [-n @ X1]])

def line_state(
    T_world_cam: np.ndarray, lines_world: np.ndarray, plane_world: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray]:
    """(2K,) features [rho1, theta1, ...] and (2K, 6) interaction matrix of K 3-D lines."""
    T_cam_world = se3_inv(T_world_cam)
    s, L = [], []
    plane_c = None if plane_world is None else _plane_in_cam(T_world_cam, plane_world)
    for X1w, X2w in lines_world:
        X1 = T_cam_world[:3, :3] @ X1w + T_cam_world[:3, 3]
        X2 = T_cam_world[:3, :3] @ X2w + T_cam_world[:3, 3]
        rho, theta = line_features(X1, X2)
        pl = plane_c if plane_c is not None else _line_plane(X1, X2)
        s += [rho, theta]
        L.append(line_interaction_matrix(rho, theta, pl))
    return np.array(s), np.vstack(L)

def servo_lines(
    T0: np.ndarray,
    lines_ref: np.ndarray,
    lines_cur: np.ndarray,
    mode: str,
    gain: float,
    max_iter: int,
    plane_ref: np.ndarray | None,
    plane_cur: np.ndarray | None,
    stop: float | None = STOP,
    stop_change: float | None = None,
    T_ref: np.ndarray | None = None,
):
    """Line IBVS from pose T0 towards the view of ``lines_ref`` from ``T_ref`` (default identity)."""
    T_ref = np.eye(4) if T_ref is None else T_ref
    s_star, L_star = line_state(T_ref, lines_ref, plane_ref)

    def controller(T, k):
        s, L_cur = line_state(T, lines_cur, plane_cur)
        e = line_error(s, s_star)
        L = select_interaction(L_cur, L_star, mode)
        return ibvs_twist(e, L, gain), e, {"err_mean_abs": float(np.mean(np.abs(e)))}

    return run_servo(
        T0,
        controller,
        dt_s=1.0,
        max_iter=max_iter,
        stop_mean_abs_error=stop,
        stop_mean_abs_change=stop_change,
        f_px=THESIS_F_PX,
    )

def _segments_px(T: np.ndarray, lines: np.ndarray) -> np.ndarray:
    P = lines.reshape(-1, 3)
    xy, _ = project_points(T, P)
    return xy * THESIS_F_PX

def _plot_lines(path: Path, title: str, views: dict[str, tuple[np.ndarray, np.ndarray, str]]):
    fig, ax = plt.subplots(figsize=(4.5, 4))
    for label, (T, lines, color) in views.items():
        uv = _segments_px(T, lines)
        edges = np.arange(uv.shape[0]).reshape(-1, 2)
        draw_segments(ax, uv, edges, color, label)
    image_axes(ax, title)
    fig.tight_layout()
    return savefig(fig, path)

def _rot_z(deg: float) -> np.ndarray:
    return make_T(so3_exp(np.array([0.0, 0.0, np.radians(deg)])))
