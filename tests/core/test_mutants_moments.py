"""Behaviour of lapservo.features.moments that its mutants changed unseen (docs/reliability.md,
"Mutation testing"): every refusal at its exact bound and in its exact words, the region check
mu20 + mu02 > 0 on arrays built to fall on either side of it, the anisotropy of regions whose
value is known in closed form, and the alpha row at exact isotropy and at a tie with its
tolerance."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.features.moments import (
    MIN_AREA,
    moment_anisotropy,
    moment_features_from_moments,
    moment_features_interaction_matrix,
    moment_interaction_matrix,
    plane_from_points,
    polygon_moments,
    triangle_alpha_defined,
)

PLANE = np.array([0.1, -0.2, 2.0])  # 1/Z = A x + B y + C, in front near the origin


def _rot(xy, a):
    c, s = np.cos(a), np.sin(a)
    return np.asarray(xy, float) @ np.array([[c, s], [-s, c]])


# ---------------------------------------------------------------- polygons

def test_a_polygons_area_bound_is_strict_and_its_message_exact():
    ok = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 3e-18]])  # area 1.5e-18
    assert polygon_moments(ok, 0)[0, 0] == pytest.approx(1.5e-18)
    at = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2e-18]])  # area exactly MIN_AREA
    assert 1.0 * 2e-18 / 2.0 == MIN_AREA
    with pytest.raises(ValueError, match="must enclose an area > 1e-18, got area 1e-18 "):
        polygon_moments(at, 0)
    small = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.6e-18]])  # area 0.8e-18
    with pytest.raises(ValueError, match=r"^degenerate polygon: xy must enclose an area > "
                       r"1e-18, got area 8e-19 \(vertices collinear or repeated\)"):
        polygon_moments(small, 0)


def test_a_polygon_needs_three_vertices_and_an_integer_order():
    with pytest.raises(ValueError, match="^a polygon needs at least 3 vertices, got 1$"):
        polygon_moments(np.array([[0.0, 0.0]]), 2)
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    for bad in ("two", None, 2.5, True):
        with pytest.raises(ValueError, match=r"^order must be an integer in \[0, 20\]"):
            polygon_moments(tri, bad)


# ---------------------------------------------------------------- moments arrays

def _m(m00=2.0, m10=1.2, m01=1.4, m11=0.9, m20=0.6, m02=1.2):
    m = np.zeros((3, 3))
    m[0, 0], m[1, 0], m[0, 1], m[1, 1], m[2, 0], m[0, 2] = m00, m10, m01, m11, m20, m02
    return m


def test_moments_arrays_are_refused_with_their_shape_order_and_area():
    with pytest.raises(ValueError, match=r"^m must be a square \(order\+1, order\+1\) moments "
                       r"array as polygon_moments returns, got shape \(3, 4\)$"):
        moment_anisotropy(np.ones((3, 4)))
    with pytest.raises(ValueError, match="^m must hold moments of order >= 2, got order 1$"):
        moment_anisotropy(np.ones((2, 2)))
    at = _m(m00=MIN_AREA, m10=0.0, m01=0.0, m20=1.0, m02=1.0)  # the area exactly at the bound
    with pytest.raises(ValueError, match=r"^m\[0, 0\] \(the area\) must be > 1e-18 \(a region of "
                       r"positive area\), got 1e-18$"):
        moment_anisotropy(at)
    with pytest.raises(ValueError, match=r"got -1$"):
        moment_anisotropy(_m(m00=-1.0, m10=5.0, m01=7.0))
    with pytest.raises(ValueError, match=r"^m: need moments of order >= 3 for L_m11, have 2$"):
        moment_interaction_matrix(polygon_moments(np.array([[0, 0], [1, 0], [0, 1.0]]), 2),
                                  1, 1, PLANE)


def test_the_region_check_falls_where_mu20_plus_mu02_does():
    """Arrays on either side of mu20 + mu02 = 0 (m00 = 2, m10 = 1.2, m01 = 1.4: the squared
    centroid terms are 0.72 and 0.98), each chosen so that a formula with a wrong sign, power
    or index lands on the other side."""
    for m20, m02 in ((0.6, 1.2), (3.0, 1.2)):  # valid: 0.5 and 2.5
        m = _m(m20=m20, m02=m02)
        assert 0.0 <= moment_anisotropy(m) and np.isfinite(moment_features_from_moments(m)).all()
    bad = _m(m11=0.1, m20=0.5, m02=0.6)  # mu20 + mu02 = -0.22 - 0.38
    with pytest.raises(ValueError, match=r"^m is not the moments of a region: mu20 \+ mu02 = "
                       r"-0\.6 must be > 0 \(or the region is too small for its distance from "
                       r"the origin: rounding\)$"):
        moment_anisotropy(bad)
    with pytest.raises(ValueError, match="is not the moments of a region"):  # order 2 checked
        moment_features_from_moments(bad)
    with pytest.raises(ValueError, match="mu20 \\+ mu02 = 0 must be > 0"):  # 0 is not > 0
        moment_anisotropy(_m(m10=0.0, m01=0.0, m20=0.0, m02=0.0))


def test_the_anisotropy_of_a_rectangle_in_any_orientation():
    """A rectangle a x b: ((a^2 - b^2) / (a^2 + b^2))^2, whatever its rotation."""
    rect = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    for ang in (0.0, np.radians(30.0), 1.0):
        m = polygon_moments(_rot(rect, ang) + [0.3, -0.2], 2)
        assert moment_anisotropy(m) == pytest.approx(0.36, rel=1e-12)


# ---------------------------------------------------------------- the alpha row

def test_alpha_is_defined_at_a_tie_with_its_tolerance():
    tri = np.array([[0.0, 0.0], [1.0, 0.1], [0.2, 0.7]])
    r = moment_anisotropy(polygon_moments(tri, 2))
    assert triangle_alpha_defined(tri, isotropy_tol=r)  # >=: defined at the tie
    assert not triangle_alpha_defined(tri, isotropy_tol=np.nextafter(r, 1.0))
    m = polygon_moments(tri, 3)
    assert np.abs(moment_features_interaction_matrix(m, PLANE, isotropy_tol=r)[3]).max() > 0
    assert not moment_features_interaction_matrix(m, PLANE, np.nextafter(r, 1.0))[3].any()


def test_an_exactly_isotropic_region_gets_a_zero_alpha_row_even_with_no_tolerance():
    sq = np.array([[-0.25, -0.25], [0.25, -0.25], [0.25, 0.25], [-0.25, 0.25]])
    m = polygon_moments(sq, 3)
    assert m[2, 0] == m[0, 2] and m[1, 1] == 0.0 and m[1, 0] == 0.0  # exact isotropy
    L = moment_features_interaction_matrix(m, PLANE, isotropy_tol=0.0)
    assert np.isfinite(L).all() and not L[3].any()


def test_the_isotropy_tolerance_is_a_fraction():
    m = polygon_moments(np.array([[0.0, 0.0], [1.0, 0.1], [0.2, 0.7]]), 3)
    L = moment_features_interaction_matrix(m, PLANE, isotropy_tol=1.0)  # allowed: alpha off
    assert not L[3].any()
    for bad in (1.5, 5.0, -0.1, np.nan):
        with pytest.raises(ValueError, match=r"^isotropy_tol must be in \[0, 1\], got"):
            moment_features_interaction_matrix(m, PLANE, isotropy_tol=bad)


# ---------------------------------------------------------------- plane_from_points

def test_plane_points_are_refused_with_their_shape_and_depth():
    for bad in (np.ones((2, 3)), np.ones((4, 2)), np.ones(3)):
        with pytest.raises(ValueError, match=r"^P_cam: need \(N>=3, 3\) camera-frame points, "
                           r"got \("):
            plane_from_points(bad)
    front = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 1.0], [0.0, 0.1, 1.2]])
    for z in (0.0, -1.0, np.inf):
        P = front.copy()
        P[1, 2] = z
        with pytest.raises(ValueError, match=r"^P_cam: plane points must be finite and in front "
                           r"of the camera \(Z > 0\)$"):
            plane_from_points(P)
    edge_on = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 2.0], [0.2, 0.0, 3.0]])  # y = 0: a line
    with pytest.raises(ValueError, match="^P_cam: plane points project onto a line: plane seen "
                       "edge-on or degenerate$"):
        plane_from_points(edge_on)
    A, B, C = plane_from_points(front)
    for X, Y, Z in front:
        assert A * X / Z + B * Y / Z + C == pytest.approx(1.0 / Z)
