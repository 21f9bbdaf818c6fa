"""Typed failures of the loop: plug-in outputs checked per frame, plug-in bugs named as theirs,
diverged physics, stepping before reset; observers see a read-only LoopView."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lapservo.control.controllers import ControlOutput
from lapservo.errors import (
    ControllerOutputError,
    PluginFailure,
    ResetNeeded,
    RunError,
    SimulationDiverged,
    TrackerOutputError,
)
from lapservo.loop import ClosedLoop, LoopView
from tests.loop.conftest import make_cfg


@pytest.fixture(scope="module")
def loop():
    with ClosedLoop(make_cfg(0.3, "tracker.kind='truth'")) as lp:
        yield lp


@pytest.fixture
def fresh(loop):
    """The shared loop with its own controller and tracker back after the test."""
    controller, tracker = loop.controller, loop.sensor.tracker
    yield loop
    loop.controller, loop.sensor.tracker = controller, tracker


class NaNController:
    name = "nan"

    def reset(self):
        pass

    def compute(self, meas):
        return np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0])


class FiveController(NaNController):
    def compute(self, meas):
        return np.zeros(5)


class BadOutputController(NaNController):
    def compute(self, meas):
        n = len(meas.faces)
        return ControlOutput(np.zeros(7), "custom", 0, np.zeros(n), np.zeros(n, bool))


class RaisingController(NaNController):
    def compute(self, meas):
        return {}["missing"]  # a bug of the plug-in's own


@pytest.mark.parametrize("cls", [NaNController, FiveController, BadOutputController])
def test_a_controller_returning_nan_or_a_wrong_shape_is_a_named_output_error(fresh, cls):
    fresh.controller = cls()
    fresh.reset(0)
    with pytest.raises(ControllerOutputError, match=cls.__name__) as e:
        fresh.step()
    assert cls.__name__ in e.value.plugin and e.value.__cause__ is None
    assert fresh.k == 0  # nothing moved: the frame stopped before the IK


def test_an_exception_inside_a_controller_is_a_plugin_failure_naming_it(fresh):
    fresh.controller = RaisingController()
    fresh.reset(0)
    with pytest.raises(PluginFailure, match=r"RaisingController\): compute\(\) raised at frame 0: "
                                            r"KeyError") as e:
        fresh.step()
    assert isinstance(e.value.__cause__, KeyError) and isinstance(e.value, RunError)


class Wrapping:
    """A tracker around the loop's truth tracker whose update() is changed by ``edit``."""

    def __init__(self, inner, edit):
        self.inner, self.edit = inner, edit

    def register(self, frame, ids, uv0, mesh_faces=None):
        return self.inner.register(frame, ids, uv0, mesh_faces)

    def update(self, frame):
        return self.edit(self.inner.update(frame))


def _shift_ids(r):
    return dataclasses.replace(r, vertex_ids=r.vertex_ids + 1)


def _conf7(r):
    return dataclasses.replace(r, confidence=np.full(r.n, 7.0))


def _raise(r):
    raise IndexError("tracker bug")


@pytest.mark.parametrize(("edit", "match"), [
    (_shift_ids, "vertex_ids .* not the .* registered"),
    (_conf7, r"confidences must be in \[0, 1\], got \[7.0"),
    (lambda r: (r.uv_px, r.valid), "returned tuple, not a TrackResult"),
])
def test_a_tracker_result_with_wrong_ids_or_confidences_is_a_named_output_error(
        fresh, edit, match):
    fresh.sensor.tracker = Wrapping(fresh.sensor.tracker, edit)
    fresh.reset(0)
    with pytest.raises(TrackerOutputError, match=match):
        fresh.step()


def test_an_exception_inside_a_tracker_update_is_a_plugin_failure(fresh):
    fresh.sensor.tracker = Wrapping(fresh.sensor.tracker, _raise)
    fresh.reset(0)
    with pytest.raises(PluginFailure, match=r"tracker .*Wrapping: update\(\) raised at frame 0: IndexError"):
        fresh.sense()


def test_nan_physics_is_simulation_diverged_and_step_before_reset_is_reset_needed(fresh):
    with ClosedLoop(make_cfg(0.2, "tracker.kind='truth'"), scene=fresh.scene) as lp:
        with pytest.raises(ResetNeeded, match="before reset"):
            lp.step()
        with pytest.raises(ResetNeeded):
            lp.sense()
        lp.reset(0)
        lp.step()
        real = lp.scene.step_many

        def diverging(*a, **kw):  # the physics of this frame blows up
            real(*a, **kw)
            lp.scene.data.qpos[-1] = np.nan

        lp.scene.step_many = diverging
        try:
            with pytest.raises(SimulationDiverged, match=r"NaN in qpos\) at t = 0\.0[67]"):
                lp.step()
        finally:
            del lp.scene.step_many
    fresh.reset(0)  # the shared scene is usable again after a reset


def test_an_arm_outside_its_joint_range_is_an_infeasible_ik(fresh):
    import mujoco

    from lapservo.errors import IKInfeasible

    fresh.reset(0)
    d = fresh.scene.data
    q = fresh.scene.arm.q(d).copy()
    q[0] = fresh.ik.q_upper[0] + 0.5  # 0.5 rad past joint 1's upper limit
    fresh.scene.arm.set_q(d, q)
    mujoco.mj_forward(fresh.scene.model, d)
    with pytest.raises(IKInfeasible, match="no joint command.*joint_1 .* outside") as e:
        fresh.actuator.solve(np.zeros(6))
    assert isinstance(e.value, RunError) and "NoSolutionFound" in type(e.value.__cause__.__cause__).__name__
    fresh.reset(0)


def test_observers_get_a_read_only_loop_view_and_the_records_truth(fresh):
    seen = []

    class Obs:
        def on_start(self, view):
            seen.append(view)

        def on_frame(self, view, rec):
            tf = view.truth.frame(rec.liver_vertices_world, rec.T_world_cam, rec.T_world_ref,
                                  rec.frame.depth_m)
            assert tf.roi_view_error_px == rec.metrics["roi_view_error_px"] or (
                np.isnan(tf.roi_view_error_px) and np.isnan(rec.metrics["roi_view_error_px"]))
            assert tf.rcm_error_m * 1e3 == rec.metrics["rcm_error_mm"]
            np.testing.assert_array_equal(tf.uv_px[view.episode.vertex_ids], rec.uv_true_px)
            seen.append(rec)

        def on_end(self, view, error):
            seen.append(error)

    frames = fresh.run([Obs()], seed=0)
    view = seen[0]
    assert isinstance(view, LoopView) and not isinstance(view, ClosedLoop)
    assert frames == len(seen) - 2 and seen[-1] is None and view.done
    assert view.traj is fresh.traj and view.camera is fresh.camera and view.t_start > 0
    np.testing.assert_array_equal(view.trocar_world, fresh.trocar_world)
    with pytest.raises(AttributeError, match="read-only"):
        view.traj = None
    with pytest.raises(ValueError):
        view.V_rest[0, 0] = 1.0  # the rest geometry is read-only too
