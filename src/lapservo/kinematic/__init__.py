"""Free-flying 6-DoF camera, analytic deformations and a servo loop for the thesis experiments.

Pure numpy (no MuJoCo, no Rerun): the same controllers that drive the MuJoCo arm drive this
camera, ``T_world_cam <- T_world_cam @ se3_exp(v dt)``.

The names load lazily on first use (PEP 562, :mod:`lapservo._lazy`).
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.kinematic.camera": ["FreeCamera", "THESIS_F_PX", "project_points"],
    "lapservo.kinematic.deform": [
        "add_pixel_noise", "affine_deformation", "gaussian_bump_z", "nearest_vertices",
        "region_displacement", "rigid_transform",
    ],
    "lapservo.kinematic.objects": [
        "CH2_PLANE_M", "CH3_TRIANGLE_0", "CH3_TRIANGLE_1", "CH3_TRIANGLE_2", "ch2_lines_m",
        "square_polygon", "thesis_grid",
    ],
    "lapservo.kinematic.servo": ["ServoTrace", "run_servo"],
})
