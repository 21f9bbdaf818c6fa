"""The goals table of the estimate study (issue 20) from a sweep folder's results.csv.

    lapservo sweep studies/estimation_core.toml --out runs/estimation   # or studies/estimation.toml
    python scripts/estimation_report.py runs/estimation [more sweep folders] [--json out.json]

Every comparison is paired on the seeds both sides have (the same drawn scenario), with a
95 % Student-t interval over those seeds (lapservo.sweep.stats: none below 3 seeds or without
spread). The rows, each against its goal:

- accuracy: the estimate's RMS error on the ROI vertices the tracker does not follow
  (``estimate_roi_untracked_error_mm``, mean over the run), per estimator, the thesis and stacked
  runs of one seed averaged first, noise-free variants, retraction and combined pooled (seeds of
  the two scenes are different scenarios); the fine-grid scene beside;
- whole ROI: thesis on the estimated ROI (``estimator:deform+features:estimated``) over stacked on
  the tracked features (``none``), ratio of ``roi_view_error_px`` means per seed; the whole view's
  ratio beside;
- noise: the ROI error's increase under 3 px noise, thesis + estimate minus stacked;
- harsh: the runs' status and the ROI ratio on scenes/harsh.toml;
- occlusion: the ROI error while an occluder is scheduled (its [start_s, end_s]), each occlusion
  scene (scenes/occlusion.toml, scenes/occlusion_two.toml) over the combined scene on the same
  seeds, per controller and variant.
A row whose runs are missing says so instead of a number.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from lapservo.sweep.stats import Interval, mean_interval
from lapservo.sweep.stats import paired_difference as diff

EST = "estimator:{}+features:estimated"
VIEW = "estimator:{}+features:estimated_view"
ESTIMATORS = ("rest", "rigid", "deform", "deform_depth")
BASE = ("retraction", "combined")
#: The scenes with instruments over the view; each is the combined scenario plus its
#: ``[[occluders]]`` (scenes/occlusion.toml: one, scenes/occlusion_two.toml: two).
OCCLUSION_SCENES = ("occlusion", "occlusion_two")
#: (label, variant) of the runs servoing on the estimate.
SERVO_VARIANTS = (("tracked features (no estimate)", "none"),
                  ("tracked features, deform's depths", "estimator:deform+depth:estimate"),
                  ("rest estimate", EST.format("rest")),
                  ("rigid estimate", EST.format("rigid")),
                  ("deform estimate", EST.format("deform")),
                  ("deform_depth estimate", EST.format("deform_depth")),
                  ("deform estimate + prediction", EST.format("deform") + "+feedforward:prediction"),
                  ("deform estimate, whole surface", VIEW.format("deform")),
                  ("deform estimate, whole surface + prediction",
                   VIEW.format("deform") + "+feedforward:prediction"))


def _on_the_estimate(variant: str) -> bool:
    """True for a variant that servoes on a deforming-surface estimate (``deform`` or
    ``deform_depth``, on the ROI or on the whole surface): the goals' subject. The tracked
    features and the ``rest`` / ``rigid`` baselines are reported beside."""
    return "features:estimated" in variant and "estimator:deform" in variant


def load_rows(folders: list[Path]) -> list[dict]:
    """The rows of every folder's results.csv (a run id found twice is kept once)."""
    rows, seen = [], set()
    for folder in folders:
        with open(folder / "results.csv", newline="") as f:
            for r in csv.DictReader(f):
                if r["run_id"] not in seen:
                    seen.add(r["run_id"])
                    rows.append(r)
    return rows


def _num(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return x if math.isfinite(x) else float("nan")


def index(rows: list[dict]) -> dict:
    """(scene, controller, variant) -> {seed: row} for the runs that finished (ok or degraded)."""
    out: dict = defaultdict(dict)
    for r in rows:
        if r.get("status") in ("ok", "degraded"):
            out[(r["scene"], r["controller"], r["variant"])][int(r["seed"])] = r
    return out


def per_seed(idx, scene, ctrl, variant, col) -> dict:
    return {s: _num(r.get(col)) for s, r in idx.get((scene, ctrl, variant), {}).items()}


def ratio(a: dict, b: dict) -> Interval:
    """Interval of a[seed] / b[seed] over the shared seeds."""
    return mean_interval([a[s] / b[s] for s in sorted(set(a) & set(b)) if b[s] > 0])


def _row(what, iv: Interval, goal: str, met: bool | None, note: str = "") -> dict:
    verdict = "no data" if iv.n == 0 else ("met" if met else ("missed" if met is not None else "-"))
    return {"what": what, "value": iv.fmt(2) if iv.n else "-", "n": iv.n, "goal": goal,
            "verdict": verdict, "note": note, "mean": iv.mean, "lo": iv.lo, "hi": iv.hi}


def accuracy_rows(idx) -> list[dict]:
    out = []
    col = "estimate_roi_untracked_error_mm_mean"
    goals = {"deform": 2.0, "deform_depth": 1.0}
    for scenes, label in ((BASE, "retraction + combined"), (("fine_grid",), "fine grid")):
        for est in ESTIMATORS:
            vals = []
            for scene in scenes:
                a = per_seed(idx, scene, "thesis", EST.format(est), col)
                b = per_seed(idx, scene, "stacked", EST.format(est), col)
                for s in sorted(set(a) | set(b)):
                    pair = [v for v in (a.get(s, np.nan), b.get(s, np.nan)) if np.isfinite(v)]
                    vals.append(float(np.mean(pair)) if pair else float("nan"))
            iv = mean_interval(vals)
            g = goals.get(est) if label != "fine grid" else None
            out.append(_row(f"untracked-ROI estimate error, {est}, {label} [mm]", iv,
                            f"<= {g}" if g else "reported", (iv.mean <= g) if g and iv.n else None))
    return out


def whole_roi_rows(idx) -> list[dict]:
    out = []
    for scene in BASE + ("fine_grid",) + OCCLUSION_SCENES:
        for est, v in SERVO_VARIANTS:
            r = ratio(per_seed(idx, scene, "thesis", v, "roi_view_error_px_mean"),
                      per_seed(idx, scene, "stacked", "none", "roi_view_error_px_mean"))
            # the goal is on servoing on an estimate of the deforming surface; the tracked
            # features and the rest / rigid baselines are reported beside
            goal = scene in BASE and _on_the_estimate(v)
            if r.n == 0 and not goal:
                continue  # a variant this scene did not run
            met = r.mean <= 0.85 and r.hi is not None and r.hi < 1.0
            out.append(_row(f"{scene}: ROI error, thesis on the {est} / stacked tracked",
                            r, "<= 0.85, interval below 1" if goal else "reported",
                            met if goal else None))
            w = ratio(per_seed(idx, scene, "thesis", v, "view_error_px_mean"),
                      per_seed(idx, scene, "stacked", "none", "view_error_px_mean"))
            out.append(_row(f"{scene}: whole view, thesis on the {est} / stacked tracked",
                            w, "<= 1.05" if goal else "reported", (w.mean <= 1.05) if goal else None))
        r = ratio(per_seed(idx, scene, "stacked", EST.format("deform"), "roi_view_error_px_mean"),
                  per_seed(idx, scene, "stacked", "none", "roi_view_error_px_mean"))
        out.append(_row(f"{scene}: ROI error, stacked on the deform estimate / stacked tracked", r,
                        "reported", None))
    return out


def noise_rows(idx) -> list[dict]:
    out = []
    col = "roi_view_error_px_mean"
    for scene in BASE:
        for est, v in (("deform", EST.format("deform")),
                       ("deform_depth", EST.format("deform_depth")),
                       ("deform (whole surface)", VIEW.format("deform"))):
            th = _increase(idx, scene, "thesis", v + "+noise:3", v, col)
            st = _increase(idx, scene, "stacked", "noise:3", "none", col)
            d = diff(th, st)
            out.append(_row(f"{scene}: ROI error increase under 3 px noise, thesis + {est} "
                            f"estimate minus stacked [px]", d, "<= 0", (d.mean <= 0) if d.n else None,
                            f"thesis + estimate {mean_interval(th.values()).fmt(2)}, "
                            f"stacked {mean_interval(st.values()).fmt(2)}"))
    return out


def _increase(idx, scene, ctrl, v_noisy, v_clean, col) -> dict:
    """Per seed: ``col`` of the noisy run minus the clean run of the same seed."""
    a, b = per_seed(idx, scene, ctrl, v_noisy, col), per_seed(idx, scene, ctrl, v_clean, col)
    return {s: a[s] - b[s] for s in sorted(set(a) & set(b))}


def harsh_rows(rows, idx) -> list[dict]:
    out = []
    by_var = defaultdict(list)
    for r in rows:
        if r["scene"] == "harsh":
            by_var[(r["controller"], r["variant"])].append(r.get("status"))
    for (ctrl, var), st in sorted(by_var.items()):
        ok = sum(s == "ok" for s in st)
        goal = _on_the_estimate(var) and "feedforward:prediction" in var
        # the goal: ok on at least 9 of every 10 seeds, with the estimate and its prediction
        met = ok * 10 >= 9 * len(st) if goal else None
        out.append({"what": f"harsh: status ok, {ctrl} {var}", "value": f"{ok} of {len(st)}",
                    "n": len(st), "goal": ">= 9 of 10" if goal else "reported",
                    "verdict": ("met" if met else "missed") if goal else "-", "note": "",
                    "mean": ok, "lo": None, "hi": None})
    for est, v in SERVO_VARIANTS:
        r = ratio(per_seed(idx, "harsh", "thesis", v, "roi_view_error_px_mean"),
                  per_seed(idx, "harsh", "stacked", "none", "roi_view_error_px_mean"))
        goal = _on_the_estimate(v) and "feedforward:prediction" in v  # + its prediction
        if r.n == 0 and not goal:
            continue
        out.append(_row(f"harsh: ROI error, thesis on the {est} / stacked tracked", r,
                        "<= 0.7" if goal else "reported", (r.mean <= 0.7) if r.n and goal else None))
    return out


def _metrics_file(row: dict | None) -> Path | None:
    """The run's metrics.json where its folder is on this machine, else None."""
    f = Path(row["run_dir"]) / "metrics.json" if row and row.get("run_dir") else None
    return f if f is not None and f.is_file() else None


def _window_means(idx, scene, ctrl, var, occ_scene="occlusion") -> dict:
    """Per seed: the mean ROI error of the ``scene`` run over the frames while the
    ``occ_scene`` run of the same seed, controller and variant has an occluder scheduled (the
    union of its items' [start_s, end_s])."""
    out = {}
    for s, r in idx.get((scene, ctrl, var), {}).items():
        src = idx.get((occ_scene, ctrl, var), {}).get(s)
        files = [_metrics_file(x) for x in (src, r)]
        if None in files:
            continue  # no per-frame series here (a CSV without its run folders)
        occ = json.loads(files[0].read_text())["config"]["occluders"]
        mm = json.loads(files[1].read_text())
        t = np.asarray(mm["series"]["t_s"], float)
        y = np.asarray(mm["series"]["roi_view_error_px"], float)
        inside = np.zeros(t.shape, bool)
        for o in occ:
            inside |= (t >= o["start_s"]) & (t <= o["end_s"])
        out[s] = float(np.nanmean(y[inside])) if inside.any() else float("nan")
    return out


def occlusion_rows(idx) -> list[dict]:
    """Per occlusion scene, controller and variant: the ROI error while occluded over the
    combined scene's on the same seeds (the same draw without the instruments), both windowed
    by the occlusion scene's schedule; judged for the variants servoing on the estimate,
    reported for the tracked features."""
    out = []
    for occ_scene in OCCLUSION_SCENES:
        variants = sorted({v for (sc, _c, v) in idx if sc == occ_scene})
        for ctrl in ("thesis", "stacked"):
            for var in variants:
                a = _window_means(idx, occ_scene, ctrl, var, occ_scene)
                b = _window_means(idx, "combined", ctrl, var, occ_scene)
                r = ratio(a, b)
                goal = _on_the_estimate(var)
                out.append(_row(f"{occ_scene}: ROI error while occluded / same seeds without, "
                                f"{ctrl} {var}", r, "<= 1.2" if goal else "reported",
                                (r.mean <= 1.2) if goal and r.n else None))
    return out


def write_csv(rows: list[dict], path: Path) -> None:
    """The rows as one CSV, sorted by scene, controller, variant and seed; the columns of all
    rows in their first order (a row without one leaves it empty), run_dir left out."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols and k != "run_dir"]
    key = lambda r: (r["scene"], r["controller"], r["variant"], int(r["seed"]))  # noqa: E731
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(sorted(rows, key=key))


def markdown(sections: dict) -> str:
    lines = []
    for title, rows in sections.items():
        lines += [f"### {title}", "", "| what | measured (95 % CI) | n | goal | verdict | note |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {r['what']} | {r['value']} | {r['n']} | {r['goal']} | {r['verdict']} | "
                  f"{r['note']} |" for r in rows]
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", type=Path, nargs="+", help="sweep folders (each holds results.csv)")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows as JSON here")
    ap.add_argument("--md", type=Path, default=None, help="also write the tables as markdown here")
    ap.add_argument("--csv", type=Path, default=None,
                    help="also write the runs the tables use (each run id once, the first folder's "
                         "first; without the machine's run_dir column) as one CSV here")
    args = ap.parse_args(argv)
    missing = [str(f) for f in args.folders if not (f / "results.csv").is_file()]
    if missing:
        print(f"estimation_report: no results.csv in {', '.join(missing)}: run the sweep first",
              file=sys.stderr)
        return 2
    rows = load_rows(args.folders)
    idx = index(rows)
    sections = {
        "Accuracy on the untracked ROI vertices": accuracy_rows(idx),
        "The whole ROI": whole_roi_rows(idx),
        "Tracker noise": noise_rows(idx),
        "Harsh scene": harsh_rows(rows, idx),
        "Occlusion": occlusion_rows(idx),
    }
    text = markdown(sections)
    print(text)
    if args.md:
        args.md.write_text(text)
    if args.csv:
        write_csv(rows, args.csv)
    if args.json:
        args.json.write_text(json.dumps(sections, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
