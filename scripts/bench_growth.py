"""Cost growth of the closed loop: time per camera frame against tracked vertices, mesh vertices
and resolution (three one-factor sweeps around the default), as a table and a log-log figure.

    MUJOCO_GL=egl python scripts/bench_growth.py [--seconds 3] [--repeats 3] [--record]
        [--sweeps tracked,mesh,resolution] [--tracked 100,200,300,500,1000]
        [--mesh 600,1500,3000,6000,12226,25000,50000] [--resolutions 320x240,640x480,...]
        [--out docs/data/bench_growth.json] [--md docs/data/bench_growth.md]
        [--figure docs/img/cost_growth.png] [--cap-s 180]

The default point: the combined scene (breathing, retraction, a lateral force, thesis
controller, KLT), 320x240, tracker.n_vertices = 120, liver.target_vertices = 1500, recording
off. The tracked-vertex sweep runs on a 12,226-vertex liver (``--tracked-mesh``) so that 1000
vertices are in view. When the config has ``liver.physics_vertices``, the mesh sweep runs two
curves: the physics on the full rendered surface (0) and decoupled physics (1500 vertices).

Every run is the real loop (``lapservo.loop.run_closed_loop``) in a fresh process with one
BLAS/OpenCV thread; the points are run in rounds (each round every point once) so the machine's
drift spreads over all of them, and each point's numbers are medians over its runs: per stage
the median over the frames of a run (``t_<stage>_ms``; ``logging`` has no per-frame series, its
mean is used), the total is the median over the frames of the stages' sum (robust to other
jobs' pre-emption on a shared machine); the run's wall time per frame (what the real-time
factor sees) and CPU time per frame are kept too. A point whose runs have taken more than
``--cap-s`` gets no more runs (the table says so). The runs import the committed src/ of HEAD,
extracted at the start (``--snapshot tree``: a copy of the working tree's src/, ``none``: the
live one), so that edits others make to the checkout during the benchmark neither change the
code measured half-way nor get measured uncommitted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parents[1]
STAGE_ORDER = ("render", "physics", "track", "control", "ik", "metrics", "logging")
SWEEP_TITLES = {
    "tracked": "tracked vertices",
    "mesh": "mesh vertices",
    "resolution": "resolution (pixels)",
}
DEFAULTS = {"width": 320, "height": 240, "n_vertices": 120, "target_vertices": 1500}
TRACKED_MESH = 12226  # a liver with > 1000 vertices in the home view

# One run, printed as JSON on the last line. argv[1]: {"scene", "overrides", "record"}.
_RUN = r"""
import json, sys, tempfile, time
from pathlib import Path
import cv2, numpy as np
cv2.setNumThreads(1)
from lapservo.config import load_config
from lapservo.loop import ClosedLoop, run_closed_loop
from lapservo.resources import scene_path
a = json.loads(sys.argv[1])
ov = list(a["overrides"]) + [f"recording.enabled={'true' if a['record'] else 'false'}"]
cfg = load_config(scene_path(a["scene"]), ov)
t0 = time.perf_counter()
loop = ClosedLoop(cfg)
build_s = time.perf_counter() - t0
with tempfile.TemporaryDirectory() as tmp:
    try:
        c0 = time.process_time()
        res = run_closed_loop(cfg, Path(tmp) if a["record"] else None, loop=loop)
        cpu_s = time.process_time() - c0
        mesh_v = int(loop.scene.liver.n_vertices)
        phys = getattr(loop.scene, "physics_liver", None)  # the soft body's own surface
        phys_v = int(phys.n_vertices) if phys is not None else mesh_v
    finally:
        loop.close()
s, met = res.series, res.metrics
stages = sorted(k[2:-3] for k in s if k.startswith("t_") and k.endswith("_ms"))
med = {st: float(np.median(s[f"t_{st}_ms"])) for st in stages}
mean = {k: float(v) for k, v in (met.get("stage_time_ms") or {}).items() if v is not None}
if "logging" in mean and "logging" not in med:
    med["logging"] = mean["logging"]
per_frame = np.sum([s[f"t_{st}_ms"] for st in stages], axis=0) + mean.get("logging", 0.0)
n = max(int(res.frames), 1)
print(json.dumps({"frames": int(res.frames), "wall_s": float(met["wall_time_s"]),
    "rtf": float(met["real_time_factor"]), "build_s": build_s,
    "total_ms": float(np.median(per_frame)), "wall_ms": float(met["wall_time_s"]) / n * 1e3,
    "cpu_ms": cpu_s / n * 1e3,
    "n_tracked": int(met.get("n_tracked", -1)), "mesh_vertices": mesh_v,
    "physics_vertices": phys_v, "lapservo_file": __import__("lapservo").__file__,
    "status": met.get("status"),
    "stages_median_ms": med, "stages_mean_ms": mean}))
"""


# ----------------------------------------------------------------------------- the points


def has_physics_vertices(src_dir: Path | None = None) -> bool:
    """True when the config tree has ``liver.physics_vertices`` (decoupled physics): this
    process's lapservo, or (``src_dir``) the one the runs will use."""
    if src_dir is None:
        from lapservo.config import LiverSection

        return any(f.name == "physics_vertices" for f in dataclasses.fields(LiverSection))
    code = ("import dataclasses; from lapservo.config import LiverSection; print(any(f.name == "
            "'physics_vertices' for f in dataclasses.fields(LiverSection)))")
    env = dict(os.environ, PYTHONPATH=str(src_dir))
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=120, cwd=str(Path(src_dir).parent))
    if p.returncode != 0:
        raise RuntimeError(f"lapservo in {src_dir} does not import:\n{p.stderr[-2000:]}")
    return p.stdout.strip().endswith("True")


def _res(s: str) -> tuple[int, int]:
    w, h = (int(x) for x in s.lower().split("x"))
    return w, h


def make_points(
    sweeps=("tracked", "mesh", "resolution"),
    tracked=(100, 200, 300, 500, 1000),
    mesh=(600, 1500, 3000, 6000, 12226, 25000, 50000),
    resolutions=("320x240", "640x480", "960x720", "1280x960"),
    tracked_mesh: int = TRACKED_MESH,
    decoupled: bool | None = None,
    decoupled_vertices: int = 1500,
) -> list[dict]:
    """The points of the one-factor sweeps, each {sweep, curve, x_set, label, overrides}."""
    if decoupled is None:
        decoupled = has_physics_vertices()
    base = {
        "render.width": DEFAULTS["width"],
        "render.height": DEFAULTS["height"],
        "tracker.n_vertices": DEFAULTS["n_vertices"],
        "liver.target_vertices": DEFAULTS["target_vertices"],
    }
    if decoupled:  # the other sweeps at the default physics (on the full surface)
        base["liver.physics_vertices"] = 0
    pts = []

    def add(sweep, curve, x, label, **ov):
        o = dict(base, **{k.replace("__", "."): v for k, v in ov.items()})
        pts.append({"sweep": sweep, "curve": curve, "x_set": x, "label": label,
                    "overrides": [f"{k}={v}" for k, v in o.items()]})

    for sw in sweeps:
        if sw == "tracked":
            for n in tracked:
                add(sw, "default", int(n), str(n), tracker__n_vertices=int(n),
                    liver__target_vertices=int(tracked_mesh))
        elif sw == "mesh":
            curves = [("full-surface physics", 0)]
            if decoupled:
                curves.append((f"decoupled physics ({decoupled_vertices})", decoupled_vertices))
            for curve, pv in curves:
                for n in mesh:
                    ov = {"liver__target_vertices": int(n)}
                    if decoupled:
                        if pv and n < pv:
                            continue  # fewer vertices than the physics surface: not decoupled
                        # at n == pv the physics surface is the rendered one (0: the same run)
                        ov["liver__physics_vertices"] = pv if n > pv else 0
                    add(sw, curve if decoupled else "default", int(n), str(n), **ov)
        elif sw == "resolution":
            for r in resolutions:
                w, h = _res(r)
                add(sw, "default", w * h, f"{w}x{h}", render__width=w, render__height=h)
        else:
            raise ValueError(f"unknown sweep {sw!r}; sweeps: {', '.join(SWEEP_TITLES)}")
    return pts


# ----------------------------------------------------------------------------- running


def run_once(scene: str, overrides: list[str], seconds: float, record: bool,
             timeout_s: float, src_dir: Path | None = None) -> dict:
    """One closed-loop run in a fresh process (one BLAS/OpenCV thread) of the lapservo in
    ``src_dir`` (default: this checkout's src); its JSON line plus the load before it."""
    src_dir = Path(src_dir or HERE / "src")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(src_dir),
                                                       os.environ.get("PYTHONPATH", "")]),
               OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               OPENCV_FOR_THREADS_NUM="1")
    env.setdefault("MUJOCO_GL", "egl")
    arg = json.dumps({"scene": scene, "record": record,
                      "overrides": list(overrides) + [f"run.seconds={seconds}"]})
    load = os.getloadavg()[0]
    p = subprocess.run([sys.executable, "-c", _RUN, arg], env=env, capture_output=True,
                       text=True, timeout=timeout_s, cwd=str(src_dir.parent))
    if p.returncode != 0:
        raise RuntimeError(f"run {overrides} failed:\n{p.stderr[-3000:]}")
    return dict(json.loads(p.stdout.strip().splitlines()[-1]), load_1min=load)


def snapshot_src(dest: Path, mode: str = "head") -> Path | None:
    """The src/ the runs import, fixed for the whole benchmark even while others edit the
    checkout: ``head``: the committed src/ of HEAD (``git archive``, uncommitted edits left out),
    ``tree``: a copy of the working tree's src/, ``none``: the live src/ (None)."""
    import shutil

    out = Path(dest) / "src"
    if mode == "none":
        return None
    if mode == "tree":
        shutil.copytree(HERE / "src", out, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        return out
    if mode != "head":
        raise ValueError(f"snapshot mode {mode!r}: head | tree | none")
    import io
    import tarfile

    tar = subprocess.run(["git", "archive", "--format=tar", "HEAD", "src"], cwd=HERE,
                         capture_output=True, timeout=120, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as tf:
        tf.extractall(dest, filter="data")
    return out


def _median(xs):
    xs = [x for x in xs if x is not None and np.isfinite(x)]
    return float(np.median(xs)) if xs else float("nan")


def summarize(point: dict, runs: list[dict], repeats: int, capped: bool, error: str | None,
              failures: int = 0) -> dict:
    """One row: the point plus medians over its runs."""
    row = {k: point[k] for k in ("sweep", "curve", "x_set", "label", "overrides")}
    row.update(runs=len(runs), repeats=repeats, capped=capped, error=error, failures=failures)
    if not runs:
        row.update(x=float(point["x_set"]), total_ms=float("nan"), rtf=float("nan"),
                   wall_ms=float("nan"), cpu_ms=float("nan"),
                   stages_ms={}, stages_mean_ms={})
        return row
    stages = [s for s in STAGE_ORDER if any(s in r["stages_median_ms"] for r in runs)]
    stages += sorted({s for r in runs for s in r["stages_median_ms"]} - set(stages))
    row.update(
        frames=runs[0]["frames"],
        n_tracked=int(_median([r["n_tracked"] for r in runs])),
        mesh_vertices=int(_median([r["mesh_vertices"] for r in runs])),
        physics_vertices=int(_median([r["physics_vertices"] for r in runs])),
        total_ms=_median([r["total_ms"] for r in runs]),
        rtf=_median([r["rtf"] for r in runs]),
        build_s=_median([r["build_s"] for r in runs]),
        load_1min=_median([r.get("load_1min") for r in runs]),
        lapservo_file=runs[0].get("lapservo_file"),
        wall_ms=_median([r["wall_ms"] for r in runs]),
        cpu_ms=_median([r["cpu_ms"] for r in runs]),
        total_all_ms=[r["total_ms"] for r in runs],
        wall_all_ms=[r["wall_ms"] for r in runs],
        stages_ms={s: _median([r["stages_median_ms"].get(s) for r in runs]) for s in stages},
        stages_mean_ms={s: _median([r["stages_mean_ms"].get(s) for r in runs]) for s in stages},
    )
    # x on the axis: what was measured (the trackable vertices may fall short of the request)
    if point["sweep"] == "tracked":
        row["x"] = float(row["n_tracked"])
    elif point["sweep"] == "mesh":
        row["x"] = float(row["mesh_vertices"])
    else:
        row["x"] = float(point["x_set"])
    return row


def measure(points: list[dict], seconds: float, repeats: int, record: bool = False,
            scene: str = "combined", cap_s: float = 180.0, progress=None, checkpoint=None,
            src_dir: Path | None = None, max_failures: int = 2) -> list[dict]:
    """Run every point ``repeats`` times in rounds; a point whose runs have taken ``cap_s`` in
    all gets no more, one that failed ``max_failures`` times neither. ``checkpoint(rows)`` is
    called after every round (partial results)."""
    runs: list[list[dict]] = [[] for _ in points]
    spent = [0.0] * len(points)
    capped = [False] * len(points)
    fails: list[list[str]] = [[] for _ in points]
    rows: list[dict] = []
    for r in range(repeats):
        for i, pt in enumerate(points):
            if len(fails[i]) >= max_failures or len(runs[i]) >= repeats:
                continue
            if spent[i] >= cap_s:
                capped[i] = True
                continue
            t0 = time.perf_counter()
            last = None
            try:
                last = run_once(scene, pt["overrides"], seconds, record,
                                timeout_s=max(600.0, 3 * cap_s), src_dir=src_dir)
                runs[i].append(last)
            except (RuntimeError, subprocess.TimeoutExpired) as e:
                fails[i].append(str(e).strip().splitlines()[-1][:300])
            spent[i] += time.perf_counter() - t0
            if progress is not None:
                progress(f"round {r + 1}/{repeats} {pt['sweep']:>10} {pt['curve']:>24} "
                         f"{pt['label']:>9}: " + (f"{last['total_ms']:7.1f} ms/frame, RTF "
                         f"{last['rtf']:.2f} ({time.perf_counter() - t0:.0f} s, load "
                         f"{last['load_1min']:.2f})" if last else f"FAILED {fails[i][-1]}"))
        rows = []
        for i, pt in enumerate(points):
            gave_up = bool(fails[i]) and (len(fails[i]) >= max_failures or not runs[i])
            rows.append(summarize(pt, runs[i], repeats, capped[i],
                                  fails[i][-1] if gave_up else None, len(fails[i])))
        if checkpoint is not None:
            checkpoint(rows)
    return rows


# ----------------------------------------------------------------------------- analysis


def curves(rows: list[dict]) -> dict:
    """{(sweep, curve): rows sorted by x} of the rows with a result."""
    out: dict = {}
    for r in rows:
        if np.isfinite(r["total_ms"]):
            out.setdefault((r["sweep"], r["curve"]), []).append(r)
    return {k: sorted(v, key=lambda r: r["x"]) for k, v in out.items()}


def local_slopes(xs, ys) -> list[float]:
    """d log y / d log x between consecutive points (len - 1 values; nan where undefined)."""
    out = []
    for i in range(len(xs) - 1):
        x0, x1, y0, y1 = xs[i], xs[i + 1], ys[i], ys[i + 1]
        ok = x0 > 0 and x1 > 0 and y0 > 0 and y1 > 0 and x1 != x0
        out.append(math.log(y1 / y0) / math.log(x1 / x0) if ok else float("nan"))
    return out


def fit_slope(xs, ys) -> float:
    """Least-squares slope of log y on log x over the whole curve."""
    pts = [(math.log(x), math.log(y)) for x, y in zip(xs, ys, strict=True) if x > 0 and y > 0]
    if len(pts) < 2:
        return float("nan")
    lx, ly = np.array(pts).T
    if np.ptp(lx) == 0:
        return float("nan")
    return float(np.polyfit(lx, ly, 1)[0])


def add_slopes(rows: list[dict]) -> dict:
    """Set each row's ``slope_total`` / ``slope_stages`` (from the previous point of its curve);
    returns the curve-wide fitted slopes {"sweep/curve": {"total": s, stage: s, ...}}."""
    fits = {}
    for (sw, cv), rs in curves(rows).items():
        xs = [r["x"] for r in rs]
        st_names = [s for s in rs[0]["stages_ms"]]
        tot = local_slopes(xs, [r["total_ms"] for r in rs])
        per = {s: local_slopes(xs, [r["stages_ms"].get(s, float("nan")) for r in rs])
               for s in st_names}
        for i, r in enumerate(rs):
            r["slope_total"] = tot[i - 1] if i else None
            r["slope_stages"] = {s: per[s][i - 1] for s in st_names} if i else None
        f = {"total": fit_slope(xs, [r["total_ms"] for r in rs])}
        f.update({s: fit_slope(xs, [r["stages_ms"].get(s, float("nan")) for r in rs])
                  for s in st_names})
        fits[f"{sw}/{cv}"] = f
    return fits


def _fmt(v, nd=1):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return ""
    return f"{v:.{nd}f}"


def markdown(rows: list[dict], meta: dict) -> str:
    """The tables (one per sweep and curve), Markdown."""
    lines = [
        f"Closed loop, combined scene, {meta['seconds']:g} s simulated per run, median of "
        f"{meta['repeats']} fresh-process runs per point, recording "
        f"{'on' if meta['record'] else 'off'}; ms per camera frame (stages: median over the "
        "frames of a run, `logging`: its mean); total: the median over the frames of the stages' "
        "sum; slope: d log(total) / d log(x) from the previous point; wall: the run's wall "
        "time / frames (what the real-time factor RTF sees: pre-emption by other jobs "
        "included); CPU: the process's CPU time / frames (all threads: the llvmpipe "
        "renderer's too); load: the 1-minute load average before the runs (median).",
        "",
    ]
    for (sw, cv), rs in curves(rows).items():
        title = SWEEP_TITLES[sw] + ("" if cv == "default" else f", {cv}")
        fixed = {
            "tracked": f"320x240, liver.target_vertices = {rs[0].get('mesh_vertices', '')}",
            "mesh": "320x240, tracker.n_vertices = 120",
            "resolution": "tracker.n_vertices = 120, liver.target_vertices = 1500",
        }[sw]
        lines += [f"### {title} ({fixed})", ""]
        stages = [s for s in STAGE_ORDER if s in rs[0]["stages_ms"]]
        head = ["x", "tracked", "mesh verts", "physics verts", *stages, "**total**", "slope",
                "wall", "RTF", "CPU",
                "runs", "load"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
        for r in rs:
            note = f"{r['runs']}/{r['repeats']}" + (" (capped)" if r.get("capped") else "")
            note += f", {r['failures']} failed" if r.get("failures") else ""
            cells = [r["label"], str(r.get("n_tracked", "")), str(r.get("mesh_vertices", "")),
                     str(r.get("physics_vertices", "")), *(_fmt(r["stages_ms"].get(s), 2) for s in stages),
                     f"**{_fmt(r['total_ms'])}**", _fmt(r.get("slope_total"), 2),
                     _fmt(r["wall_ms"]), _fmt(r["rtf"], 2), _fmt(r.get("cpu_ms")), note,
                     _fmt(r.get("load_1min"), 1)]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    failed = [r for r in rows if r.get("error")]
    for r in failed:
        lines.append(f"- {r['sweep']} {r['curve']} {r['label']}: failed ({r['error']})")
    return "\n".join(lines).rstrip() + "\n"


MAIN_STAGES = ("render", "physics", "track", "metrics", "control", "ik")
_COLOURS = {"total": "k", "render": "tab:blue", "physics": "tab:red", "track": "tab:green",
            "metrics": "tab:purple", "control": "tab:orange", "ik": "tab:brown",
            "logging": "tab:gray"}


def figure(rows: list[dict], path: Path, meta: dict) -> None:
    """Three log-log panels (tracked, mesh, resolution): total and the main stages, local
    slopes of the total written on each segment, curve-wide slopes in the legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    from lapservo.metrics import atomic_save_figure

    cs = curves(rows)
    sweeps = [s for s in SWEEP_TITLES if any(k[0] == s for k in cs)]
    fig, axes = plt.subplots(1, len(sweeps), figsize=(5.4 * len(sweeps), 6.0), squeeze=False)
    for ax, sw in zip(axes[0], sweeps, strict=True):
        keys = [k for k in cs if k[0] == sw]
        for j, key in enumerate(keys):
            rs = cs[key]
            ls = "-" if j == 0 else "--"
            xs = [r["x"] for r in rs]
            tag = "" if key[1] == "default" else f", {key[1].split(' ')[0]}"
            tot = [r["total_ms"] for r in rs]
            ax.plot(xs, tot, ls, color="k", lw=2.2, marker="o",
                    label=f"total{tag} (slope {fit_slope(xs, tot):.2f})")
            for x0, x1, y0, y1, s in zip(xs[:-1], xs[1:], tot[:-1], tot[1:], local_slopes(xs, tot),
                                         strict=True):
                if np.isfinite(s):
                    ax.annotate(f"{s:.2f}", (math.sqrt(x0 * x1), math.sqrt(y0 * y1)),
                                textcoords="offset points", xytext=(0, 7 if j == 0 else -13),
                                ha="center", fontsize=8, color="k", fontweight="bold")
            for st in MAIN_STAGES:
                ys = [r["stages_ms"].get(st, float("nan")) for r in rs]
                if not any(np.isfinite(y) and y > 0.08 * t for y, t in zip(ys, tot, strict=True)):
                    continue  # below 8 % of the total everywhere: left out
                ax.plot(xs, ys, ls, color=_COLOURS[st], lw=1.2, marker=".",
                        label=f"{st}{tag} ({fit_slope(xs, ys):.2f})")
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain = matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}")
        ax.yaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(plain)
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.xaxis.set_major_formatter(plain)
        ax.set_xlabel(SWEEP_TITLES[sw] + (", measured" if sw == "tracked" else ""))
        ax.set_ylabel("ms per camera frame")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2,
                  title="stage (fitted slope over the curve)", title_fontsize=7.5)
        if sw == "resolution":
            labels = {r["x"]: r["label"] for k in keys for r in cs[k]}
            ax.set_xticks(sorted(labels))
            ax.set_xticklabels([labels[x] for x in sorted(labels)], fontsize=7.5)
            ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        else:
            ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    loads = [r["load_1min"] for r in rows if np.isfinite(r.get("load_1min", float("nan")))]
    load = f"load {min(loads):.1f}-{max(loads):.1f}" if loads else ""
    fig.suptitle(f"lapservo closed loop: cost growth (combined scene, {meta['seconds']:g} s runs, "
                 f"median of {meta['repeats']}, {load} on {meta.get('cpus', '?')} cores; bold: "
                 "local slope d log t / d log x of the total)", fontsize=9.5)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_save_figure(fig, path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------- driver


def _git(*args) -> str | None:
    try:
        return subprocess.run(["git", *args], cwd=HERE, capture_output=True, text=True,
                              timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def _write_text(path: Path, text: str) -> None:
    from lapservo.metrics import atomic_target

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_target(path) as tmp:
        Path(tmp).write_text(text)


def run_benchmark(points, seconds=3.0, repeats=3, record=False, scene="combined", cap_s=180.0,
                  out: Path | None = None, md: Path | None = None, fig: Path | None = None,
                  progress=None, src_dir: Path | None = None, snapshot: str = "none") -> dict:
    """Measure ``points`` with the lapservo in ``src_dir`` (None: this checkout's src/; see
    :func:`snapshot_src`, whose mode ``snapshot`` names); write the JSON (after every round),
    the Markdown and the figure."""
    meta = {"benchmark": "cost_growth", "scene": scene, "seconds": seconds, "repeats": repeats,
            "record": record, "cap_s": cap_s, "commit": _git("rev-parse", "--short", "HEAD"),
            "modified_src": (_git("status", "--short", "--", "src") or "").splitlines(),
            "physics_vertices_key": has_physics_vertices(src_dir), "cpus": os.cpu_count(),
            "python": platform.python_version(), "load_start": list(os.getloadavg()),
            "started": time.strftime("%Y-%m-%d %H:%M:%S"), "snapshot": snapshot,
            "dirty_src_ignored": snapshot == "head"}

    def doc_of(rows):
        fits = add_slopes(rows)
        return dict(meta, load_end=list(os.getloadavg()), fitted_slopes=fits, rows=rows)

    def checkpoint(rows):
        if out is not None:
            _write_text(out, json.dumps(doc_of(rows), indent=1, default=float))

    rows = measure(points, seconds, repeats, record, scene, cap_s, progress, checkpoint,
                   src_dir=src_dir)
    doc = doc_of(rows)
    doc["finished"] = time.strftime("%Y-%m-%d %H:%M:%S")
    doc["markdown"] = markdown(rows, meta)
    if out is not None:
        _write_text(out, json.dumps(doc, indent=1, default=float))
    if md is not None:
        _write_text(md, doc["markdown"])
    if fig is not None and rows:
        figure(rows, fig, meta)
    return doc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3, help="fresh-process runs per point")
    ap.add_argument("--record", action="store_true", help="with the Rerun recording")
    ap.add_argument("--scene", default="combined", help="packaged scene name or TOML file")
    ap.add_argument("--sweeps", default="tracked,mesh,resolution")
    ap.add_argument("--tracked", default="100,200,300,500,1000")
    ap.add_argument("--tracked-mesh", type=int, default=TRACKED_MESH,
                    help="liver.target_vertices of the tracked-vertex sweep")
    ap.add_argument("--mesh", default="600,1500,3000,6000,12226,25000,50000")
    ap.add_argument("--resolutions", default="320x240,640x480,960x720,1280x960")
    ap.add_argument("--decoupled", choices=("auto", "on", "off"), default="auto",
                    help="mesh sweep: also the decoupled-physics curve (auto: when "
                    "liver.physics_vertices exists)")
    ap.add_argument("--cap-s", type=float, default=180.0,
                    help="a point gets no more runs once its runs took this long in all")
    ap.add_argument("--snapshot", choices=("head", "tree", "none"), default="head",
                    help="the code measured: HEAD's committed src/ (default), a copy of the "
                    "working tree's src/ taken at the start, or the live src/")
    ap.add_argument("--out", type=Path, default=HERE / "docs/data/bench_growth.json")
    ap.add_argument("--md", type=Path, default=HERE / "docs/data/bench_growth.md")
    ap.add_argument("--figure", type=Path, default=HERE / "docs/img/cost_growth.png")
    ap.add_argument("--replot", action="store_true",
                    help="no runs: the table and figure again from the JSON at --out")
    args = ap.parse_args(argv)
    if args.replot:
        doc = json.loads(args.out.read_text())
        rows = doc["rows"]
        doc["fitted_slopes"] = add_slopes(rows)
        doc["markdown"] = markdown(rows, doc)
        _write_text(args.out, json.dumps(doc, indent=1, default=float))
        _write_text(args.md, doc["markdown"])
        figure(rows, args.figure, doc)
        print(doc["markdown"])
        print(f"wrote {args.out}, {args.md}, {args.figure}")
        return 0
    import tempfile

    with tempfile.TemporaryDirectory(prefix="bench_growth_") as tmp:
        src = snapshot_src(Path(tmp), args.snapshot)
        key = has_physics_vertices(src)
        decoupled = {"auto": key, "on": True, "off": False}[args.decoupled]
        if decoupled and not key:
            ap.error("--decoupled on: this lapservo has no liver.physics_vertices")
        points = make_points(
            [s.strip() for s in args.sweeps.split(",") if s.strip()],
            [int(x) for x in args.tracked.split(",")],
            [int(x) for x in args.mesh.split(",")],
            [s.strip() for s in args.resolutions.split(",")],
            args.tracked_mesh, decoupled,
        )
        print(f"{len(points)} points x {args.repeats} runs of {args.seconds:g} s, code: "
              f"{args.snapshot}; load {os.getloadavg()[0]:.2f}", file=sys.stderr)
        doc = run_benchmark(points, args.seconds, args.repeats, args.record, args.scene,
                            args.cap_s, args.out, args.md, args.figure,
                            progress=lambda s: print(s, file=sys.stderr, flush=True),
                            src_dir=src, snapshot=args.snapshot)
    print(doc["markdown"])
    print("fitted slopes (d log t / d log x over each curve):")
    for k, f in doc["fitted_slopes"].items():
        print(f"  {k}: " + ", ".join(f"{s} {v:.2f}" for s, v in f.items() if np.isfinite(v)))
    print(f"load {doc['load_start'][0]:.2f} at the start, {doc['load_end'][0]:.2f} at the end")
    print(f"wrote {args.out}, {args.md}, {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
