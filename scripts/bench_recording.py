"""The recording's cost: the demo's frame rate with and without the Rerun recording, in one
process on one built loop, the runs interleaved (on, off, off, on, ...) so that a change of load
on the machine hits both alike (docs/recording.md).

    python scripts/bench_recording.py --seconds 10 --pairs 2 --out /tmp/bench_rec

Prints, per run, the stepping's frame rate (frames / the stepping's wall time, which holds the
observers' per-frame work), the end-to-end wall time (the recorder's start and close included)
and the process's CPU time a frame (every thread, Rerun's own included: less sensitive to a
loaded machine than the wall clock), then the ratios of the medians and the recording's size.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="sim time of each run (s)")
    ap.add_argument("--pairs", type=int, default=2, help="(with, without) pairs, interleaved")
    ap.add_argument("--out", type=Path, default=Path("runs/bench_recording"))
    a = ap.parse_args(argv)

    from lapservo.cli_run import DEMO
    from lapservo.config import config_from_dict
    from lapservo.loop import ClosedLoop, run_closed_loop

    cfg = config_from_dict(DEMO, "<demo>", ".", [f"run.seconds={a.seconds}"])
    cfgs = {True: cfg, False: dataclasses.replace(
        cfg, recording=dataclasses.replace(cfg.recording, enabled=False))}
    order = [k % 4 in (0, 3) for k in range(2 * a.pairs)]  # on, off, off, on, ...
    runs = []
    with ClosedLoop(cfg) as loop:
        for i, rec in enumerate(order):
            out = a.out / f"run{i}_{'rec' if rec else 'norec'}"
            t0, c0 = time.perf_counter(), time.process_time()
            res = run_closed_loop(cfgs[rec], out, loop=loop)
            total, cpu = time.perf_counter() - t0, time.process_time() - c0
            m = res.metrics
            size = (out / "recording.rrd").stat().st_size if rec else None
            runs.append({"recording": rec, "frames": m["frames"],
                         "fps": m["frames"] / m["wall_time_s"], "end_to_end_s": total,
                         "cpu_ms_per_frame": 1e3 * cpu / m["frames"],
                         "logging_ms": m["stage_time_ms"].get("logging"), "rrd_bytes": size})
            print(json.dumps(runs[-1]))
    on = [r for r in runs if r["recording"]]
    off = [r for r in runs if not r["recording"]]
    fps_on, fps_off = (statistics.median(r["fps"] for r in x) for x in (on, off))
    e2e_on, e2e_off = (statistics.median(r["end_to_end_s"] for r in x) for x in (on, off))
    cpu_on, cpu_off = (statistics.median(r["cpu_ms_per_frame"] for r in x) for x in (on, off))
    summary = {"fps_with": fps_on, "fps_without": fps_off, "fps_ratio": fps_on / fps_off,
               "end_to_end_ratio": e2e_on / e2e_off, "cpu_ms_per_frame_with": cpu_on,
               "cpu_ms_per_frame_without": cpu_off, "cpu_ratio": cpu_on / cpu_off,
               "rrd_bytes": on[0]["rrd_bytes"], "runs_each": len(on)}
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
