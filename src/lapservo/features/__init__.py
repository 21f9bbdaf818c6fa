"""Visual features and their interaction matrices (pure numpy).

All quantities use the OpenCV camera frame and normalized image coordinates; camera twists are
(vx, vy, vz, wx, wy, wz) in the camera frame and ``ds/dt = L v`` (docs/method.md conventions).
"""

from lapservo.features.lines import (
    line_error,
    line_features,
    line_interaction_matrix,
    plane_through_points,
    wrap_angle,
)
from lapservo.features.moments import (
    moment_features_from_moments,
    moment_features_interaction_matrix,
    moment_interaction_matrix,
    plane_from_points,
    polygon_moments,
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
    "line_error",
    "line_features",
    "line_interaction_matrix",
    "moment_features_from_moments",
    "moment_features_interaction_matrix",
    "moment_interaction_matrix",
    "plane_from_points",
    "plane_through_points",
    "point_interaction_matrices",
    "point_interaction_matrix",
    "polygon_moments",
    "triangle_moment_features",
    "triangle_moment_interaction_matrix",
    "triangle_point_features",
    "triangle_point_interaction_matrices",
    "wrap_angle",
]
