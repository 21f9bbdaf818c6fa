"""Free-flying 6-DoF camera, analytic deformations and a servo loop for the thesis experiments.

Pure numpy (no MuJoCo, no Rerun): the same controllers that drive the MuJoCo arm drive this
camera, ``T_world_cam <- T_world_cam @ se3_exp(v dt)``.
"""

from lapservo.kinematic.camera import THESIS_F_PX, FreeCamera, project_points
from lapservo.kinematic.deform import (
    add_pixel_noise,
    affine_deformation,
    gaussian_bump_z,
    nearest_vertices,
    region_displacement,
    rigid_transform,
)
from lapservo.kinematic.objects import (
    CH2_PLANE_M,
    CH3_TRIANGLE_0,
    CH3_TRIANGLE_1,
    CH3_TRIANGLE_2,
    ch2_lines_m,
    square_polygon,
    thesis_grid,
)
from lapservo.kinematic.servo import ServoTrace, run_servo

__all__ = [
    "CH2_PLANE_M",
    "CH3_TRIANGLE_0",
    "CH3_TRIANGLE_1",
    "CH3_TRIANGLE_2",
    "THESIS_F_PX",
    "FreeCamera",
    "ServoTrace",
    "add_pixel_noise",
    "affine_deformation",
    "ch2_lines_m",
    "gaussian_bump_z",
    "nearest_vertices",
    "project_points",
    "region_displacement",
    "rigid_transform",
    "run_servo",
    "square_polygon",
    "thesis_grid",
]
