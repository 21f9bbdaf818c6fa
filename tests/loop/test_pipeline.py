"""``run.pipeline``: frame k is tracked in a process of its own while the loop steps frame k's
control, IK and physics and renders frame k + 1. The controller then acts on the track of an
earlier frame, which is what ``controller.latency_s`` of one frame does without the pipeline:
the numbers are the same, bit for bit. What it refuses, and how a tracker error comes back."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.config import ConfigError
from lapservo.errors import PluginFailure
from lapservo.loop import ClosedLoop, run_closed_loop
from lapservo.tracking.klt import KLTTracker
from tests.loop.conftest import make_cfg

LAG = "controller.latency_s=0.034"  # one camera period (17 steps of 2 ms)


class FailsAtFrame5(KLTTracker):
    """The KLT tracker, failing on frame 5 (pickled into the tracking process)."""

    def update(self, frame):
        if frame.index == 5:
            raise ValueError("tracker failed on frame 5")
        return super().update(frame)


@pytest.mark.slow
@pytest.mark.parametrize("extra", [(), ("tracker.pixel_noise_px=0.5", "tracker.dropout=0.05")])
def test_same_numbers_as_the_serial_loop_with_that_latency(tmp_path, extra):
    series = {}
    for pipe in (False, True):
        cfg = make_cfg(1.0, "tracker.kind='klt'", LAG, f"run.pipeline={str(pipe).lower()}",
                       "recording.enabled=true", *extra)
        res = run_closed_loop(cfg, tmp_path / str(pipe))
        assert res.completed and res.frames >= 29
        assert res.metrics["stage_time_ms"]["track"] > 0.1  # the child's update time
        series[pipe] = res.series
    for k, v in series[False].items():
        if not k.startswith("t_"):  # timings differ, every metric is bit-identical
            np.testing.assert_array_equal(np.asarray(series[True][k]), np.asarray(v), err_msg=k)


@pytest.mark.slow
def test_step_by_step_and_reset_with_the_pipeline():
    """The environment's path (sense, step, reset with another seed) gives the serial numbers."""
    out = {}
    for pipe in (False, True):
        with ClosedLoop(make_cfg(0.5, LAG, f"run.pipeline={str(pipe).lower()}")) as loop:
            errs = []
            for seed in (0, 1):
                loop.reset(seed)
                for _ in range(6):
                    errs.append(loop.step().metrics["roi_view_error_px"])
            out[pipe] = errs
    assert out[True] == out[False]


@pytest.mark.slow
def test_refuses_no_latency_and_a_tracker_that_reads_the_scene():
    with pytest.raises(ConfigError, match=r"controller\.latency_s.*>= 0\.034"):
        ClosedLoop(make_cfg(0.2, "run.pipeline=true"))
    with pytest.raises(ConfigError, match="reads only its frame"):
        ClosedLoop(make_cfg(0.2, "run.pipeline=true", LAG, "tracker.kind='truth'"))


def test_a_tracker_error_in_the_process_ends_the_run_and_keeps_the_frames(tmp_path):
    cfg = make_cfg(1.0, "run.pipeline=true", LAG)
    with pytest.raises(PluginFailure, match=r"FailsAtFrame5: update\(\) raised at frame 5") as e:
        run_closed_loop(cfg, tmp_path, tracker=FailsAtFrame5())
    assert isinstance(e.value.__cause__, ValueError) and "FailsAtFrame5" in e.value.plugin
    import json

    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["completed"] is False and "frame 5" in m["error"]
    assert m["frames"] == 6  # frames 0-5 stepped on the tracks of frames 0-4; frame 6 needs 5's


class Unpicklable(KLTTracker):
    """An image-only tracker holding something that does not pickle."""

    def __init__(self):
        super().__init__()
        self.hook = lambda: None


def test_a_tracker_that_does_not_pickle_is_named():
    with ClosedLoop(make_cfg(0.2, "run.pipeline=true", LAG), tracker=Unpicklable()) as loop:
        with pytest.raises(TypeError, match="Unpicklable does not pickle"):
            loop.reset(0)


def test_a_tracker_class_the_process_cannot_import_is_explained():
    """A class from a module only this process has (as one defined in a script's __main__)."""
    import sys
    import types

    mod = types.ModuleType("lapservo_test_only_here")
    exec("from lapservo.tracking.klt import KLTTracker\nclass HereOnly(KLTTracker):\n    pass\n",
         mod.__dict__)
    sys.modules[mod.__name__] = mod
    try:
        with ClosedLoop(make_cfg(0.2, "run.pipeline=true", LAG), tracker=mod.HereOnly()) as loop:
            with pytest.raises(RuntimeError, match="importable by name"):
                loop.reset(0)
    finally:
        del sys.modules[mod.__name__]
