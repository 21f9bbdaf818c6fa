"""Example: build the loop once, reset it, step it frame by frame, then run it with a recording.

    MUJOCO_GL=egl python scripts/example_run.py --controller thesis --seconds 3 --out runs/example

Drives the library API directly (the same calls ``lapservo run`` makes).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lapservo.config import config_from_dict, load_config
from lapservo.loop import ClosedLoop, run_closed_loop


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, help="scene TOML (default: breathing liver, in code)")
    ap.add_argument("--controller", default="thesis")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--out", type=Path, default=Path("runs/example"))
    args = ap.parse_args(argv)

    # 1. The configuration tree: a file, or a table in code; --set-style overrides on top.
    sets = [f"controller.name={args.controller!r}", f"run.seconds={args.seconds}", "run.seed=1"]
    if args.scene:
        cfg = load_config(args.scene, sets)
    else:
        cfg = config_from_dict(
            {
                "name": "example",
                "liver": {"target_vertices": 1500},
                "physics": {"timestep_s": 0.002},
                "breathing": {"enabled": True, "amplitude_m": 0.010, "rate_hz": 0.2},
                "plan": {"kind": "sweep", "duration_s": 6.0, "amplitude_m": 0.005},
            },
            "<example>",
            overrides=sets,
        )
    # 2. Build once, reset, and step by hand: each step returns a frozen FrameRecord.
    with ClosedLoop(cfg) as loop:
        ep = loop.reset(seed=1)
        print(f"tracking {len(ep.vertex_ids)} vertices, {len(ep.faces)} triangles")
        for _ in range(10):
            rec = loop.step()
        print(f"frame {rec.index}: ROI error {rec.metrics['roi_view_error_px']:.2f} px, "
              f"twist {rec.twist_cam.round(4)}")
        # 3. The same loop (reset, not rebuilt) driven by run_closed_loop with its observers:
        #    metrics.json, summary.png and recording.rrd land in args.out.
        result = run_closed_loop(cfg, args.out, loop=loop, progress=True)
    m = result.metrics
    print(
        f"{result.frames} frames; ROI view error mean {m['roi_view_error_px']['mean']:.2f} px, "
        f"RCM max {m['rcm_error_mm']['max']:.3f} mm; recording {args.out / 'recording.rrd'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
