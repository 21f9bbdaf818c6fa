"""IBVS diagnostics and rank rules (lapservo.control.ibvs) that the mutants surviving
scripts/mutation.sh showed no test pinned (docs/reliability.md, "Mutation testing")."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from lapservo.control.ibvs import ibvs_step, matrix_rank


def _diag(*s: float) -> np.ndarray:
    L = np.zeros((len(s), 6))
    L[np.arange(len(s)), np.arange(len(s))] = s
    return L


def test_the_condition_number_is_s_max_over_the_smallest_kept_singular_value():
    r = ibvs_step(np.ones(3), _diag(4.0, 2.0, 1.0), 1.0)
    assert r.rank == 3 and r.cond == pytest.approx(4.0)
    r = ibvs_step(np.ones(3), _diag(4.0, 2.0, 1e-9), 1.0)  # the last one dropped
    assert r.rank == 2 and r.cond == pytest.approx(2.0)


def test_a_zero_matrix_has_rank_0_an_infinite_condition_and_no_twist():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = ibvs_step(np.ones(2), np.zeros((2, 6)), 1.0)
    assert r.rank == 0 and math.isinf(r.cond) and not r.twist.any()


def test_the_rank_tolerance_is_passed_on_to_the_rank_the_solve_and_the_diagnostics():
    L = _diag(1.0, 1e-4)
    e = np.array([0.0, 1e-4])
    assert matrix_rank(L) == 2 and matrix_rank(L, rtol=1e-3) == 1
    loose = ibvs_step(e, L, 1.0)
    assert loose.rank == 2 and loose.twist[1] == pytest.approx(-1.0)
    strict = ibvs_step(e, L, 1.0, rtol=1e-3)
    assert strict.rank == 1 and strict.twist[1] == 0.0 and strict.cond == pytest.approx(1.0)


def test_ibvs_flattens_a_column_error_and_names_non_finite_input():
    import re

    from lapservo.control.ibvs import ibvs_twist

    L = _diag(1.0, 2.0)
    np.testing.assert_allclose(ibvs_twist(np.array([[1.0], [2.0]]), L, 1.0)[:2], [-1.0, -1.0])
    with pytest.raises(ValueError, match="^" + re.escape("error must be finite (no NaN or inf)") + "$"):
        ibvs_twist([np.nan, 0.0], L, 1.0)
    with pytest.raises(ValueError, match="^" + re.escape(
            "L (interaction matrix) must be finite (no NaN or inf)") + "$"):
        ibvs_twist([0.0, 0.0], np.where(L > 0, np.inf, 0.0), 1.0)
    with pytest.raises(ValueError, match="^" + re.escape("L must have shape (3, 6) to match the error, "
                                                   "got (2, 6)") + "$"):
        ibvs_twist([0.0, 0.0, 0.0], L, 1.0)


def test_gain_0_and_rtol_0_are_allowed_and_rtol_outside_0_1_refused():
    import re

    from lapservo.control.ibvs import check_gain, pinv

    assert check_gain(0) == 0.0 and ibvs_step([1.0], np.ones((1, 6)), 0.0).twist.tolist() == [0.0] * 6
    L = _diag(1.0, 1e-12)
    assert pinv(L, 0.0)[1, 1] == pytest.approx(1e12)  # rtol 0: nothing dropped
    for bad in (1.0, 1.5, -0.1, float("nan")):
        with pytest.raises(ValueError, match="^" + re.escape(f"rtol must be in [0, 1), got {bad!r}") + "$"):
            pinv(L, bad)


def test_select_interaction_gives_float_matrices_and_names_the_missing_one():
    import re

    from lapservo.control.ibvs import select_interaction

    Lc, Ld = np.ones((2, 6), dtype=int), np.zeros((2, 6), dtype=int)
    for mode, want in (("current", 1.0), ("desired", 0.0), ("mean", 0.5)):
        L = select_interaction(Lc, Ld, mode)
        assert L.dtype == float and (L == want).all(), mode
    for mode, args, msg in (("current", (None, Ld), "mode 'current' needs L_current"),
                            ("desired", (Lc, None), "mode 'desired' needs L_desired"),
                            ("mean", (Lc, None), "mode 'mean' needs both L_current and L_desired")):
        with pytest.raises(ValueError, match="^" + re.escape(msg) + "$"):
            select_interaction(*args, mode)


def test_rank_of_singular_values_counts_those_strictly_above_rtol_times_the_largest():
    from lapservo.control.ibvs import rank_of_singular_values

    assert rank_of_singular_values([]) == 0 and rank_of_singular_values([0.0, 0.0]) == 0
    assert rank_of_singular_values([1.0, 0.0], rtol=0.0) == 1  # a zero value never counts
    assert rank_of_singular_values([10.0, 1e-6]) == 1  # 1e-6 <= 1e-6 * 10
    assert rank_of_singular_values([10.0, 2e-5]) == 2
    assert rank_of_singular_values([[10.0], [2e-5]]) == 2
