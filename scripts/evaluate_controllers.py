"""Evaluate the built-in controllers across seeded scenarios, through lapservo/ViewHold-v0.

    MUJOCO_GL=egl python scripts/evaluate_controllers.py --seeds 10 --seconds 4 \
        --out docs/data/evaluate_controllers.json

Each controller acts as a policy (lapservo.env.policies) on the same N seeds of
scenes/randomized.toml (one scenario per seed: breathing, retraction, forces, stiffness, tracker
noise, start offset, plan); the episodes are paired across controllers. Printed per controller:
the mean and 95 % t-interval over seeds of the episode return (minus the summed ROI view error
of the frames after each action, px) and of the episode's mean ROI view error (px, the
metrics.json metric), the paired difference of that error to the thesis controller's on the
same seeds (mean and 95 % t-interval: the scenario spread cancels), the worst RCM error and how
many episodes terminated early.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

import lapservo  # noqa: F401 - registers lapservo/ViewHold-v0
from lapservo.env import make_policy
from lapservo.env.policies import POLICIES
from lapservo.env.view_hold import ViewHoldEnv


def interval95(x) -> tuple[float, float]:
    """(mean, half-width of the 95 % t-interval) of the finite values."""
    from scipy.stats import t

    x = np.asarray([v for v in x if math.isfinite(v)], float)
    if len(x) < 2:
        return (float(x.mean()) if len(x) else float("nan")), float("nan")
    return float(x.mean()), float(t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))


def run_episode(env: ViewHoldEnv, policy, seed: int) -> dict:
    t0 = time.perf_counter()
    obs, info = env.reset(seed=seed)
    reset_s = info["reset_time_s"]
    ret, roi, rcm, n, end = 0.0, [], 0.0, 0, "truncated"
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        ret += r
        n += 1
        if "roi_view_error_px" in info:
            roi.append(info["roi_view_error_px"])
            rcm = max(rcm, info["rcm_error_mm"])
        if term or trunc:
            end = info.get("termination", "truncated")
            break
    return {
        "seed": seed,
        "return": ret,
        "roi_view_error_px": float(np.nanmean(roi)) if roi else float("nan"),
        "rcm_error_mm_max": rcm,
        "steps": n,
        "end": end,
        "reset_s": reset_s,
        "wall_s": time.perf_counter() - t0,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="randomized", help="packaged scene name or TOML path")
    ap.add_argument("--seeds", type=int, default=10, help="number of seeds (scenarios)")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=4.0, help="episode length (s)")
    ap.add_argument("--controllers", default=",".join(POLICIES), help="comma-separated")
    ap.add_argument("--tracker", default=None, help="klt | truth (default: the scene's)")
    ap.add_argument("--out", type=Path, default=None, help="write the episodes and the table as JSON")
    args = ap.parse_args(argv)

    names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    env = ViewHoldEnv(scene=args.scene, seconds=args.seconds, tracker=args.tracker,
                      observations=("uv",))
    episodes: dict[str, list[dict]] = {}
    t0 = time.perf_counter()
    for name in names:
        policy = make_policy(name, env)
        episodes[name] = [run_episode(env, policy, s) for s in seeds]
        print(f"{name}: {len(seeds)} episodes done ({time.perf_counter() - t0:.0f} s)", flush=True)
    env.close()

    ref = "thesis" if "thesis" in episodes else names[0]
    rows = {}
    for name, eps in episodes.items():
        diff = [e["roi_view_error_px"] - r["roi_view_error_px"] for e, r in zip(eps, episodes[ref], strict=True)]
        rows[name] = {
            "return": interval95([e["return"] for e in eps]),
            "roi_view_error_px": interval95([e["roi_view_error_px"] for e in eps]),
            f"roi_view_error_px_minus_{ref}": interval95(diff),
            "rcm_error_mm_max": max(e["rcm_error_mm_max"] for e in eps),
            "terminated": sum(e["end"] != "truncated" for e in eps),
            "n": len(eps),
        }
    print(f"\n{args.scene}, {len(seeds)} seeds ({seeds[0]}-{seeds[-1]}), {args.seconds:g} s episodes, "
          f"tracker {env.cfg.tracker.kind if args.tracker is None else args.tracker}")
    print("| controller | episode return (mean +- 95 %) | ROI view error px (mean +- 95 %) "
          f"| minus {ref}'s, paired (px) | max RCM error mm | terminated early |")
    print("|---|---|---|---|---|---|")
    for name, r in rows.items():
        (rm, rh), (em, eh) = r["return"], r["roi_view_error_px"]
        dm, dh = r[f"roi_view_error_px_minus_{ref}"]
        paired = "-" if name == ref else f"{dm:+.2f} +- {dh:.2f}"
        print(f"| {name} | {rm:.0f} +- {rh:.0f} | {em:.2f} +- {eh:.2f} | {paired} | "
              f"{r['rcm_error_mm_max']:.3f} | {r['terminated']} of {r['n']} |")
    resets = [e["reset_s"] for eps in episodes.values() for e in eps]
    print(f"reset (scenario applied, no rebuild): median {np.median(resets) * 1e3:.0f} ms, "
          f"max {max(resets) * 1e3:.0f} ms; total {time.perf_counter() - t0:.0f} s")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()},
                                        "table": rows, "episodes": episodes}, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
