"""Behaviours of the small pure modules that the mutants surviving scripts/mutation.sh showed no
test pinned (docs/reliability.md, "Mutation testing"): the frame metrics, the seed statistics,
the weights, the stacked fusion and the feature input checks. Each test states the behaviour;
none reads a mutant's text."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest

from lapservo.control.fusion import fuse_stacked
from lapservo.control.weights import (
    deformation_ratio_weights,
    floor_weights,
    roi_weights,
    uniform_weights,
)
from lapservo.features._checks import as_faces, as_finite, check_plane_in_front
from lapservo.features.lines import line_error
from lapservo.geometry import se3_exp
from lapservo.loop.frame_metrics import pose_metrics, rms_px, tracked_metrics, view_metrics
from lapservo.sweep.stats import Interval, mean_interval, paired_difference, t975

# ----------------------------------------------------------------------------- frame metrics


def test_rms_px_of_no_points_is_nan_without_a_numpy_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert math.isnan(rms_px(np.zeros((0, 2))))
    assert rms_px(np.array([[3.0, 4.0], [0.0, 0.0]])) == pytest.approx(math.sqrt(12.5))


def test_view_errors_are_differences_not_sums():
    """The reference points are not at the origin: an error is ``true - ref``."""
    uv_ref = np.array([[100.0, 50.0], [200.0, 80.0], [10.0, 10.0]])
    uv_true = uv_ref + np.array([[3.0, 4.0], [0.0, 1.0], [6.0, 8.0]])
    vis = np.ones(3, bool)
    roi = np.array([1, 0, 1], bool)
    v = view_metrics(uv_true, vis, uv_ref, vis, roi)
    assert v["view_error_px"] == pytest.approx(math.sqrt((25 + 1 + 100) / 3))
    assert v["roi_view_error_px"] == pytest.approx(math.sqrt((25 + 100) / 2))
    m = tracked_metrics(uv_true, vis, uv_true, vis, uv_ref, v["_both"], roi)
    assert m["roi_tracked_view_error_px"] == pytest.approx(math.sqrt((25 + 100) / 2))
    assert m["tracker_error_px"] == 0.0 and m["tracker_valid_fraction"] == 1.0


def test_an_empty_tracked_set_gives_nan_shares_without_a_numpy_warning():
    e = np.zeros((0, 2))
    b = np.zeros(0, bool)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = tracked_metrics(e, b, e, b, e, b, b)
    assert all(math.isnan(m[k]) for k in ("roi_tracked_view_error_px", "tracker_error_px",
                                          "tracker_valid_fraction"))


def test_pose_metrics_in_mm_and_deg_under_their_metrics_json_names():
    T_ref = np.eye(4)
    T_cam = se3_exp(np.array([0.003, 0.0, -0.004, 0.0, 0.0, np.radians(10.0)]))
    m = pose_metrics(T_cam, T_ref, 2.5e-4)
    assert set(m) == {"pose_deviation_mm", "pose_deviation_deg", "rcm_error_mm"}
    assert m["rcm_error_mm"] == pytest.approx(0.25, rel=1e-12)
    assert m["pose_deviation_deg"] == pytest.approx(10.0, rel=1e-9)
    d_mm = float(np.linalg.norm(T_cam[:3, 3])) * 1e3
    assert m["pose_deviation_mm"] == pytest.approx(d_mm, rel=1e-12) and 4.5 < d_mm < 5.5


# ----------------------------------------------------------------------------- seed statistics


def test_the_t_table_is_used_up_to_30_degrees_of_freedom():
    assert t975(1) == 12.706 and t975(30) == 2.042
    assert t975(31) == pytest.approx(1.96 + 2.4 / 31) and t975(1000) == pytest.approx(1.9624)
    with pytest.raises(ValueError, match="degrees of freedom must be >= 1, got 0"):
        t975(0)


@pytest.mark.parametrize("lo,hi,excludes", [
    (0.5, 1.5, True), (-1.5, -0.5, True), (0.0, 1.0, False), (-1.0, 0.0, False),
    (-1.0, 0.5, False), (-0.5, 1.0, False), (None, None, False),
])
def test_an_interval_excludes_zero_only_strictly(lo, hi, excludes):
    assert Interval(0.0, lo, hi, 3, 1.0).excludes_zero() is excludes


def test_a_paired_difference_skips_seeds_missing_or_not_finite_on_either_side():
    a = {0: 1.0, 1: None, 2: 3.0, 3: float("nan"), 4: 5.0, 5: 6.0}
    b = {0: 0.0, 1: 1.0, 2: None, 3: 1.0, 4: float("inf"), 5: 5.0, 6: 9.0}
    d = paired_difference(a, b)
    assert d.n == 2 and d.mean == pytest.approx(1.0)  # seeds 0 and 5 only
    assert mean_interval([1, 2, 3]).mean == 2.0 and mean_interval([None, float("nan"), 4.0]).n == 1


# ----------------------------------------------------------------------------- weights


def test_uniform_and_ratio_weights():
    assert uniform_weights(3).tolist() == [1.0, 1.0, 1.0] and uniform_weights(0).size == 0
    # normalized areas (1e-2) with the default min_area: a ratio per triangle
    w = deformation_ratio_weights([0.012, 0.008, 0.01], [0.01, 0.01, 0.01])
    np.testing.assert_allclose(w, [0.2, 0.2, 0.0], rtol=1e-12)
    # a0 exactly at min_area is "degenerate in the reference": weight 0
    assert deformation_ratio_weights([2.0], [1.0], min_area=1.0).tolist() == [0.0]
    assert deformation_ratio_weights([2.0], [1.0], min_area=0.999).tolist() == [1.0]
    with pytest.raises(ValueError, match=r"min_area must be a finite number >= 0, got -1"):
        deformation_ratio_weights([1.0], [1.0], min_area=-1)


def test_roi_weights_accept_zero_paint_and_every_vertex_and_refuse_the_rest():
    F = np.array([[0, 1, 2], [1, 2, 3]])
    paint = [[0.0, 0.0], [3.0, 6.0]]  # (2, 2): flattened to 4 vertices
    np.testing.assert_allclose(roi_weights(F, paint), [1.0, 3.0])
    np.testing.assert_allclose(roi_weights(F, [0.5, 0.5, 0.5, 0.5]), [0.5, 0.5])
    with pytest.raises(ValueError, match="^vertex_paint must be finite and >= 0$"):
        roi_weights(F, [1.0, -0.1, 1.0, 1.0])
    with pytest.raises(ValueError, match="faces reference vertex 4 but vertex_paint has 4 entries"):
        roi_weights(F + 1, [1.0] * 4)


def test_floor_weights_lift_only_what_is_below_the_floor():
    np.testing.assert_allclose(floor_weights([0.0, 0.5, 2.0], 1.0), [1.0, 1.0, 2.0])
    assert floor_weights(np.array([0, 3]), 0.5).dtype == float
    with pytest.raises(ValueError, match="weight floor must be a finite number >= 0, got None"):
        floor_weights([1.0], None)


# ----------------------------------------------------------------------------- stacked fusion


def test_stacked_fusion_weights_rows_and_keeps_its_weights():
    """Two primitives asking for opposite x translations: weight 0 on one follows the other;
    weights (1, 3) follow the least-squares solve of the weighted rows."""
    L1 = np.hstack([-np.eye(2), np.zeros((2, 4))])
    Ls = np.stack([L1, L1])
    es = np.array([[0.1, 0.0], [-0.1, 0.0]])
    r = fuse_stacked(es, Ls, 1.0, weights=[0.0, 1.0])
    np.testing.assert_allclose(r.twist[:2], [-0.1, 0.0], atol=1e-12)
    assert r.weights.tolist() == [0.0, 1.0] and r.twists is None
    r13 = fuse_stacked(es, Ls, 1.0, weights=[1.0, 3.0])
    # L = -I, min ||W (L v + e)||: v_x = (1 * 0.1 + 9 * -0.1) / (1 + 9), the squared weights
    np.testing.assert_allclose(r13.twist[:2], [-0.08, 0.0], atol=1e-12)


def test_stacked_fusion_passes_its_rank_tolerance_on():
    """A direction observed 1e-4 as strongly as the other is kept at the default tolerance and
    dropped at rtol = 1e-3."""
    L = np.zeros((1, 2, 6))
    L[0, 0, 0], L[0, 1, 1] = 1.0, 1e-4
    e = np.array([[0.0, 1e-4]])
    assert fuse_stacked(e, L, 1.0).twist[1] == pytest.approx(-1.0)
    assert fuse_stacked(e, L, 1.0, rtol=1e-3).twist[1] == 0.0


# ----------------------------------------------------------------------------- feature checks


def test_faces_must_be_t_by_3_and_name_the_allowed_index_range():
    with pytest.raises(ValueError, match=re.escape("faces must have shape (T, 3), got (4,)")):
        as_faces(np.array([0, 1, 2, 3]), 4)
    with pytest.raises(ValueError, match=re.escape("faces must have shape (T, 3), got (1, 4)")):
        as_faces(np.array([[0, 1, 2, 3]]), 4)
    with pytest.raises(ValueError, match=re.escape("faces index vertices in [0, 4], allowed [0, 3]")):
        as_faces(np.array([[0, 1, 4]]), 4)


def test_integer_features_give_float_errors():
    """Integer inputs are read as floats: a theta error of 7 rad wraps to 7 - 2 pi, not to an
    integer."""
    e = line_error([0, 4], [0, -3])
    assert e.dtype == float and e[1] == pytest.approx(7 - 2 * np.pi)
    assert as_finite([1, 2], "v").dtype == float
    with pytest.raises(ValueError, match=r"^v must be a numeric array, got 'ab'$"):
        as_finite("ab", "v")


def test_a_plane_through_a_vertex_ray_is_refused_and_the_message_lists_the_first_three():
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]])
    assert check_plane_in_front(np.array([-0.1, 0.0, 1.0]), xy[:3]).tolist() == [1.0, 0.9, 0.8]
    with pytest.raises(ValueError, match=r"got 1/Z = \[0\.0\] at vertex \[0\]$"):
        check_plane_in_front(np.array([1.0, 0.0, 0.0]), xy[:1])  # 1/Z = 0: at infinity
    with pytest.raises(ValueError, match=r"1/Z = \[-0\.5, -1\.5, -2\.5\] at vertex \[1, 2, 3, 4\]$"):
        check_plane_in_front(np.array([-1.0, 0.0, 0.5]), xy)
    many = np.column_stack([np.arange(1.0, 13.0), np.zeros(12)])
    with pytest.raises(ValueError, match=re.escape("at vertex [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]")):
        check_plane_in_front(np.array([-1.0, 0.0, 0.0]), many)


def test_the_fusions_refuse_bad_shapes_and_values_with_a_message_naming_them():
    L = np.zeros((2, 2, 6))
    e = np.zeros((2, 2))
    cases = [
        ((np.zeros(2), L), "need errors (P, k) and Ls (P, k, 6); got (2,) and (2, 2, 6)"),
        ((e, np.zeros((2, 2))), "need errors (P, k) and Ls (P, k, 6); got (2, 2) and (2, 2)"),
        ((e, np.zeros((2, 3, 6))), "got (2, 2) and (2, 3, 6)"),
        ((e, np.zeros((2, 2, 5))), "got (2, 2) and (2, 2, 5)"),
        ((np.full((2, 2), np.nan), L), "errors must be finite (no NaN or inf)"),
        ((e, np.full((2, 2, 6), np.inf)), "Ls (interaction matrices) must be finite (no NaN or inf)"),
    ]
    for args, msg in cases:
        with pytest.raises(ValueError, match=re.escape(msg) + "$"):
            fuse_stacked(*args, 1.0)
    with pytest.raises(ValueError, match=re.escape("weights must have shape (2,), got (3,)")):
        fuse_stacked(np.zeros((2, 3)), np.zeros((2, 3, 6)), 1.0, weights=[1.0, 1.0, 1.0])
    for w in ([1.0, -1.0], [1.0, np.nan]):
        with pytest.raises(ValueError, match="^weights must be finite and >= 0$"):
            fuse_stacked(e, L, 1.0, weights=w)
    r = fuse_stacked(e, L, 1.0, weights=[[1.0], [2.0]])  # a column of weights is flattened
    assert r.weights.tolist() == [1.0, 2.0]


def test_intervals_of_0_1_2_and_3_values():
    none = mean_interval([])
    assert math.isnan(none.mean) and math.isnan(none.std) and none.n == 0 and none.reason == "n=0"
    assert none.fmt() == "nan (n=0)"
    one = mean_interval([4.0])
    assert one.n == 1 and one.mean == 4.0 and math.isnan(one.std) and one.lo is None
    assert one.fmt() == "4.00 (n=1, no interval below 3)"
    two = mean_interval([1.0, 3.0])
    assert two.std == pytest.approx(math.sqrt(2.0)) and two.lo is None
    three = mean_interval([1.0, 2.0, 6.0])
    s = float(np.std([1.0, 2.0, 6.0], ddof=1))
    h = 4.303 * s / math.sqrt(3)
    assert three.std == pytest.approx(s) and three.n == 3 and three.reason == ""
    assert (three.lo, three.hi) == pytest.approx((3.0 - h, 3.0 + h))
    assert three.fmt(1) == f"3.0 [{3.0 - h:.1f}, {3.0 + h:.1f}]"
    same = mean_interval([2.0, 2.0, 2.0, float("inf")])
    assert same.n == 3 and same.std == 0.0 and same.lo is None


def test_depths_are_flattened_and_bad_ones_listed():
    from lapservo.features._checks import as_depths

    assert as_depths(np.array([[0.1], [0.2]]), 2).tolist() == [0.1, 0.2]  # a column is flattened
    with pytest.raises(ValueError, match=re.escape("Z must have shape (3,), got (2, 1)")):
        as_depths(np.array([[0.1], [0.2]]), 3)
    Z = -np.arange(1.0, 13.0)
    with pytest.raises(ValueError, match=re.escape(
            "bad at indices [0, 1, 2, 3, 4, 5, 6, 7, 8, 9], values [-1.0, -2.0, -3.0]")):
        as_depths(Z, 12)


def test_combined_weights_flatten_a_column_and_refuse_non_finite_ones():
    from lapservo.control.weights import combine_weights

    w = combine_weights(np.array([[1.0], [2.0]]), 0.5, roi=[[2.0], [1.0]], visible=[[True], [False]])
    assert w.tolist() == [3.0, 0.0]
    with pytest.raises(ValueError, match=r"^w_deform must be finite \(no NaN or inf\)$"):
        combine_weights([np.nan], 0.1)


def test_areas_are_flattened_checked_on_both_sides_and_min_area_0_allowed():
    w = deformation_ratio_weights(np.array([[2.0], [1.0]]), np.array([[1.0], [1.0]]), min_area=0)
    assert w.tolist() == [1.0, 0.0]
    with pytest.raises(ValueError, match=re.escape(
            "areas a (2,) and reference areas a0 (3,) differ in shape")):
        deformation_ratio_weights([1.0, 1.0], [1.0, 1.0, 1.0])
    for a, a0 in (([np.nan], [1.0]), ([1.0], [np.inf])):
        with pytest.raises(ValueError, match="^non-finite triangle areas$"):
            deformation_ratio_weights(a, a0)


def test_points2d_name_the_non_finite_rows_first_ten():
    from lapservo.features._checks import as_points2d

    xy = np.zeros((12, 2))
    xy[[1, 3], 0] = np.nan
    with pytest.raises(ValueError, match=re.escape("xy has non-finite rows at indices [1, 3]") + "$"):
        as_points2d(xy)
    xy[1:, 1] = np.inf
    with pytest.raises(ValueError, match=re.escape("indices [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]") + "$"):
        as_points2d(xy)


def test_averaged_fusion_passes_its_rank_tolerance_on_and_keeps_its_weights():
    from lapservo.control.fusion import fuse_averaged

    L = np.zeros((1, 2, 6))
    L[0, 0, 0], L[0, 1, 1] = 1.0, 1e-4
    e = np.array([[0.0, 1e-4]])
    assert fuse_averaged(e, L, 1.0).twist[1] == pytest.approx(-1.0)
    r = fuse_averaged(e, L, 1.0, weights=[2.0], rtol=1e-3)
    assert r.twist[1] == 0.0 and r.weights.tolist() == [2.0]


def test_one_value_has_no_spread_estimate_and_no_numpy_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        one = mean_interval([4.0])
    assert math.isnan(one.std) and one.mean == 4.0
