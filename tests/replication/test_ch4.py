"""Ch. 4 (11 x 11 grid, 0.5 m hill): uniform vs deformation-weighted averaging."""

import numpy as np
import pytest

from lapservo.replicate import ch4


@pytest.fixture(scope="module")
def grid():
    return ch4.grid_scene()


@pytest.fixture(scope="module")
def traces(grid):
    V, V_def, F, T_ref = grid
    return {r: ch4.servo_mesh(V, V_def, F, T_ref, r, 120) for r in ch4.RULES}


def test_every_rule_cancels_a_rigid_translation(grid):
    V, _, F, T_ref = grid
    for rule in ("uniform", "stacked"):
        tr = ch4.servo_mesh(V, V + np.array([0.05, 0.02, 0.1]), F, T_ref, rule, 150)
        assert tr.metrics["err_mean_px"][-1] < 1e-3, rule


def test_uniform_averaging_ends_worse_than_it_started(traces):
    """Thesis: uniform averaging diverges. Ours: it settles at a larger error than at start."""
    m = traces["uniform"].metrics["err_norm_px"]
    assert m[-1] > 2.0 * m[0]
    assert np.ptp(m[-10:]) < 0.01 * m[-1]  # settled, not diverging


def test_image_area_weighting_ends_below_uniform(traces):
    for key in ("err_norm_px", "err_mean_px", "err_hill_mean_px"):
        assert traces["weighted_image"].metrics[key][-1] < traces["uniform"].metrics[key][-1], key


def test_3d_area_weighting_does_not_beat_uniform(traces):
    """Where we differ: the thesis's 3-D area ratio (eq. 4.6) ends above uniform averaging."""
    assert traces["weighted"].metrics["err_norm_px"][-1] > traces["uniform"].metrics[
        "err_norm_px"][-1]


def test_stacked_reduces_the_error(traces):
    m = traces["stacked"].metrics["err_norm_px"]
    assert m[-1] < 0.8 * m[0]
