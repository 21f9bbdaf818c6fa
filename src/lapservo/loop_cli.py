"""``lapservo run | demo | compare``: closed-loop runs from the command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lapservo.config import ConfigError, SceneConfig, load_scene_config
from lapservo.control.servo import CONTROLLERS
from lapservo.run_config import RunConfig, load_run_config

SUMMARY_KEYS = (
    "roi_view_error_px",
    "roi_tracked_view_error_px",
    "view_error_px",
    "pose_deviation_mm",
    "pose_deviation_deg",
    "rcm_error_mm",
    "tracker_error_px",
)


def demo_configs() -> tuple[SceneConfig, RunConfig]:
    """The default demo, embedded (no file needed): breathing plus the thesis's 22 mm retraction
    of the superior medial region, a circular survey, the thesis controller, KLT tracking."""
    from lapservo.config import BreathingSection, LiverSection, PhysicsSection, RetractionSection
    from lapservo.run_config import PlanSection, RunSection

    scene = SceneConfig(
        name="demo",
        liver=LiverSection(target_vertices=1500),
        physics=PhysicsSection(timestep_s=0.002),
        breathing=BreathingSection(enabled=True),
        retraction=RetractionSection(
            enabled=True, start_s=2.0, ramp_s=1.5, hold_s=2.0, release_s=1.5
        ),
    )
    run = RunConfig(plan=PlanSection(kind="circle", duration_s=10.0), run=RunSection(seconds=10.0))
    return scene, run


def _common(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--controller", choices=CONTROLLERS)
    ap.add_argument("--tracker", choices=("klt", "truth"))
    ap.add_argument("--seconds", type=float)
    ap.add_argument("--seed", type=int)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--no-record", action="store_true", help="skip the Rerun recording")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")


def _print_summary(m: dict) -> None:
    print(
        f"scene {m.get('scene')} | controller {m.get('controller')} | tracker {m.get('tracker')} | "
        f"{m.get('frames')} frames, {m.get('sim_time_s', 0):.1f} s sim in {m.get('wall_time_s', 0):.1f} s"
        f" (RTF {m.get('real_time_factor') or 0:.2f})"
    )
    for k in SUMMARY_KEYS:
        v = m.get(k) or {}
        if v.get("mean") is not None:
            print(f"  {k:<26} mean {v['mean']:8.3f}  p95 {v['p95']:8.3f}  max {v['max']:8.3f}")
    print(
        f"  controller fallbacks {m.get('controller_fallbacks')}, joint-limit violations "
        f"{m.get('joint_limit_violations')}, min scope-liver clearance "
        f"{m.get('min_scope_liver_clearance_mm') or float('nan'):.1f} mm"
    )


def _run_one(scene_cfg, run_cfg, out: Path | None, quiet: bool) -> dict:
    from lapservo.loop import run_closed_loop

    res = run_closed_loop(scene_cfg, run_cfg, out, progress=not quiet)
    return res.metrics


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    cmd, rest = (argv[0], argv[1:]) if argv else ("demo", [])
    ap = argparse.ArgumentParser(prog=f"lapservo {cmd}")
    if cmd in ("run", "compare"):
        ap.add_argument("scene", type=Path, help="scene TOML file (scenes/*.toml)")
    if cmd == "compare":
        ap.add_argument("--controllers", default="open_loop,stacked,thesis")
    _common(ap)
    ns = ap.parse_args(rest)
    from lapservo.loop import PlanError, with_overrides

    try:
        if cmd == "demo":
            scene_cfg, run_cfg = demo_configs()
        else:
            scene_cfg, run_cfg = load_scene_config(ns.scene), load_run_config(ns.scene)
        out = ns.out or Path("runs") / (scene_cfg.name if cmd != "demo" else "demo")
        over = dict(
            tracker=ns.tracker,
            seconds=ns.seconds,
            seed=ns.seed,
            record=False if ns.no_record else None,
        )
        if cmd == "compare":
            names = [c.strip() for c in ns.controllers.split(",") if c.strip()]
            bad = [c for c in names if c not in CONTROLLERS]
            if bad:
                raise ConfigError(f"--controllers: unknown {bad}; allowed {', '.join(CONTROLLERS)}")
            table = {}
            for name in names:
                print(f"== {name}")
                m = _run_one(
                    scene_cfg,
                    with_overrides(run_cfg, controller=name, **over),
                    out / name,
                    ns.quiet,
                )
                _print_summary(m)
                table[name] = m
            write_comparison(out, table)
            print(f"wrote {out / 'comparison.md'} and {out / 'comparison.json'}")
            return 0
        m = _run_one(
            scene_cfg, with_overrides(run_cfg, controller=ns.controller, **over), out, ns.quiet
        )
        _print_summary(m)
        print(
            f"wrote {out}/metrics.json, summary.png" + ("" if ns.no_record else ", recording.rrd")
        )
        return 0
    except (ConfigError, PlanError, FileNotFoundError) as e:
        print(f"lapservo {cmd}: {e}", file=sys.stderr)
        return 2


def write_comparison(out: Path, table: dict) -> None:
    """``comparison.json`` as ``{"controllers": {NAME: metrics}}`` and a markdown table."""
    out.mkdir(parents=True, exist_ok=True)
    slim = {k: {kk: vv for kk, vv in v.items() if kk != "series"} for k, v in table.items()}
    (out / "comparison.json").write_text(json.dumps({"controllers": slim}, indent=1))
    cols = SUMMARY_KEYS
    lines = [
        "| controller | " + " | ".join(f"{c} mean / p95" for c in cols) + " | fallbacks |",
        "|---" * (len(cols) + 2) + "|",
    ]
    for name, m in slim.items():
        cells = []
        for c in cols:
            v = m.get(c) or {}
            cells.append("n/a" if v.get("mean") is None else f"{v['mean']:.2f} / {v['p95']:.2f}")
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {m.get('controller_fallbacks')} |")
    (out / "comparison.md").write_text("\n".join(lines) + "\n")


__all__ = ["demo_configs", "main", "write_comparison"]
