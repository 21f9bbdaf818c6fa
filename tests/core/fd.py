"""Finite-difference helper: move a virtual camera by a tiny twist and re-measure a feature."""

from __future__ import annotations

import numpy as np

from lapservo.geometry import se3_exp, se3_inv


def move_points(P_cam: np.ndarray, twist: np.ndarray, h: float) -> np.ndarray:
    """Points (N, 3) expressed in the camera frame after the camera moved by exp(twist * h)."""
    T = se3_inv(se3_exp(np.asarray(twist) * h))
    return P_cam @ T[:3, :3].T + T[:3, 3]


def fd_jacobian(feature, P_cam: np.ndarray, h: float = 1e-6, wrap=None) -> np.ndarray:
    """Central-difference (k, 6) Jacobian of ``feature(P_cam) -> (k,)`` w.r.t. the camera twist."""
    cols = []
    for i in range(6):
        e = np.zeros(6)
        e[i] = 1.0
        d = feature(move_points(P_cam, e, h)) - feature(move_points(P_cam, e, -h))
        if wrap is not None:
            d = wrap(d)
        cols.append(d / (2 * h))
    return np.column_stack(cols)


def assert_close_rel(L: np.ndarray, L_fd: np.ndarray, rtol: float = 1e-6) -> None:
    scale = max(1.0, float(np.abs(L_fd).max()))
    err = float(np.abs(L - L_fd).max()) / scale
    assert err < rtol, f"relative error {err:.3g} >= {rtol}\nL=\n{L}\nfd=\n{L_fd}"
