"""The thesis's simulated objects (ch. 2-5) as points, lines and triangle meshes, in metres.

Coordinates are in the reference camera frame (OpenCV axes: x right, y down, z forward) for the
ch. 2-3 objects, which the thesis places in front of a camera "aligned with the world marker";
the ch. 4-5 grid lies in its own z = 0 plane and is viewed from +z.
"""

from __future__ import annotations

import numpy as np

from lapservo.geometry import grid_mesh

#: Ch. 2.5: the four lines' endpoints on the plane X + Y + Z = 20 mm (thesis, in millimetres).
CH2_LINE_POINTS_MM = np.array(
    [
        [[3.0, 3.0, 14.0], [4.0, 6.0, 10.0]],
        [[4.0, 6.0, 10.0], [-2.0, 2.0, 20.0]],
        [[-2.0, 2.0, 20.0], [-2.0, -2.0, 24.0]],
        [[-2.0, -2.0, 24.0], [3.0, 3.0, 14.0]],
    ]
)
#: The plane (A, B, C, D) of ``A X + B Y + C Z + D = 0`` (metres) holding the ch. 2 lines.
CH2_PLANE_M = np.array([1.0, 1.0, 1.0, -0.020])

#: Ch. 3.6.2: the thesis's two triangles (Matlab p0, p1), metres, plane Z = 2 m.
CH3_TRIANGLE_0 = np.array([[3.0, 3.0, 2.0], [3.0, -3.0, 2.0], [-3.0, -3.0, 2.0]])
CH3_TRIANGLE_1 = np.array([[3.0, 6.0, 2.0], [3.0, 0.0, 2.0], [-3.0, 0.0, 2.0]])
#: Our third triangle for the three-triangle test (the thesis does not list it): the
#: complement of p1 in the rectangle x in [-3, 3], y in [0, 6].
CH3_TRIANGLE_2 = np.array([[-3.0, 0.0, 2.0], [-3.0, 6.0, 2.0], [3.0, 6.0, 2.0]])


def ch2_lines_m() -> np.ndarray:
    """(4, 2, 3) endpoints of the four ch. 2 lines in metres (reference camera frame)."""
    return CH2_LINE_POINTS_MM / 1000.0


def square_polygon(side_m: float = 1.0, depth_m: float = 1.5) -> np.ndarray:
    """(4, 3) corners of a fronto-parallel square at ``depth_m`` (ch. 2.6 non-rigid polygon).

    Order: top-left, top-right, bottom-right, bottom-left in the image (y down).
    """
    h = side_m / 2.0
    return np.array([[-h, -h, depth_m], [h, -h, depth_m], [h, h, depth_m], [-h, h, depth_m]])


def thesis_grid(n: int = 11, side_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Ch. 4-5 square grid: n x n vertices (121), 2 (n-1)^2 triangles (200), in its z = 0 plane."""
    return grid_mesh(n, side_m)
