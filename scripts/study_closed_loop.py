"""Closed-loop study: controllers x scenes x reference paths on the same seeds (docs/results.md).

    MUJOCO_GL=egl python scripts/study_closed_loop.py --out out/study [--seconds 10] [--quick]

For each scene (breathing, retraction, combined: scenes/*.toml) and path (straight sweep, circle)
it runs every controller with KLT tracking and writes ``study.json``, ``study.md`` (the table of
docs/results.md) and ``study.png`` (ROI view error per controller).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from lapservo.config import load_config
from lapservo.control.servo import CONTROLLERS
from lapservo.loop import run_closed_loop

ROOT = Path(__file__).resolve().parents[1]
SCENES = ("breathing", "retraction", "combined")
PLANS = {
    "sweep": dict(kind="sweep", amplitude_m=0.008),
    "circle": dict(kind="circle", amplitude_m=0.005),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/study"))
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tracker", default="klt", choices=("klt", "truth"))
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--plans", default=",".join(PLANS))
    ap.add_argument("--liver-vertices", type=int, default=1500)
    ap.add_argument(
        "--variants",
        default="none",
        help="comma list of none | noise:PX | latency:S | depth:image | interaction:mean",
    )
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for scene_name in args.scenes.split(","):
        path = ROOT / "scenes" / f"{scene_name}.toml"
        for plan_name in args.plans.split(","):
            plan = {"duration_s": args.seconds, **PLANS[plan_name]}
            for variant, ctrl in [
                (v, c) for v in args.variants.split(",") for c in args.controllers.split(",")
            ]:
                sets = [
                    f"liver.target_vertices={args.liver_vertices}",
                    *(f"plan.{k}={json.dumps(v)}" for k, v in plan.items()),
                    f"controller.name={json.dumps(ctrl)}",
                    f"tracker.kind={json.dumps(args.tracker)}",
                    f"run.seconds={args.seconds}",
                    f"run.seed={args.seed}",
                    "recording.enabled=false",
                    *_variant(variant),
                ]
                cfg = load_config(path, sets)
                t0 = time.perf_counter()
                m = run_closed_loop(cfg).metrics
                row = {
                    "scene": scene_name,
                    "plan": plan_name,
                    "controller": ctrl,
                    "variant": variant,
                    "wall_s": time.perf_counter() - t0,
                    **{k: m[k] for k in m if isinstance(m[k], dict) and "mean" in m[k]},
                    "controller_fallbacks": m["controller_fallbacks"],
                    "real_time_factor": m["real_time_factor"],
                    "joint_limit_violations": m["joint_limit_violations"],
                    "min_scope_liver_clearance_mm": m["min_scope_liver_clearance_mm"],
                }
                rows.append(row)
                print(
                    f"{scene_name:10s} {plan_name:6s} {variant:12s} {ctrl:11s} ROI {m['roi_view_error_px']['mean']:6.2f} px"
                    f" (p95 {m['roi_view_error_px']['p95']:6.2f})  all {m['view_error_px']['mean']:6.2f}"
                    f"  RCM max {m['rcm_error_mm']['max']:.3f} mm  track {m['tracker_error_px']['mean']:.2f} px"
                    f"  RTF {m['real_time_factor']:.2f}",
                    flush=True,
                )
                (args.out / "study.json").write_text(json.dumps({"rows": rows}, indent=1))
    write_table(rows, args.out / "study.md")
    plot(rows, args.out / "study.png")
    print(f"wrote {args.out}/study.json, study.md, study.png")
    return 0


def _variant(v: str) -> list[str]:
    """``--set`` overrides of a named variant."""
    if v == "none":
        return []
    key, _, val = v.partition(":")
    if key == "noise":
        return [f"tracker.pixel_noise_px={float(val)}"]
    if key == "latency":
        return [f"controller.latency_s={float(val)}"]
    if key in ("depth", "interaction"):
        return [f"controller.{key}={json.dumps(val)}"]
    raise SystemExit(f"unknown variant {v!r}")


def write_table(rows: list[dict], path: Path) -> None:
    lines = [
        "| scene | path | variant | controller | ROI view error mean / p95 [px] | tracked-ROI mean [px] "
        "| all visible mean [px] "
        "| pose dev. mean [mm / deg] | RCM max [mm] | tracker mean [px] | fallbacks | ROI vs open loop |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    ref = {
        (r["scene"], r["plan"]): r["roi_view_error_px"]["mean"]
        for r in rows
        if r["controller"] == "open_loop" and r.get("variant", "none") == "none"
    }
    for r in rows:
        o = ref.get((r["scene"], r["plan"]))
        rel = f"{r['roi_view_error_px']['mean'] / o:.0%}" if o else "n/a"
        lines.append(
            f"| {r['scene']} | {r['plan']} | {r.get('variant', 'none')} | {r['controller']} | "
            f"{r['roi_view_error_px']['mean']:.2f} / {r['roi_view_error_px']['p95']:.2f} | "
            f"{r['roi_tracked_view_error_px']['mean']:.2f} | "
            f"{r['view_error_px']['mean']:.2f} | {r['pose_deviation_mm']['mean']:.1f} / "
            f"{r['pose_deviation_deg']['mean']:.2f} | {r['rcm_error_mm']['max']:.3f} | "
            f"{r['tracker_error_px']['mean']:.2f} | {r['controller_fallbacks']} | {rel} |"
        )
    path.write_text("\n".join(lines) + "\n")


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = sorted(
        {(r["scene"], r["plan"]) for r in rows}, key=lambda c: (SCENES.index(c[0]), c[1])
    )
    ctrls = [c for c in CONTROLLERS if any(r["controller"] == c for r in rows)]
    fig, ax = plt.subplots(figsize=(11, 4), constrained_layout=True)
    width = 0.8 / max(1, len(ctrls))
    for j, c in enumerate(ctrls):
        vals = [
            next(
                (
                    r["roi_view_error_px"]["mean"]
                    for r in rows
                    if (r["scene"], r["plan"]) == case
                    and r["controller"] == c
                    and r.get("variant", "none") == "none"
                ),
                np.nan,
            )
            for case in cases
        ]
        ax.bar(np.arange(len(cases)) + j * width, vals, width, label=c)
    ax.set_xticks(np.arange(len(cases)) + 0.4 - width / 2, [f"{s}\n{p}" for s, p in cases])
    ax.set_ylabel("ROI view error, mean [px]")
    ax.set_title("closed loop on the arm through the trocar, KLT tracking, 320x240")
    ax.legend(ncols=len(ctrls))
    fig.savefig(path, dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
