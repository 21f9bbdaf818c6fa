"""Example: build a scene, pick a controller, run the closed loop, save a Rerun recording.

    MUJOCO_GL=egl python scripts/example_run.py --controller thesis --seconds 3 --out runs/example

Drives the library API directly (the same calls ``lapservo run`` makes).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lapservo.config import BreathingSection, LiverSection, SceneConfig, load_scene_config
from lapservo.loop import run_closed_loop
from lapservo.run_config import ControllerSection, PlanSection, RunConfig, RunSection


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", type=Path, help="scene TOML (default: breathing liver, in code)")
    ap.add_argument("--controller", default="thesis")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--out", type=Path, default=Path("runs/example"))
    args = ap.parse_args(argv)

    # 1. The scene: a file, or a config built in code.
    if args.scene:
        scene_cfg = load_scene_config(args.scene)
    else:
        scene_cfg = SceneConfig(
            name="example",
            liver=LiverSection(target_vertices=3000),
            breathing=BreathingSection(enabled=True, amplitude_m=0.010, rate_hz=0.2),
        )
    # 2. The run: a straight sweep of the scope tip, the chosen controller, KLT tracking.
    run_cfg = RunConfig(
        plan=PlanSection(kind="sweep", duration_s=6.0, amplitude_m=0.005),
        controller=ControllerSection(name=args.controller),
        run=RunSection(seconds=args.seconds, seed=1),
    )
    # 3. Run; metrics.json, summary.png and recording.rrd land in args.out.
    result = run_closed_loop(scene_cfg, run_cfg, args.out, progress=True)
    m = result.metrics
    print(
        f"{result.frames} frames; ROI view error mean {m['roi_view_error_px']['mean']:.2f} px, "
        f"RCM max {m['rcm_error_mm']['max']:.3f} mm; recording {args.out / 'recording.rrd'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
