"""The estimator slot: 'none' is no stage at all; an estimator gets only what a robot has, its
output is checked, and the loop's numbers do not change while no controller reads it."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.errors import EstimatorOutputError, PluginError
from lapservo.loop import ClosedLoop, run_closed_loop
from lapservo.loop.estimate import EstimatorStage
from tests.loop.conftest import make_cfg


@pytest.fixture
def estimation_base():
    """The estimator package's interface module (its records)."""
    import lapservo.estimation.base as base

    return base


class RestEstimator:
    """The 'rest' baseline: the rest mesh, whatever the tracks say; keeps its inputs."""

    def __init__(self, base, shape_ok=True):
        self.base, self.shape_ok, self.inputs = base, shape_ok, []

    def reset(self, rest, camera):
        self.rest = rest

    def update(self, inp):
        self.inputs.append(inp)
        V = self.rest.V_world_m if self.shape_ok else self.rest.V_world_m[:-1]
        M = len(self.rest.V_world_m)
        return self.base.SurfaceEstimate(V, np.full(M, 0.01), np.zeros((M, 2)), np.ones(M, bool))


def test_none_is_no_stage_and_an_unknown_package_is_named():
    st = EstimatorStage("none")
    assert not st.active and st.update(0.0, None, None, None, None, 0) is None
    with pytest.raises(PluginError, match=r"unknown estimator 'nope'.*rest, rigid, deform"):
        EstimatorStage("nope")


def test_an_estimator_sees_what_a_robot_has_and_changes_no_number(estimation_base):
    cfg = make_cfg(0.3, "tracker.kind='truth'")
    est = RestEstimator(estimation_base)
    plain_recs: list = []
    plain = run_closed_loop(cfg, observers=(plain_recs.append,))
    recs = []
    with ClosedLoop(cfg, estimator=est) as loop:
        res = run_closed_loop(cfg, loop=loop, observers=(recs.append,))
        np.testing.assert_array_equal(est.rest.V_world_m, loop.truth.V_rest)
        np.testing.assert_array_equal(est.rest.roi_mask, loop.truth.roi_mask)
        ids = loop.episode.vertex_ids
    for k, v in plain.series.items():
        if not k.startswith("t_"):
            assert res.series[k] == v, k  # bit for bit: no controller reads it yet
    assert len(est.inputs) == len(recs) == res.frames
    for inp, rec in zip(est.inputs, recs, strict=True):
        assert rec.estimate is not None and rec.estimate.V_world_m is est.rest.V_world_m
        np.testing.assert_array_equal(inp.vertex_ids, ids)
        np.testing.assert_array_equal(inp.uv_px, rec.uv_tracked_px)
        np.testing.assert_array_equal(inp.T_world_cam, rec.T_world_cam)
        assert inp.t_s == rec.t_s and inp.depth_m.shape == rec.frame.depth_m.shape
    assert plain_recs and all(r.estimate is None for r in plain_recs)  # 'none': no stage


def test_an_estimate_of_the_wrong_shape_is_a_named_output_error(estimation_base):
    cfg = make_cfg(0.2, "tracker.kind='truth'")
    with ClosedLoop(cfg, estimator=RestEstimator(estimation_base, shape_ok=False)) as loop:
        loop.reset(0)
        with pytest.raises(EstimatorOutputError, match=r"RestEstimator.*V_world_m must be"):
            loop.step()
