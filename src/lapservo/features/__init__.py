"""Visual features and their interaction matrices (pure numpy).

All quantities use the OpenCV camera frame and normalized image coordinates; camera twists are
(vx, vy, vz, wx, wy, wz) in the camera frame and ``ds/dt = L v`` (docs/method.md conventions).
Inputs are validated: non-finite values, zero areas, planes behind the camera and moment orders
above MAX_ORDER are a ValueError naming the argument (docs/method.md, "Hardened math").

The names load lazily on first use (PEP 562, :mod:`lapservo._lazy`).
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.features.lines": [
        "line_error", "line_features", "line_interaction_matrix", "plane_through_points",
        "wrap_angle",
    ],
    "lapservo.features.moments": [
        "ISOTROPY_TOL", "MAX_ORDER", "MIN_AREA", "moment_anisotropy",
        "moment_features_from_moments", "moment_features_interaction_matrix",
        "moment_interaction_matrix", "plane_from_points", "polygon_moments",
        "triangle_alpha_defined", "triangle_moment_features", "triangle_moment_interaction_matrix",
    ],
    "lapservo.features.points": [
        "point_interaction_matrices", "point_interaction_matrix", "triangle_point_features",
        "triangle_point_interaction_matrices",
    ],
})
