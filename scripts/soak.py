"""Soak test: many short closed-loop episodes across scenes, controllers and faults.

    MUJOCO_GL=egl python scripts/soak.py --episodes 1000 --seconds 1.5 --out out/soak.json

Each episode draws (seeded) a scene, a controller and faults: tracker dropout up to 0.9, pixel
noise up to 20 px, latency up to 0.2 s, a region force up to 100 N, the gain up to the allowed
maximum, and, where the scene has a ``[randomize]`` section, its scenario. It reports crashes
(exceptions), NaN in the metrics, RCM violations (> 1 mm), the run statuses, and whether every
episode that went badly (ROI error p95 > 40 px, view lost, RCM > 1 mm) was flagged degraded.
Scenes are built once per scene-level configuration and reused (``ClosedLoop(cfg, scene=...)``).
"""

from __future__ import annotations

import argparse
import json
import time
import traceback
from collections import Counter
from pathlib import Path

import numpy as np

SCENES = ("breathing", "retraction", "combined", "randomized")
CONTROLLERS = ("open_loop", "stacked", "averaged", "deformation", "thesis")


def draw_episode(rng: np.random.Generator, scenes) -> tuple[str, list[str], dict]:
    """(scene, --set overrides, description) of one episode."""
    scene = str(rng.choice(scenes))
    ctrl = str(rng.choice(CONTROLLERS))
    faults = {
        "dropout": float(rng.choice([0.0, 0.0, 0.3, 0.6, 0.9])),
        "noise_px": float(rng.choice([0.0, 0.0, 1.0, 5.0, 20.0])),
        "latency_s": float(rng.choice([0.0, 0.0, 0.05, 0.1, 0.2])),
        "force_n": float(rng.choice([0.0, 0.0, 10.0, 50.0, 100.0])),
        "gain": float(rng.choice([3.0, 6.0, 6.0, 20.0, 50.0])),
    }
    sets = [
        f"controller.name='{ctrl}'",
        f"controller.gain={faults['gain']}",
        f"controller.latency_s={faults['latency_s']}",
        f"tracker.dropout={faults['dropout']}",
        f"tracker.pixel_noise_px={faults['noise_px']}",
    ]
    return scene, sets, {"scene": scene, "controller": ctrl, **faults}


def main(argv=None) -> int:
    from lapservo.config import config_from_dict, config_to_dict, load_config
    from lapservo.loop import ClosedLoop, run_closed_loop
    from lapservo.resources import packaged_scenes, scene_path
    from lapservo.scene import build_scene

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=1.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenes", default=",".join(SCENES), help="comma-separated scene names")
    ap.add_argument("--out", type=Path, default=Path("out/soak.json"))
    args = ap.parse_args(argv)
    scenes = [s for s in args.scenes.split(",") if s in packaged_scenes()]
    rng = np.random.default_rng(args.seed)
    built: dict = {}
    rows, t0 = [], time.perf_counter()
    for i in range(args.episodes):
        scene, sets, desc = draw_episode(rng, scenes)
        base = load_config(scene_path(scene), [f"run.seconds={args.seconds}", "recording.enabled=false"])
        data = config_to_dict(base)
        if desc["force_n"] > 0:
            region = str(rng.choice(["superior_medial", "left_lobe", "right_lobe"]))
            d = rng.normal(size=3)
            d = (d / np.linalg.norm(d) * desc["force_n"]).tolist()
            data["forces"] = [*data.get("forces", []), {"region": region, "force_n": d,
                              "frame": "world", "start_s": 0.2, "end_s": args.seconds}]
            desc["force_region"] = region
        if data.get("randomize", {}).get("enabled"):  # the soak's faults, not the scene's draw
            data["randomize"].update(
                tracker_dropout=[desc["dropout"]] * 2, tracker_pixel_noise_px=[desc["noise_px"]] * 2
            )
            if desc["force_n"] > 0 and data["randomize"].get("force_scale"):
                # the soak's force as drawn: a scene's scale would take it past the allowed
                # 100 N, which the force's own check refuses at reset
                data["randomize"]["force_scale"] = [1.0, 1.0]
        cfg = config_from_dict(data, f"<soak {i}>", base.base_dir, sets)
        key = json.dumps({k: data.get(k) for k in ("liver", "arm", "placement", "render",
                                                    "physics", "breathing", "retraction",
                                                    "forces")}, sort_keys=True)
        row = {"episode": i, **desc}
        e0 = time.perf_counter()
        try:
            if key not in built:
                if len(built) >= 8:
                    built.pop(next(iter(built)))
                built[key] = build_scene(cfg)
            with ClosedLoop(cfg, scene=built[key]) as loop:
                res = run_closed_loop(cfg, loop=loop, seed=args.seed * 100_000 + i)
            m = res.metrics
            roi, rcm = m["roi_view_error_px"], m["rcm_error_mm"]
            nan = any(v is not None and not np.isfinite(v) for v in (rcm["max"], roi["max"]))
            lost = any("view of the ROI lost" in w for w in m["warnings"])
            bad = (roi["p95"] is not None and roi["p95"] > 40) or (rcm["max"] or 0) > 1.0 or lost
            row.update(status=m["status"], rcm_max_mm=rcm["max"], roi_p95_px=roi["p95"],
                       nan=nan, bad=bool(bad), flagged=m["status"] != "ok",
                       warnings=m["warnings"])
        except Exception as e:  # noqa: BLE001 - a crash is what the soak counts
            kind = "plan refused" if type(e).__name__ == "PlanError" else "crash"
            row.update(status=kind, error=f"{type(e).__name__}: {e}",
                       trace=traceback.format_exc()[-1500:])
        row["wall_s"] = time.perf_counter() - e0
        rows.append(row)
        print(f"{i:5d} {scene:10s} {desc['controller']:11s} drop {desc['dropout']:.1f} noise "
              f"{desc['noise_px']:4.0f} lat {desc['latency_s']:.2f} F {desc['force_n']:5.0f} "
              f"gain {desc['gain']:4.0f} -> {row['status']:11s} "
              f"rcm {row.get('rcm_max_mm') or float('nan'):.3f} mm", flush=True)
    wall = time.perf_counter() - t0
    ok_rows = [r for r in rows if "rcm_max_mm" in r]
    summary = {
        "episodes": len(rows),
        "seconds_per_episode": args.seconds,
        "wall_time_s": wall,
        "status_counts": dict(Counter(r["status"] for r in rows)),
        "crashes": sum(r["status"] == "crash" for r in rows),
        "plans_refused": sum(r["status"] == "plan refused" for r in rows),
        "nan_episodes": sum(bool(r.get("nan")) for r in ok_rows),
        "rcm_max_mm": max((r["rcm_max_mm"] or 0.0 for r in ok_rows), default=None),
        "rcm_violations": sum((r["rcm_max_mm"] or 0.0) > 1.0 for r in ok_rows),
        "bad_episodes": sum(r["bad"] for r in ok_rows),
        "bad_but_not_flagged": sum(r["bad"] and not r["flagged"] for r in ok_rows),
    }
    print(json.dumps(summary, indent=1))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"summary": summary, "episodes": rows}, indent=1))
    print(f"wrote {args.out}")
    return 1 if summary["crashes"] or summary["nan_episodes"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
