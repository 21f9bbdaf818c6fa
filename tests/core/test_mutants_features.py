"""Line features and their checks (lapservo.features.lines) that the mutants surviving
scripts/mutation.sh showed no test pinned (docs/reliability.md, "Mutation testing")."""

from __future__ import annotations

import re

import numpy as np
import pytest

from lapservo.features.lines import line_error, line_interaction_matrix, plane_through_points


def test_planes_with_one_or_two_zero_normal_components_are_planes():
    for plane in ((0.0, 1.0, 0.0, 1.0), (1.0, 0.0, 0.0, 1.0), (0.0, 0.0, 1.0, -0.2)):
        assert np.isfinite(line_interaction_matrix(0.1, 0.3, plane)).all()
    with pytest.raises(ValueError, match="^" + re.escape(
            "plane (A, B, C, D) has a zero normal (A, B, C) = 0: not a plane") + "$"):
        line_interaction_matrix(0.1, 0.3, (0.0, 0.0, 0.0, 1.0))


def test_the_plane_may_pass_as_close_as_1e_12_to_the_optical_centre():
    assert np.isfinite(line_interaction_matrix(0.1, 0.3, (0.0, 0.0, 1.0, 1e-12))).all()
    with pytest.raises(ValueError, match="^" + re.escape(
            "plane (A, B, C, D) passes through the optical centre (D = 0): choose another plane "
            "containing the line (allowed: |D| >= 1e-12)") + "$"):
        line_interaction_matrix(0.1, 0.3, (0.0, 0.0, 1.0, 9e-13))


def test_line_errors_wrap_every_theta_of_several_lines_and_name_a_bad_desired_one():
    s = np.array([0.1, 3.0, 0.2, -3.0, 0.3, 0.5])
    s_star = np.array([0.0, -3.0, 0.0, 3.0, 0.0, 0.4])
    np.testing.assert_allclose(line_error(s, s_star),
                               [0.1, 6.0 - 2 * np.pi, 0.2, 2 * np.pi - 6.0, 0.3, 0.1], atol=1e-12)
    with pytest.raises(ValueError, match="^" + re.escape(
            "s_star (desired line features) must be finite (no NaN or inf), got [nan,")):
        line_error(s, s_star * np.nan)


def test_plane_through_points_refuses_too_few_or_flat_input_by_its_shape():
    for P in (np.zeros((3, 2)), np.zeros((2, 3)), np.zeros(9)):
        with pytest.raises(ValueError, match="^" + re.escape(
                f"P: need (N>=3, 3) points for a plane, got {P.shape}") + "$"):
            plane_through_points(P)
    with pytest.raises(ValueError, match="^points are collinear: no unique plane$"):
        plane_through_points([[0.0, 0, 0], [1, 1, 1], [2, 2, 2]])


def test_the_collinearity_test_is_relative_to_the_spread_of_the_points():
    """Points 100 m apart, 1e-11 m off their line: collinear at that scale. Points 0.1 m apart,
    1.5e-12 m off: a plane (the tolerance is 1e-12 m below a spread of 1 m)."""
    far = np.array([[0.0, 0, 1], [100.0, 0, 1], [50.0, 1e-11, 1]])
    with pytest.raises(ValueError, match="collinear"):
        plane_through_points(far)
    c = np.array([[0.0, 0, 1], [0.1, 0, 1], [0.05, 0, 1]])
    d = 1.5e-12 / np.linalg.svd(np.array([[0, 0], [0, 0], [0, 1.0]]) - [0, 1 / 3])[1][0]
    near = c + np.array([[0, 0, 0], [0, 0, 0], [0, d, 0]])
    s1 = np.linalg.svd(near - near.mean(0), compute_uv=False)[1]
    assert 1e-12 < s1 < 2e-12
    n = plane_through_points(near)
    assert abs(abs(n[2]) - 1.0) < 1e-6  # the plane z = 1


def test_a_spread_exactly_at_the_collinearity_tolerance_is_still_a_plane():
    """The refusal is strictly below 1e-12 max(1, s0): four centred points on two axes whose
    second singular value is exactly 1e-12 (found by stepping b one ulp at a time) give the
    plane z = 0."""
    b = 1e-12 / np.sqrt(2.0)
    for _ in range(64):
        P = np.array([[0.5, 0, 0], [-0.5, 0, 0], [0, b, 0], [0, -b, 0]])
        s1 = np.linalg.svd(P, compute_uv=False)[1]
        if s1 == 1e-12:
            break
        b = np.nextafter(b, np.inf if s1 < 1e-12 else -np.inf)
    else:
        pytest.skip(f"this LAPACK gives no exact tie near b = {b!r}")
    n = plane_through_points(P)
    assert abs(abs(n[2]) - 1.0) < 1e-9 and abs(n[3]) < 1e-15
    with pytest.raises(ValueError, match="collinear"):
        plane_through_points(P * np.array([1.0, 0.5, 1.0]))  # half the spread: refused


def test_line_points_are_3_vectors_in_front_of_the_camera_named_in_the_refusal():
    from lapservo.features.lines import line_features

    X1, X2 = np.array([0.1, 0.0, 0.5]), np.array([0.0, 0.1, 0.6])
    ref = line_features(X1, X2)
    assert line_features(X1[None, :], X2[:, None]) == ref  # a row or a column is a 3-vector
    with pytest.raises(ValueError, match="^" + re.escape("X2 (line point) must have shape (3,), got (2,)") + "$"):
        line_features(X1, X2[:2])
    with pytest.raises(ValueError, match="^" + re.escape("X1 (line point) must have shape (3,), got (4,)") + "$"):
        line_features(np.zeros(4), X2)
    for a, b, zs in ((X1 * [1, 1, 0], X2, "0.0, 0.6"), (X1, X2 * [1, 1, 0], "0.5, 0.0")):
        with pytest.raises(ValueError, match="^" + re.escape(
                f"line points must be in front of the camera (Z > 0), got Z = {zs}") + "$"):
            line_features(a, b)


def test_a_line_through_the_optical_centre_is_degenerate_at_any_scale():
    """The tolerance on the image normal is relative to |X1| |X2| (above 1 m^2)."""
    from lapservo.features.lines import line_features

    with pytest.raises(ValueError, match="^degenerate line: both points project to the same "
                                         "image point$"):
        line_features([0.1, 0.1, 1.0], [0.2, 0.2, 2.0])
    far1, far2 = np.array([0.0, 0.0, 100.0]), np.array([1e-13, 0.0, 200.0])
    with pytest.raises(ValueError, match="degenerate line"):  # |N| = 2e-11 < 1e-12 * 2e4
        line_features(far1, far2)
    with pytest.raises(ValueError, match="degenerate line"):  # one point far: the product counts
        line_features([0.0, 0.0, 0.5], [1e-11, 0.0, 1e3])
    rho, theta = line_features([0.0, 0.0, 1.0], [1.5e-12, 0.0, 1.0])  # |N| = 1.5e-12 > 1e-12
    assert np.isfinite([rho, theta]).all()


def test_an_image_normal_of_exactly_the_tolerance_is_a_line():
    from lapservo.features.lines import line_features

    rho, theta = line_features([0.0, 0.0, 1.0], [1e-12, 0.0, 1.0])  # |N| = 1e-12 exactly
    assert theta == pytest.approx(np.pi / 2) and rho == 0.0
