"""``run.observer_thread``: each frame's metrics and observers run on a second thread while the
next frame is stepped. The numbers are the same as with one thread, the observers see every
frame once and in order, an observer's error ends the run like before, nothing is lost."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from lapservo.loop import ClosedLoop, run_closed_loop
from tests.loop.conftest import make_cfg


@pytest.mark.slow
def test_same_numbers_and_order_with_and_without_the_thread(tmp_path):
    series, seen, threads = {}, {}, {}
    for ot in (False, True):
        cfg = make_cfg(1.0, f"run.observer_thread={str(ot).lower()}", "tracker.kind='klt'",
                       "recording.enabled=true")
        seen[ot] = []
        threads[ot] = set()

        def cb(rec, ot=ot):
            seen[ot].append(rec.index)
            threads[ot].add(threading.current_thread().name)

        res = run_closed_loop(cfg, tmp_path / str(ot), observers=(cb,))
        series[ot] = res.series
        assert res.completed and res.frames >= 29
        assert res.metrics["stage_time_ms"]["metrics"] > 0
        assert res.metrics["stage_time_ms"]["logging"] > 0
        assert (tmp_path / str(ot) / "recording.rrd").stat().st_size > 10_000
    for k, v in series[False].items():
        if not k.startswith("t_"):  # timings differ, every metric is bit-identical
            np.testing.assert_array_equal(np.asarray(series[True][k]), np.asarray(v), err_msg=k)
    assert seen[True] == seen[False] == list(range(len(series[True]["t_s"])))
    assert threads[False] == {threading.main_thread().name}
    assert all(n.startswith("lapservo-observers") for n in threads[True])


def test_an_observer_error_ends_the_run_with_every_frame_before_it_kept(tmp_path):
    def boom(rec):
        if rec.index == 7:
            raise RuntimeError("observer failed at frame 7")

    cfg = make_cfg(1.0, "run.observer_thread=true")
    with pytest.raises(RuntimeError, match="frame 7"):
        run_closed_loop(cfg, tmp_path, observers=(boom,))
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["completed"] is False and "frame 7" in m["error"]
    assert m["frames"] >= 8 and len(m["series"]["t_s"]) == m["frames"]


def test_step_by_step_use_is_unchanged():
    """``ClosedLoop.step`` (the environment's path) still returns the frame's metrics at once."""
    with ClosedLoop(make_cfg(0.3)) as loop:
        loop.reset(0)
        rec = loop.step()
        assert rec.index == 0 and np.isfinite(rec.metrics["roi_view_error_px"])
        assert rec.timings_ms["metrics"] > 0 and rec.timings_ms["physics"] > 0
