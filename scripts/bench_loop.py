"""Benchmark the closed loop: per-stage time per camera frame and real-time factor.

    MUJOCO_GL=egl python scripts/bench_loop.py [--seconds 5] [--out out/bench_loop.json]

Runs the demo scene (breathing + retraction, thesis controller, KLT) at 320x240 and 640x480,
without the Rerun recording and with it, and prints the median stage times (ms per frame).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path

import cv2
import numpy as np

from lapservo.loop import STAGES, run_closed_loop
from lapservo.loop_cli import demo_configs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--out", type=Path, default=Path("out/bench_loop.json"))
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)  # as the lapservo CLI does (OPENCV_FOR_THREADS_NUM=1)
    scene, run = demo_configs()
    rows = []
    for w, h in ((320, 240), (640, 480)):
        for record in (False, True):
            sc = dataclasses.replace(
                scene, render=dataclasses.replace(scene.render, width=w, height=h)
            )
            rc = dataclasses.replace(
                run, run=dataclasses.replace(run.run, seconds=args.seconds, record=record)
            )
            with tempfile.TemporaryDirectory() as tmp:
                res = run_closed_loop(sc, rc, Path(tmp) if record else None)
            s = res.series
            row = {
                "resolution": f"{w}x{h}",
                "record": record,
                "frames": res.frames,
                "real_time_factor": res.metrics["real_time_factor"],
                **{f"{st}_ms_median": float(np.median(s[f"t_{st}_ms"])) for st in STAGES},
            }
            row["total_ms_median"] = float(
                np.median(np.sum([s[f"t_{st}_ms"] for st in STAGES], axis=0))
            )
            rows.append(row)
    hdr = (
        f"{'res':>8} {'rec':>4} " + " ".join(f"{s:>8}" for s in (*STAGES, "total")) + f" {'RTF':>5}"
    )
    print(hdr)
    for r in rows:
        vals = " ".join(f"{r[f'{s}_ms_median']:8.2f}" for s in (*STAGES, "total"))
        print(f"{r['resolution']:>8} {str(r['record']):>4} {vals} {r['real_time_factor']:5.2f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"benchmark": "closed_loop_stages", "rows": rows}, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
