"""Example: the pure-numpy core on a free camera (no MuJoCo): servo a view of a deforming mesh.

    python scripts/example_free_camera.py --steps 60

A camera 10 cm above a 8 cm grid of the thesis's kind; the grid gets a bump; the ch. 5 weighted
least-squares controller with eq. A.47 weights moves the camera to keep the view of the bump.
"""

from __future__ import annotations

import argparse

import numpy as np

from lapservo.camera import PinholeCamera, world_to_camera
from lapservo.control.servo import ServoConfig, ServoMeasurement, servo_step
from lapservo.geometry import grid_mesh, integrate_twist, look_at, pose_error, triangle_areas_2d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--controller", default="thesis")
    args = ap.parse_args(argv)

    cam = PinholeCamera(320, 240, 45.0)
    V, F = grid_mesh(11, 0.08)
    T_ref = look_at([0.0, 0.0, 0.1], [0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0])
    uv_ref = cam.project(world_to_camera(T_ref, V))
    if np.median(triangle_areas_2d(uv_ref, F)) < 0:  # mesh convention: positive image area
        F = np.ascontiguousarray(F[:, ::-1])
    bump = np.exp(-((V[:, 0] - 0.02) ** 2 + V[:, 1] ** 2) / (2 * 0.012**2))
    V_def = V + np.outer(bump, [0.0, 0.006, 0.012])

    cfg = ServoConfig(name=args.controller, gain=3.0)
    T = T_ref.copy()
    for k in range(args.steps):
        P = world_to_camera(T, V_def)
        P0 = world_to_camera(T_ref, V)
        m = ServoMeasurement(
            uv_px=cam.project(P),
            valid=np.ones(len(V), bool),
            Z_m=P[:, 2],
            uv_ref_px=uv_ref,
            Z_ref_m=P0[:, 2],
            faces=F,
            area_ref_px2=triangle_areas_2d(uv_ref, F),
        )
        out = servo_step(cfg, m, cam)
        T = integrate_twist(T, out.twist, 1.0 / 30.0)
        if k % 15 == 0 or k == args.steps - 1:
            err = np.sqrt(np.mean(np.sum((m.uv_px - uv_ref)[bump > 0.5] ** 2, axis=1)))
            d_m, d_rad = pose_error(T, T_ref)
            print(
                f"step {k:3d}  bump view error {err:6.2f} px  camera moved {d_m * 1e3:5.2f} mm "
                f"{np.degrees(d_rad):4.2f} deg  ({out.case})"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
