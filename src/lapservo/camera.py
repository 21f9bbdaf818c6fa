"""Pinhole camera model and the OpenCV <-> MuJoCo camera-axis conversion.

Frames (see docs/method.md, conventions):
- OpenCV camera frame ("cv"): x right, y down, z forward along the optical axis. All vision
  math in lapservo uses it.
- MuJoCo camera frame ("mj"): x right, y up, the camera looks along -z.
  ``R_world_cv = R_world_mj @ diag(1, -1, -1)``. This module is the only place that converts.

Units: metres for 3-D points, pixels for (u, v), unitless normalized coordinates x = X/Z, y = Y/Z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Rotation taking MuJoCo camera axes to OpenCV camera axes (its own inverse).
R_MJ_CV = np.diag([1.0, -1.0, -1.0])


def R_world_cv_from_mj(R_world_mj: np.ndarray) -> np.ndarray:
    """Camera orientation in OpenCV axes from a MuJoCo camera orientation (3x3 or (..., 3, 3))."""
    return np.asarray(R_world_mj, dtype=float) @ R_MJ_CV


def R_world_mj_from_cv(R_world_cv: np.ndarray) -> np.ndarray:
    """Inverse of :func:`R_world_cv_from_mj`."""
    return np.asarray(R_world_cv, dtype=float) @ R_MJ_CV


def T_world_cam_from_mujoco(cam_xpos: np.ndarray, cam_xmat: np.ndarray) -> np.ndarray:
    """4x4 pose of the OpenCV camera frame in world from MuJoCo ``data.cam_xpos/cam_xmat`` rows."""
    T = np.eye(4)
    T[:3, :3] = R_world_cv_from_mj(np.asarray(cam_xmat, dtype=float).reshape(3, 3))
    T[:3, 3] = np.asarray(cam_xpos, dtype=float).reshape(3)
    return T


@dataclass(frozen=True)
class PinholeCamera:
    """Ideal pinhole camera with square pixels and the principal point at the image centre.

    Pixel convention (OpenCV's): integer coordinates are pixel *centres*, so the image spans
    [-0.5, W - 0.5] and the centre is ``cx = (W - 1) / 2``, ``cy = (H - 1) / 2``. MuJoCo renders
    pixel column i over [i, i + 1) of its own continuous coordinates; with this principal point a
    projected point falls in the pixel that ``round(u)`` names, which is also where OpenCV's
    trackers sample it (tested against real renders, < 0.25 px).

    Args:
        width, height: image size in pixels.
        fovy_deg: vertical field of view in degrees (MuJoCo's ``fovy``).
    """

    width: int
    height: int
    fovy_deg: float

    def __post_init__(self) -> None:
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(
                f"camera size must be positive pixels, got width={self.width}, height={self.height}"
            )
        if not (0.0 < float(self.fovy_deg) < 180.0):
            raise ValueError(f"fovy_deg must be in (0, 180) degrees, got {self.fovy_deg}")

    @classmethod
    def from_focal(cls, width: int, height: int, f_px: float) -> PinholeCamera:
        """Camera with focal length ``f_px`` (pixels) instead of a field of view."""
        if not f_px > 0:
            raise ValueError(f"focal length must be > 0 px, got {f_px}")
        fovy = 2.0 * np.degrees(np.arctan((height / 2.0) / f_px))
        return cls(width, height, float(fovy))

    @property
    def fy(self) -> float:
        """Vertical focal length in pixels: (H/2) / tan(fovy/2)."""
        return (self.height / 2.0) / np.tan(np.radians(self.fovy_deg) / 2.0)

    @property
    def fx(self) -> float:
        """Horizontal focal length in pixels (square pixels: equal to fy)."""
        return self.fy

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def normalized_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) normalized coordinates -> (..., 2) pixels (u, v)."""
        xy = np.asarray(xy, dtype=float)
        return np.stack([self.fx * xy[..., 0] + self.cx, self.fy * xy[..., 1] + self.cy], axis=-1)

    def pixel_to_normalized(self, uv: np.ndarray) -> np.ndarray:
        """(..., 2) pixels (u, v) -> (..., 2) normalized coordinates."""
        uv = np.asarray(uv, dtype=float)
        return np.stack([(uv[..., 0] - self.cx) / self.fx, (uv[..., 1] - self.cy) / self.fy], -1)

    def in_image(self, uv: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """(..., 2) pixels -> (...,) bool, True inside the image (pixel centres 0..W-1, 0..H-1)
        shrunk by ``margin_px``."""
        uv = np.asarray(uv, dtype=float)
        return (
            (uv[..., 0] >= margin_px)
            & (uv[..., 0] <= self.width - 1 - margin_px)
            & (uv[..., 1] >= margin_px)
            & (uv[..., 1] <= self.height - 1 - margin_px)
        )

    def project(self, P_cam: np.ndarray, min_depth: float = 1e-9) -> np.ndarray:
        """Project (N, 3) camera-frame (OpenCV) points to (N, 2) pixels.

        Raises:
            ValueError: if any point has Z <= ``min_depth`` (at or behind the camera plane) or is
                not finite; the message gives the offending indices.
        """
        return self.normalized_to_pixel(project_normalized(P_cam, min_depth))


def project_normalized(P_cam: np.ndarray, min_depth: float = 1e-9) -> np.ndarray:
    """(N, 3) camera-frame points -> (N, 2) normalized coordinates (X/Z, Y/Z).

    Raises ValueError for points with Z <= ``min_depth`` or non-finite coordinates.
    """
    P = np.asarray(P_cam, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"expected camera-frame points of shape (N, 3), got {P.shape}")
    bad = ~np.isfinite(P).all(axis=1)
    if bad.any():
        raise ValueError(f"non-finite camera-frame points at indices {np.flatnonzero(bad)[:10]}")
    behind = P[:, 2] <= min_depth
    if behind.any():
        idx = np.flatnonzero(behind)
        raise ValueError(
            f"{idx.size} point(s) at or behind the camera plane (Z <= {min_depth} m), "
            f"indices {idx[:10].tolist()}, Z = {P[idx[:3], 2].tolist()}"
        )
    return P[:, :2] / P[:, 2:3]


def world_to_camera(T_world_cam: np.ndarray, P_world: np.ndarray) -> np.ndarray:
    """(N, 3) world points -> (N, 3) points in the camera frame of pose ``T_world_cam`` (4x4)."""
    T = np.asarray(T_world_cam, dtype=float)
    P = np.asarray(P_world, dtype=float)
    R, t = T[:3, :3], T[:3, 3]
    return (P - t) @ R
