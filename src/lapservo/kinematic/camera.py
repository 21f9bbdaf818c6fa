"""A free-flying 6-DoF camera (the thesis's simulated camera), pure numpy.

The pose ``T_world_cam`` (4, 4) uses OpenCV axes (x right, y down, z forward). A body twist
``v = (vx, vy, vz, wx, wy, wz)`` [m/s, rad/s] in the camera frame moves it by the SE(3)
exponential: ``T_world_cam <- T_world_cam @ se3_exp(v * dt)`` (docs/method.md conventions).
"""

from __future__ import annotations

import numpy as np

from lapservo.camera import world_to_camera
from lapservo.geometry import se3_exp

#: Focal length used throughout the thesis's simulations (ch. 2-5: "f = 1500"), pixels.
THESIS_F_PX = 1500.0


def project_points(
    T_world_cam: np.ndarray, P_world: np.ndarray, min_depth_m: float = 1e-9
) -> tuple[np.ndarray, np.ndarray]:
    """Project world points into a pinhole camera at ``T_world_cam``.

    Args:
        T_world_cam: (4, 4) camera pose, OpenCV axes.
        P_world: (N, 3) points in metres (world frame).
        min_depth_m: points with depth at or below this raise.

    Returns:
        xy: (N, 2) normalized coordinates (X/Z, Y/Z); Z: (N,) depths in metres.

    Raises:
        ValueError: a point is at or behind the camera plane (indices in the message).
    """
    P_cam = world_to_camera(T_world_cam, np.asarray(P_world, dtype=float).reshape(-1, 3))
    Z = P_cam[:, 2]
    bad = ~(Z > min_depth_m)
    if bad.any():
        idx = np.flatnonzero(bad)
        raise ValueError(
            f"{idx.size} point(s) at or behind the camera plane (Z <= {min_depth_m} m), "
            f"indices {idx[:10].tolist()}"
        )
    return P_cam[:, :2] / Z[:, None], Z


class FreeCamera:
    """Kinematic camera integrated with the SE(3) exponential; keeps its pose history.

    Args:
        T_world_cam: (4, 4) initial pose (OpenCV axes).
        f_px: focal length in pixels, used only to convert normalized errors to pixels
            (default: the thesis's 1500 px).
    """

    def __init__(self, T_world_cam: np.ndarray, f_px: float = THESIS_F_PX) -> None:
        T = np.asarray(T_world_cam, dtype=float)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError(f"T_world_cam must be a finite (4, 4) transform, got shape {T.shape}")
        if not f_px > 0:
            raise ValueError(f"f_px must be > 0 pixels, got {f_px}")
        self.T_world_cam = T.copy()
        self.f_px = float(f_px)
        self.path: list[np.ndarray] = [self.T_world_cam.copy()]

    def step(self, twist_cam: np.ndarray, dt_s: float) -> np.ndarray:
        """Move by the body twist (6,) [m/s, rad/s] for ``dt_s`` seconds; return the new pose."""
        v = np.asarray(twist_cam, dtype=float).reshape(6)
        if not np.isfinite(v).all():
            raise ValueError(f"camera twist must be finite, got {v}")
        self.T_world_cam = self.T_world_cam @ se3_exp(v * float(dt_s))
        self.path.append(self.T_world_cam.copy())
        return self.T_world_cam

    def observe(self, P_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points -> normalized xy (N, 2) and depths Z (N,) [m]."""
        return project_points(self.T_world_cam, P_world)

    @property
    def positions_m(self) -> np.ndarray:
        """(K, 3) camera centres along the recorded path, metres (world frame)."""
        return np.array([T[:3, 3] for T in self.path])
