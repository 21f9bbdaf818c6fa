"""The surface prediction as feed-forward (``controller.feedforward = "prediction"``). Pure numpy.

The estimator's temporal model predicts the surface one frame ahead (``V_next_world_m``). The
organ's motion over the coming frame moves the ROI's image points by ``sdot_obj`` with the camera
still; the camera twist that cancels it within the trocar's feasible twists ``B_rcm`` (6, 4) is

    v_ff = B_rcm a,   a = argmin |L B_rcm a + sdot_obj|^2

with ``L`` the (2N, 6) point interaction matrix (docs/method.md conventions) of the ROI's
estimated points in the current camera: the moving-target term ``-L^+ de/dt`` of visual servoing
(Chaumette & Hutchinson 2006), the motion the feedback would otherwise only follow after an
error has built up. The feedback then corrects what the prediction misses.
"""

from __future__ import annotations

import numpy as np

from lapservo.camera import world_to_camera
from lapservo.features.points import point_interaction_matrix

#: Fewer ROI points seen in the estimate than this: no feed-forward (zeros).
MIN_POINTS = 4


def prediction_twist(V_world_m: np.ndarray, V_next_world_m: np.ndarray | None,
                     idx: np.ndarray, T_world_cam: np.ndarray, B_rcm: np.ndarray | None,
                     dt_s: float) -> np.ndarray:
    """(6,) camera twist (m/s, rad/s, camera frame) that keeps the points ``idx`` of the
    estimate ``V_world_m`` (M, 3) still in the image while they move to ``V_next_world_m``
    (M, 3) over ``dt_s``; ``B_rcm`` (6, 4) the feasible twists (None: all 6). Zeros without a
    prediction or with fewer than :data:`MIN_POINTS` points in front of the camera."""
    if V_next_world_m is None or len(idx) < MIN_POINTS:
        return np.zeros(6)
    P = world_to_camera(T_world_cam, np.asarray(V_world_m)[idx])
    P_next = world_to_camera(T_world_cam, np.asarray(V_next_world_m)[idx])
    front = (P[:, 2] > 1e-3) & (P_next[:, 2] > 1e-3)
    if int(front.sum()) < MIN_POINTS:
        return np.zeros(6)
    P, P_next = P[front], P_next[front]
    xy, xy_next = P[:, :2] / P[:, 2:], P_next[:, :2] / P_next[:, 2:]
    sdot_obj = ((xy_next - xy) / dt_s).ravel()
    L = point_interaction_matrix(xy, P[:, 2])
    B = np.eye(6) if B_rcm is None else np.asarray(B_rcm, float)
    a = np.linalg.lstsq(L @ B, -sdot_obj, rcond=None)[0]
    return B @ a
