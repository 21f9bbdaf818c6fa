"""Property tests (Hypothesis): every feature's interaction matrix against finite differences of
the feature itself, on drawn geometry. A virtual camera moves by a tiny twist along each of the
six axes, the points are re-projected and the feature re-measured (tests/core/fd.py).

Derandomized with modest example counts: the same examples on every run, the fast tier stays
fast (a few seconds for the file)."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from lapservo.features.lines import (
    line_error,
    line_features,
    line_interaction_matrix,
    plane_through_points,
    wrap_angle,
)
from lapservo.features.moments import (
    moment_anisotropy,
    moment_interaction_matrix,
    plane_from_points,
    polygon_moments,
    triangle_moment_features,
    triangle_moment_interaction_matrix,
)
from lapservo.features.points import point_interaction_matrix
from tests.core.fd import fd_jacobian

PROPS = settings(max_examples=25, deadline=None, derandomize=True)

#: A point in front of the camera: normalized (x, y) in the view, depth 5-30 cm.
_coord = st.floats(-0.6, 0.6, allow_nan=False)
_depth = st.floats(0.05, 0.30, allow_nan=False)


@st.composite
def points_cam(draw, n: int) -> np.ndarray:
    """(n, 3) camera-frame points (m) in front of the camera and inside a 62 deg view."""
    rows = [(draw(_coord), draw(_coord), draw(_depth)) for _ in range(n)]
    return np.array([[x * z, y * z, z] for x, y, z in rows])


def _project(P: np.ndarray) -> np.ndarray:
    return P[:, :2] / P[:, 2:3]


def _assert_rows_close(L: np.ndarray, L_fd: np.ndarray, rtol: float) -> None:
    """Each row within rtol of its own scale (a small row, e.g. the area's, is held to its own
    size, not to the largest row's)."""
    for k, (row, row_fd) in enumerate(zip(L, L_fd, strict=True)):
        scale = max(float(np.abs(row_fd).max()), 1e-9)
        err = float(np.abs(row - row_fd).max()) / scale
        assert err < rtol, f"row {k}: relative error {err:.3g}\nL  = {row}\nfd = {row_fd}"


@PROPS
@given(P=points_cam(4))
def test_point_interaction_matrix_is_the_derivative_of_the_projection(P):
    L = point_interaction_matrix(_project(P), P[:, 2])
    L_fd = fd_jacobian(lambda Q: _project(Q).reshape(-1), P)
    _assert_rows_close(L, L_fd, 1e-6)


@PROPS
@given(P=points_cam(3))
def test_line_interaction_matrix_is_the_derivative_of_rho_theta(P):
    """The line through P0, P1, with the plane through all three points (any plane that holds
    the line gives the same matrix)."""
    X1, X2 = P[0], P[1]
    N = np.cross(X1, X2)
    assume(np.hypot(N[0], N[1]) > 1e-3)  # the line does not pass near the optical centre
    plane = plane_through_points(P) if np.linalg.matrix_rank(P - P.mean(0), 1e-6) == 2 else None
    assume(plane is not None and abs(plane[3]) > 1e-3)  # the plane misses the optical centre
    rho, theta = line_features(X1, X2)
    L = line_interaction_matrix(rho, theta, plane)

    def feat(Q):
        return np.array(line_features(Q[0], Q[1]))

    L_fd = fd_jacobian(feat, P, wrap=lambda d: np.array([d[0], wrap_angle(d[1])]))
    _assert_rows_close(L, L_fd, 1e-5)


@PROPS
@given(P=points_cam(3), swap=st.booleans())
def test_a_line_and_its_reversed_twin_are_the_same_line(P, swap):
    """Swapping the points gives (-rho, theta + pi): the wrapped error between the two is 0."""
    N = np.cross(P[0], P[1])
    assume(np.hypot(N[0], N[1]) > 1e-3)
    s = np.array(line_features(P[0], P[1]))
    s_rev = np.array(line_features(P[1], P[0]))
    assert abs(s_rev[0] + s[0]) < 1e-12
    assert abs(wrap_angle(s_rev[1] - s[1] - np.pi)) < 1e-12
    e = line_error(s if swap else s_rev, s if swap else s_rev)
    assert np.array_equal(e, np.zeros(2))


def _triangle_ok(P: np.ndarray) -> bool:
    xy = _project(P)
    a2 = (xy[1, 0] - xy[0, 0]) * (xy[2, 1] - xy[0, 1]) - (xy[2, 0] - xy[0, 0]) * (xy[1, 1] - xy[0, 1])
    return abs(a2) / 2 > 5e-3


@PROPS
@given(P=points_cam(3))
def test_triangle_moment_matrix_is_the_derivative_of_area_centroid_and_orientation(P):
    assume(_triangle_ok(P))
    xy = _project(P)
    assume(moment_anisotropy(polygon_moments(xy, 2)) > 1e-2)  # alpha well defined
    plane = plane_from_points(P)
    L = triangle_moment_interaction_matrix(xy, plane)

    def feat(Q):
        return triangle_moment_features(_project(Q))

    def wrap(d):  # alpha is defined modulo pi
        d = d.copy()
        d[3] = (d[3] + np.pi / 2) % np.pi - np.pi / 2
        return d

    L_fd = fd_jacobian(feat, P, wrap=wrap)
    _assert_rows_close(L, L_fd, 1e-4)


@PROPS
@given(P=points_cam(3), ij=st.sampled_from([(0, 0), (1, 0), (0, 1), (1, 1), (2, 0), (0, 2), (2, 1)]))
def test_every_moment_row_is_the_derivative_of_that_moment(P, ij):
    assume(_triangle_ok(P))
    i, j = ij
    xy = _project(P)
    m = polygon_moments(xy, i + j + 1)
    L = moment_interaction_matrix(m, i, j, plane_from_points(P))
    L_fd = fd_jacobian(lambda Q: np.array([polygon_moments(_project(Q), i + j)[i, j]]), P)
    _assert_rows_close(L[None, :], L_fd, 1e-5)


@PROPS
@given(P=points_cam(4), shift=st.integers(0, 3), reverse=st.booleans())
def test_polygon_moments_do_not_depend_on_the_vertex_order(P, shift, reverse):
    """A convex quadrilateral (the points sorted by angle about their mean) traversed from any
    vertex, either way round, has the same moments; m00 is its shoelace area."""
    xy = _project(P)
    c = xy.mean(axis=0)
    xy = xy[np.argsort(np.arctan2(xy[:, 1] - c[1], xy[:, 0] - c[0]))]
    x, y = xy[:, 0], xy[:, 1]
    area = 0.5 * abs(float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))
    assume(area > 5e-3)
    m = polygon_moments(xy, 3)
    other = np.roll(xy, shift, axis=0)
    other = other[::-1] if reverse else other
    assert np.allclose(polygon_moments(other, 3), m, rtol=1e-10, atol=1e-15)
    assert abs(m[0, 0] - area) < 1e-12
