"""Visual features and their interaction matrices (pure numpy).

All quantities use the OpenCV camera frame and normalized image coordinates; camera twists are
(vx, vy, vz, wx, wy, wz) in the camera frame and ``ds/dt = L v`` (docs/method.md conventions).
Inputs are validated: non-finite values, zero areas, planes behind the camera and moment orders
above MAX_ORDER are a ValueError naming the argument (docs/method.md, "Hardened math").
"""

from lapservo.features.lines import (
    line_error,
    line_features,
    line_interaction_matrix,
    plane_through_points,
    wrap_angle,
)
from lapservo.features.moments import (
    ISOTROPY_TOL,
    MAX_ORDER,
    MIN_AREA,
    moment_anisotropy,
    moment_features_from_moments,
    moment_features_interaction_matrix,
    moment_interaction_matrix,
    plane_from_points,
    polygon_moments,
    triangle_alpha_defined,
    triangle_moment_features,
    triangle_moment_interaction_matrix,
)
from lapservo.features.points import (
    point_interaction_matrices,
    point_interaction_matrix,
    triangle_point_features,
    triangle_point_interaction_matrices,
)

__all__ = [
    "ISOTROPY_TOL",
    "MAX_ORDER",
    "MIN_AREA",
    "line_error",
    "line_features",
    "line_interaction_matrix",
    "moment_anisotropy",
    "moment_features_from_moments",
    "moment_features_interaction_matrix",
    "moment_interaction_matrix",
    "plane_from_points",
    "plane_through_points",
    "point_interaction_matrices",
    "point_interaction_matrix",
    "polygon_moments",
    "triangle_alpha_defined",
    "triangle_moment_features",
    "triangle_moment_interaction_matrix",
    "triangle_point_features",
    "triangle_point_interaction_matrices",
    "wrap_angle",
]
