"""Interaction matrices against finite differences on randomized cases (1e-6 relative)."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.features import (
    line_features,
    line_interaction_matrix,
    plane_from_points,
    plane_through_points,
    point_interaction_matrix,
    polygon_moments,
    triangle_moment_features,
    triangle_moment_interaction_matrix,
    triangle_point_features,
    triangle_point_interaction_matrices,
    wrap_angle,
)
from tests.core.fd import assert_close_rel, fd_jacobian

RNG_SEEDS = range(20)


def random_points(rng, n, zmin=0.5, zmax=3.0, spread=0.6):
    Z = rng.uniform(zmin, zmax, n)
    xy = rng.uniform(-spread, spread, (n, 2))
    return np.column_stack([xy * Z[:, None], Z])


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_point_matrix_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    P = random_points(rng, 5)
    L = point_interaction_matrix(P[:, :2] / P[:, 2:], P[:, 2])
    assert L.shape == (10, 6)
    L_fd = fd_jacobian(lambda Q: (Q[:, :2] / Q[:, 2:]).reshape(-1), P)
    assert_close_rel(L, L_fd)


def test_point_matrix_row_order_and_known_values():
    L = point_interaction_matrix(np.array([[0.0, 0.0], [0.1, -0.2]]), np.array([2.0, 1.0]))
    np.testing.assert_allclose(L[0], [-0.5, 0, 0, 0, -1, 0])
    np.testing.assert_allclose(L[1], [0, -0.5, 0, 1, 0, 0])
    np.testing.assert_allclose(L[2], [-1, 0, 0.1, -0.02, -1.01, -0.2])
    np.testing.assert_allclose(L[3], [0, -1, -0.2, 1.04, 0.02, -0.1])


@pytest.mark.parametrize(
    "bad", [np.array([1.0, 0.0]), np.array([1.0, -2.0]), np.array([1.0, np.nan])]
)
def test_point_matrix_rejects_bad_depths(bad):
    with pytest.raises(ValueError, match="Z must be finite and > 0"):
        point_interaction_matrix(np.zeros((2, 2)), bad)


def test_point_matrix_rejects_nan_coordinates_and_bad_shapes():
    with pytest.raises(ValueError, match="non-finite"):
        point_interaction_matrix(np.array([[np.nan, 0.0]]), np.array([1.0]))
    with pytest.raises(ValueError, match="shape"):
        point_interaction_matrix(np.zeros((2, 3)), np.ones(2))


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_line_matrix_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    X1, X2, X3 = random_points(rng, 3)

    def feat(Q):
        return np.array(line_features(Q[0], Q[1]))

    rho, theta = line_features(X1, X2)
    L_fd = fd_jacobian(feat, np.vstack([X1, X2]), wrap=lambda d: np.array([d[0], wrap_angle(d[1])]))
    # Any plane containing the line gives the same matrix.
    for X_extra in (X3, X1 + np.array([0.3, -0.2, 0.5])):
        plane = plane_through_points(np.vstack([X1, X2, X_extra]))
        L = line_interaction_matrix(rho, theta, plane)
        assert L.shape == (2, 6)
        assert_close_rel(L, L_fd)


def test_line_features_convention():
    # Horizontal image line y = 0.25 at Z = 2 -> normal (0, +-1).
    rho, theta = line_features(np.array([-1.0, 0.5, 2.0]), np.array([1.0, 0.5, 2.0]))
    assert abs(rho * np.sin(theta) - 0.25) < 1e-12 and abs(np.cos(theta)) < 1e-12
    rho2, theta2 = line_features(np.array([1.0, 0.5, 2.0]), np.array([-1.0, 0.5, 2.0]))
    assert abs(rho2 + rho) < 1e-12 and abs(wrap_angle(theta2 - theta - np.pi)) < 1e-12


def test_line_errors():
    with pytest.raises(ValueError, match="D = 0"):
        line_interaction_matrix(0.1, 0.2, [1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="in front"):
        line_features([0, 0, -1.0], [1, 0, 2.0])
    with pytest.raises(ValueError, match="degenerate"):
        line_features([0.1, 0.2, 1.0], [0.2, 0.4, 2.0])


def test_polygon_moments_closed_form_against_known_shapes():
    # Unit square [0,1]^2: m_ij = 1/((i+1)(j+1)).
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    m = polygon_moments(sq, 4)
    for i in range(5):
        for j in range(5 - i):
            assert m[i, j] == pytest.approx(1.0 / ((i + 1) * (j + 1)), rel=1e-12)
    # Either vertex order gives the same region moments.
    np.testing.assert_allclose(polygon_moments(sq[::-1], 4), m, rtol=1e-12)
    # Triangle (0,0),(1,0),(0,1): m_ij = i! j! / (i+j+2)!.
    from math import factorial

    tri = np.array([[0, 0], [1, 0], [0, 1]], dtype=float)
    mt = polygon_moments(tri, 3)
    for i in range(4):
        for j in range(4 - i):
            assert mt[i, j] == pytest.approx(factorial(i) * factorial(j) / factorial(i + j + 2))


def test_polygon_moments_against_pixel_sampling():
    rng = np.random.default_rng(3)
    poly = np.array([[0.1, 0.2], [0.9, 0.1], [0.7, 0.8], [0.3, 0.95], [0.05, 0.6]])
    m = polygon_moments(poly, 2)
    # Monte Carlo over the unit square with a point-in-polygon test (independent check).
    from matplotlib.path import Path

    pts = rng.uniform(0, 1, (400_000, 2))
    inside = Path(poly).contains_points(pts)
    for i, j in [(0, 0), (1, 0), (0, 1), (1, 1), (2, 0), (0, 2)]:
        mc = np.mean(inside * pts[:, 0] ** i * pts[:, 1] ** j)
        assert abs(mc - m[i, j]) < 3e-3


def test_degenerate_polygons_raise():
    with pytest.raises(ValueError, match="degenerate"):
        polygon_moments(np.array([[0, 0], [1, 1], [2, 2]], dtype=float), 2)
    with pytest.raises(ValueError, match="at least 3"):
        polygon_moments(np.zeros((2, 2)), 1)
    with pytest.raises(ValueError, match="degenerate"):
        triangle_moment_features(np.array([[0, 0], [0, 0], [1, 0]], dtype=float))


def _moment_feat(Q):
    return triangle_moment_features(Q[:, :2] / Q[:, 2:])


@pytest.mark.parametrize("seed", RNG_SEEDS)
def test_triangle_moment_matrix_matches_finite_differences(seed):
    rng = np.random.default_rng(100 + seed)
    P = random_points(rng, 3, spread=0.4)
    xy = P[:, :2] / P[:, 2:]
    plane = plane_from_points(P)
    # The plane reproduces the depths.
    np.testing.assert_allclose(
        1.0 / (plane[0] * xy[:, 0] + plane[1] * xy[:, 1] + plane[2]), P[:, 2]
    )
    L = triangle_moment_interaction_matrix(xy, plane)
    assert L.shape == (4, 6)
    L_fd = fd_jacobian(
        _moment_feat, P, h=1e-6, wrap=lambda d: np.r_[d[:3], wrap_angle(2 * d[3]) / 2]
    )
    assert_close_rel(L, L_fd, rtol=1e-6)


def test_area_matrix_closed_form():
    P = np.array([[0.1, 0.0, 2.0], [0.3, 0.1, 2.2], [0.0, 0.25, 1.9]])
    xy = P[:, :2] / P[:, 2:]
    A, B, C = plane_from_points(P)
    a, xg, yg, _ = triangle_moment_features(xy)
    iZg = A * xg + B * yg + C
    expect = [-a * A, -a * B, a * (3 * iZg - C), 3 * a * yg, -3 * a * xg, 0.0]
    np.testing.assert_allclose(
        triangle_moment_interaction_matrix(xy, (A, B, C))[0], expect, atol=1e-14
    )


@pytest.mark.parametrize("seed", range(5))
def test_triangle_point_matrices_vectorized_match_finite_differences(seed):
    rng = np.random.default_rng(200 + seed)
    P = random_points(rng, 10)
    faces = np.array([[0, 1, 2], [2, 1, 3], [4, 5, 6], [7, 8, 9], [0, 5, 9]])
    xy = P[:, :2] / P[:, 2:]
    feats = triangle_point_features(xy, faces)
    Ls = triangle_point_interaction_matrices(xy, P[:, 2], faces)
    assert feats.shape == (5, 6) and Ls.shape == (5, 6, 6)
    L_fd = fd_jacobian(lambda Q: triangle_point_features(Q[:, :2] / Q[:, 2:], faces).reshape(-1), P)
    assert_close_rel(Ls.reshape(-1, 6), L_fd)


def test_triangle_point_features_reject_bad_faces():
    with pytest.raises(ValueError, match="allowed"):
        triangle_point_features(np.zeros((3, 2)), np.array([[0, 1, 3]]))
    with pytest.raises(ValueError, match="integer"):
        triangle_point_features(np.zeros((3, 2)), np.array([[0.0, 1.0, 2.0]]))
