"""Benchmark the closed loop: per-stage time per camera frame and real-time factor, optionally
side by side with another checkout of lapservo (e.g. the commit before a change).

    MUJOCO_GL=egl python scripts/bench_loop.py [--seconds 5] [--repeats 3]
        [--baseline /path/to/old/checkout] [--sizes 320x240,640x480] [--out out/bench_loop.json]
    MUJOCO_GL=egl python scripts/bench_loop.py --scenes combined,thesis_liver --sizes 320x240

Runs the demo scene (breathing + retraction, thesis controller, KLT) without and with the
Rerun recording (``--record no|yes|both``). Each configuration runs ``--repeats`` times, this
code and the baseline alternating (each run in a fresh process, one BLAS/OpenCV thread), and
the table gives medians. ``--scenes`` runs scene files instead (packaged names or paths, this
code only), alternating between them, and gives each scene's frame rate relative to the first;
with ``--baseline``, ``--scenes NAME`` runs both codes on that one scene.

    python scripts/bench_loop.py --from A.json=serial --from B.json=pipelined --plot fig.png

draws the RTF medians (bars from the slowest to the fastest run) of earlier JSONs, grouped by
resolution; ``--plot`` with a run draws that run's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]

# One run, printed as JSON. Works with this API (ClosedLoop) and the one before it
# (run_closed_loop(scene_cfg, run_cfg, out) with loop_cli.demo_configs).
_RUN = r"""
import json, sys, tempfile, dataclasses
from pathlib import Path
import cv2, numpy as np
cv2.setNumThreads(1)
w, h, secs, record = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), sys.argv[4] == "1"
scene = sys.argv[5] if len(sys.argv) > 5 else ""
extra = json.loads(sys.argv[6]) if len(sys.argv) > 6 else []
with tempfile.TemporaryDirectory() as tmp:
    out = Path(tmp) if record else None
    try:  # this API (the configuration tree) or the one before it
        from lapservo.config import config_from_dict, load_config
        new_api = True
    except ImportError:
        new_api = False
    if new_api:
        from lapservo.cli import DEMO
        from lapservo.loop import run_closed_loop
        sets = [f"render.width={w}", f"render.height={h}", f"run.seconds={secs}",
                f"recording.enabled={'true' if record else 'false'}", *extra]
        if scene:
            from lapservo.resources import scene_path
            cfg = load_config(scene_path(scene), sets)
        else:
            cfg = config_from_dict(DEMO, "<demo>", ".", sets)
        res = run_closed_loop(cfg, out)
    else:  # run_closed_loop(scene_cfg, run_cfg, out); a scene from the checkout's scenes/
        from lapservo.loop import run_closed_loop
        from lapservo.loop_cli import demo_configs
        if scene:
            from lapservo.config import load_scene_config
            from lapservo.run_config import load_run_config
            path = scene if scene.endswith(".toml") else f"scenes/{scene}.toml"
            sc, rc = load_scene_config(path), load_run_config(path)
        else:
            sc, rc = demo_configs()
        sc = dataclasses.replace(sc, render=dataclasses.replace(sc.render, width=w, height=h))
        rc = dataclasses.replace(rc, run=dataclasses.replace(rc.run, seconds=secs, record=record))
        res = run_closed_loop(sc, rc, out)
s = res.series
stages = sorted(k[2:-3] for k in s if k.startswith("t_") and k.endswith("_ms"))
import lapservo
print(json.dumps({"rtf": res.metrics["real_time_factor"], "frames": res.frames,
    "lapservo_file": lapservo.__file__, "scene": res.metrics.get("scene"),
    "roi_view_error_px": res.metrics["roi_view_error_px"]["mean"],
    "stages_ms": {st: float(np.median(s[f"t_{st}_ms"])) for st in stages},
    "stage_mean_ms": res.metrics.get("stage_time_ms", {})}))
"""


def run_once(src: Path, w: int, h: int, seconds: float, record: bool, scene: str = "",
             sets: tuple = ()) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src / "src"), OPENBLAS_NUM_THREADS="1",
               OMP_NUM_THREADS="1", OPENCV_FOR_THREADS_NUM="1")
    env.setdefault("MUJOCO_GL", "egl")
    p = subprocess.run(
        [sys.executable, "-c", _RUN, str(w), str(h), str(seconds), "1" if record else "0", scene,
         json.dumps(list(sets))],
        env=env, capture_output=True, text=True, timeout=1800, cwd=str(src),
    )
    if p.returncode != 0:
        raise RuntimeError(f"benchmark run failed in {src}:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", type=Path, default=None, help="another lapservo checkout")
    ap.add_argument("--sizes", default="320x240,640x480")
    ap.add_argument("--scenes", default="",
                    help="scenes to compare (this code); with --baseline the one scene both run")
    ap.add_argument("--vary", default="", metavar="KEY=V1,V2",
                    help="compare values of one config key (this code, the demo or --scenes' first)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override for every run (repeatable)")
    ap.add_argument("--this-set", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override for this code's runs only (not --baseline's)")
    ap.add_argument("--record", choices=("no", "yes", "both"), default="both")
    ap.add_argument("--out", type=Path, default=Path("out/bench_loop.json"))
    ap.add_argument("--plot", type=Path, default=None, metavar="PNG",
                    help="draw the RTF medians of this run (or of --from) into a PNG")
    ap.add_argument("--from", dest="from_json", action="append", default=[],
                    metavar="JSON[=LABEL]", help="plot these earlier JSONs instead of running")
    args = ap.parse_args(argv)
    if args.from_json:
        if args.plot is None:
            ap.error("--from needs --plot PNG")
        files = [(Path(f.partition("=")[0]), f.partition("=")[2] or Path(f).stem)
                 for f in args.from_json]
        for path, _ in files:
            if not path.is_file():
                ap.error(f"--from {path}: no such file")
        plot([(json.loads(path.read_text()), label) for path, label in files], args.plot)
        print(f"wrote {args.plot}")
        return 0
    if sum(map(bool, (args.scenes and "," in args.scenes, args.baseline, args.vary))) > 1:
        ap.error("one comparison at a time: --scenes A,B, --baseline or --vary")
    sets = tuple(args.set)
    if args.vary:  # (label, source checkout, scene, overrides)
        key, _, vals = args.vary.partition("=")
        scene = args.scenes.split(",")[0] if args.scenes else ""
        variants = [(f"{key}={v}", HERE, scene, (*sets, f"{key}={v}")) for v in vals.split(",")]
    elif args.scenes and args.baseline is None:
        variants = [(sc, HERE, sc, sets) for sc in args.scenes.split(",")]
    elif args.baseline is not None:  # this code and the baseline's, on one scene (or the demo)
        variants = [("this", HERE, args.scenes, (*sets, *args.this_set)),
                    ("baseline", args.baseline.resolve(), args.scenes, sets)]
    else:
        variants = [("this", HERE, "", (*sets, *args.this_set))]
    sizes = [tuple(int(x) for x in s.split("x")) for s in args.sizes.split(",")]
    records = {"no": (False,), "yes": (True,), "both": (False, True)}[args.record]
    rows = []
    for w, h in sizes:
        for record in records:
            runs: dict = {v[0]: [] for v in variants}
            for _ in range(args.repeats):
                for name, src, scene, ov in variants:  # alternate: the drift hits all alike
                    runs[name].append(run_once(src, w, h, args.seconds, record, scene, ov))
            for name, rs in runs.items():
                stages = sorted({st for r in rs for st in r["stages_ms"]})
                rows.append({
                    "code": name,
                    "resolution": f"{w}x{h}",
                    "record": record,
                    "frames": rs[0]["frames"],
                    "scene": rs[0].get("scene"),
                    "lapservo_file": rs[0]["lapservo_file"],
                    "rtf_median": float(np.median([r["rtf"] for r in rs])),
                    "rtf_all": [r["rtf"] for r in rs],
                    "roi_view_error_px": [r["roi_view_error_px"] for r in rs],
                    "stages_ms_median": {
                        st: float(np.median([r["stages_ms"].get(st, np.nan) for r in rs]))
                        for st in stages
                    },
                    "logging_ms_mean_median": float(np.median(
                        [(r.get("stage_mean_ms") or {}).get("logging") or 0.0 for r in rs])),
                })
    print(f"{'code':>9} {'res':>8} {'rec':>5} {'RTF':>6}  stages (median ms/frame)")
    for r in rows:
        st = " ".join(f"{k} {v:.2f}" for k, v in r["stages_ms_median"].items())
        st += f" logging {r['logging_ms_mean_median']:.2f}"
        print(f"{r['code']:>9} {r['resolution']:>8} {str(r['record']):>5} {r['rtf_median']:6.2f}  {st}")
    ref = variants[-1][0] if args.baseline is not None else variants[0][0]
    if len(variants) > 1:
        print(f"\nRTF ratio to {ref} (medians):")
        for r in rows:
            if r["code"] == ref:
                continue
            b = next(x for x in rows if x["code"] == ref and x["resolution"] == r["resolution"]
                     and x["record"] == r["record"])
            r["rtf_ratio_to_" + ref] = r["rtf_median"] / b["rtf_median"]
            print(f"  {r['code']} {r['resolution']} record={r['record']}: "
                  f"{r['rtf_median'] / b['rtf_median']:.3f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"benchmark": "closed_loop", "seconds": args.seconds,
                                    "repeats": args.repeats, "load_avg": os.getloadavg(),
                                    "rows": rows}, indent=1))
    print(f"wrote {args.out}")
    if args.plot is not None:
        plot([(json.loads(args.out.read_text()), "")], args.plot)
        print(f"wrote {args.plot}")
    return 0


def plot(results: list[tuple[dict, str]], png: Path) -> None:
    """Grouped bars of RTF medians per resolution, one bar per (file, code, recording); the
    error bars span the slowest and the fastest run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bars = []  # (label, resolution, median, lo, hi)
    for doc, label in results:
        for r in doc["rows"]:
            rec = ", recording" if r["record"] else ""
            if r["code"] == "baseline":
                name = f"baseline, beside {label}" if label else "baseline"
            else:
                name = label or r["code"]
            bars.append((name + rec, r["resolution"], r["rtf_median"], min(r["rtf_all"]),
                         max(r["rtf_all"])))
    res = list(dict.fromkeys(b[1] for b in bars))
    labels = list(dict.fromkeys(b[0] for b in bars))
    width = 0.8 / len(labels)
    fig, ax = plt.subplots(figsize=(1.6 + 1.2 * len(res) * len(labels) ** 0.5, 3.6))
    for i, lab in enumerate(labels):
        pts = [(res.index(b[1]), b[2], b[3], b[4]) for b in bars if b[0] == lab]
        x = np.array([p[0] for p in pts]) - 0.4 + (i + 0.5) * width
        med = np.array([p[1] for p in pts])
        err = np.array([[p[1] - p[2] for p in pts], [p[3] - p[1] for p in pts]])
        ax.bar(x, med, width * 0.92, yerr=err, capsize=3, label=lab)
        for xi, m, top in zip(x, med, med + err[1], strict=True):
            ax.text(xi, top + 0.03, f"{m:.2f}", ha="center", va="bottom", fontsize=7)
    ax.axhline(1.0, color="0.4", lw=0.8, ls="--")
    ax.set_xticks(range(len(res)), res)
    ax.set_ylabel("real-time factor (median)")
    ax.set_ylim(0, 1.18 * max(b[4] for b in bars))
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title("closed loop: simulated seconds per wall-clock second", fontsize=9)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
