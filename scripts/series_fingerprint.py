"""Fingerprints of the loop's numbers, to show a refactor leaves them bit-identical.

    MUJOCO_GL=egl python scripts/series_fingerprint.py --out before.json
    ... change the code ...
    MUJOCO_GL=egl python scripts/series_fingerprint.py --compare before.json

Each case is one short run; its fingerprint is the SHA-256 of every per-frame series of
metrics.json (timings ``t_*_ms`` left out: wall clock) and of the tracked pixels, in a fixed
key order. The cases: the demo (KLT), the five controllers on two scenes with the KLT and the
truth tracker, the environment's thesis policy (its rewards and infos), and a 2-seed sweep's
results.csv (without the wall-clock column). ``--quick`` keeps one scene. Exit 1 on any
difference in a series the reference holds, naming the cases and the first differing series;
series the reference lacks (metrics added since) are listed as new.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

CONTROLLERS = ("open_loop", "stacked", "averaged", "deformation", "thesis")
SCENES = ("breathing", "combined")
TRACKERS = ("klt", "truth")


def _digest_series(series: dict) -> dict:
    out = {}
    for k in sorted(series):
        if k.startswith("t_") and k.endswith("_ms"):
            continue
        a = np.asarray(series[k], dtype=float)
        out[k] = hashlib.sha256(a.tobytes()).hexdigest()[:16]
    return out


def _run_case(scene: str | None, controller: str, tracker: str, seconds: float) -> dict:
    from lapservo.cli import load_cli_config
    from lapservo.loop import run_closed_loop

    sets = [f"run.seconds={seconds}", "recording.enabled=false",
            f"controller.name='{controller}'", f"tracker.kind='{tracker}'"]
    cfg = load_cli_config(scene, sets)
    uv = []
    res = run_closed_loop(cfg, None, observers=(lambda rec: uv.append(np.concatenate([rec.uv_tracked_px, rec.twist_cam[None, :2]], axis=None)),))
    d = _digest_series(res.series)
    d["_uv_tracked_px_twist"] = hashlib.sha256(np.concatenate([u.ravel() for u in uv]).tobytes()).hexdigest()[:16]
    return d


def _env_case(seconds: float) -> dict:
    import gymnasium as gym

    import lapservo  # noqa: F401 - registers the env
    from lapservo.env import make_policy

    env = gym.make("lapservo/ViewHold-v0", scene="randomized", seconds=seconds, tracker="truth")
    act = make_policy("thesis", env)
    obs, info = env.reset(seed=3)
    rewards, errs = [], []
    while True:
        obs, r, term, trunc, info = env.step(act(obs))
        rewards.append(r)
        errs.append(info.get("roi_view_error_px", np.nan))
        if term or trunc:
            break
    env.close()
    return {"rewards": hashlib.sha256(np.asarray(rewards).tobytes()).hexdigest()[:16],
            "roi_view_error_px": hashlib.sha256(np.asarray(errs, float).tobytes()).hexdigest()[:16],
            "n": str(len(rewards))}


def _sweep_case(seconds: float) -> dict:
    from lapservo.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "sw"
        rc = main(["sweep", "combined", "--controllers", "thesis,stacked", "--seeds", "0-1",
                   "--seconds", str(seconds), "--out", str(out), "--workers", "2",
                   "--set", "randomize.enabled=true",
                   "--set", "randomize.breathing_phase=[0.0, 1.0]"])
        text = (out / "results.csv").read_text()
    rows = list(csv.DictReader(io.StringIO(text)))
    clock = ("real_time_factor", "worker_pid", "run_dir")  # wall clock and where it ran
    keep = [k for k in (rows[0] if rows else {}) if "wall" not in k and k not in clock]
    canon = json.dumps([[r[k] for k in keep] for r in rows])
    return {"rc": str(rc), "results_csv": hashlib.sha256(canon.encode()).hexdigest()[:16],
            "n_rows": str(len(rows))}


def collect(quick: bool, seconds: float, sweep: bool, only: str | None = None) -> dict:
    cases = {"demo/klt": lambda: _run_case(None, "thesis", "klt", seconds)}
    for scene in SCENES[-1:] if quick else SCENES:
        for tr in TRACKERS:
            for c in CONTROLLERS:
                cases[f"{scene}/{c}/{tr}"] = (lambda s=scene, c=c, t=tr: _run_case(s, c, t, seconds))
    cases["env/thesis/truth"] = lambda: _env_case(seconds)
    if sweep:
        cases["sweep/2seeds"] = lambda: _sweep_case(seconds)
    out = {}
    for name, fn in cases.items():
        if only and not name.startswith(only):
            continue
        out[name] = fn()
        print(f"{name:32s} {hashlib.sha256(json.dumps(out[name], sort_keys=True).encode()).hexdigest()[:12]}",
              flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, help="write the fingerprints here (JSON)")
    ap.add_argument("--compare", type=Path, help="compare with fingerprints written earlier")
    ap.add_argument("--seconds", type=float, default=2.0, help="length of each run (s)")
    ap.add_argument("--quick", action="store_true", help="one scene instead of two")
    ap.add_argument("--no-sweep", action="store_true", help="leave out the sweep case")
    ap.add_argument("--only", default=None, help="run only the cases whose name starts so")
    args = ap.parse_args(argv)
    got = collect(args.quick, args.seconds, not args.no_sweep, args.only)
    if args.out:
        args.out.write_text(json.dumps({"seconds": args.seconds, "cases": got}, indent=1))
    if not args.compare:
        return 0
    ref = json.loads(args.compare.read_text())["cases"]
    bad, added = [], set()
    for name, d in got.items():
        if name not in ref:
            continue
        # A series the reference lacks is new (a metric added since): listed, not a difference.
        added |= set(d) - set(ref[name])
        diff = [k for k in sorted(ref[name]) if d.get(k) != ref[name][k]]
        if diff:
            bad.append(f"{name}: {', '.join(diff[:5])}{' ...' if len(diff) > 5 else ''}")
    missing = sorted(set(ref) - set(got))
    print(f"{len(got) - len(bad)} of {len(got)} cases bit-identical"
          + (f"; not run here: {', '.join(missing)}" if missing else ""))
    if added:
        print(f"  new series (not in the reference): {', '.join(sorted(added))}")
    for b in bad:
        print("  DIFFERS", b)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
