"""results.csv, summary.md and summary.png of a sweep: intervals over seeds and paired
differences between controllers on the same seeds."""

from __future__ import annotations

import csv
import io
from collections import defaultdict
from pathlib import Path

import numpy as np

from lapservo.metrics import atomic_save_figure, atomic_write_text
from lapservo.sweep.stats import MIN_N, mean_interval, paired_difference

#: The metrics summary.md reports (per-run mean over frames, then intervals over seeds).
SUMMARY = (
    ("roi_view_error_px_mean", "ROI view error [px]"),
    ("roi_tracked_view_error_px_mean", "tracked-ROI view error [px]"),
    ("view_error_px_mean", "whole-view error [px]"),
    ("pose_deviation_mm_mean", "pose deviation [mm]"),
    ("rcm_error_mm_max", "RCM error max [mm]"),
)
#: The paired statistics of the thesis's central claim.
PAIRED = SUMMARY[:3]


def write_csv(rows: list[dict], path: Path) -> None:
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    for r in sorted(rows, key=lambda r: (r["scene"], r["variant"], r["controller"], r["seed"])):
        w.writerow(r)
    atomic_write_text(Path(path), buf.getvalue())


def _groups(rows):
    g = defaultdict(lambda: defaultdict(dict))  # (scene, variant) -> controller -> seed -> row
    for r in rows:
        if r.get("status") in ("ok", "degraded"):
            g[(r["scene"], r["variant"])][r["controller"]][r["seed"]] = r
    return g


def pairs_of(controllers: list[str]) -> list[tuple[str, str]]:
    """thesis against every other controller when thesis is in the sweep, else neighbours."""
    if "thesis" in controllers:
        return [("thesis", c) for c in controllers if c != "thesis"]
    return list(zip(controllers[1:], controllers[:-1], strict=False))


def summary_markdown(rows: list[dict], controllers: list[str]) -> str:
    lines = ["# Sweep summary", "",
             "Mean over seeds with the 95 % t-interval in brackets; each run's value is its mean "
             "over frames (RCM: its maximum). Paired differences are taken seed by seed (the same "
             "scenario for both controllers); an interval that excludes 0 is marked **. No "
             f"interval is given for fewer than {MIN_N} seeds or for values without spread "
             "(the reason is in parentheses), and such a difference is never marked.", ""]
    status = defaultdict(int)
    for r in rows:
        status[r.get("status")] += 1
    lines += ["Runs: " + ", ".join(f"{v} {k}" for k, v in sorted(status.items(), key=str)), ""]
    failed = [r for r in rows if r.get("status") == "failed"]
    if failed:
        lines += ["| failed run | error |", "|---|---|"]
        lines += [f"| {r['scene']} {r['controller']} seed {r['seed']} {r['variant']} | "
                  f"{r.get('error_type', '?')}: {str(r.get('error', '')).replace('|', '/')} |"
                  for r in sorted(failed, key=lambda r: (r["scene"], r["controller"], r["seed"]))]
        lines.append("")
    for (scene, variant), by_c in sorted(_groups(rows).items()):
        ctrls = [c for c in controllers if c in by_c] + [c for c in by_c if c not in controllers]
        lines += [f"## {scene}, variant {variant}", "",
                  "| controller | seeds | " + " | ".join(t for _, t in SUMMARY) + " |",
                  "|---|---|" + "---|" * len(SUMMARY)]
        for c in ctrls:
            cells = [mean_interval([r.get(k) for r in by_c[c].values()]).fmt(2 if "rcm" not in k else 3)
                     for k, _ in SUMMARY]
            lines.append(f"| {c} | {len(by_c[c])} | " + " | ".join(cells) + " |")
        prs = [(a, b) for a, b in pairs_of(ctrls) if a in by_c and b in by_c]
        if prs:
            lines += ["", "| paired difference | " + " | ".join(t for _, t in PAIRED) + " |",
                      "|---|" + "---|" * len(PAIRED)]
            for a, b in prs:
                cells = []
                for k, _ in PAIRED:
                    iv = paired_difference({s: r.get(k) for s, r in by_c[a].items()},
                                           {s: r.get(k) for s, r in by_c[b].items()})
                    cells.append(iv.fmt() + (" **" if iv.excludes_zero() else ""))
                lines.append(f"| {a} - {b} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def summary_figure(rows: list[dict], controllers: list[str], path: Path) -> None:
    import matplotlib  # deferred: matplotlib, only when the figures are written

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # matplotlib: only when a figure is drawn

    groups = sorted(_groups(rows).items())
    if not groups:
        return
    fig, axes = plt.subplots(1, len(groups), figsize=(4.2 * len(groups), 3.8), squeeze=False,
                             constrained_layout=True)
    for ax, ((scene, variant), by_c) in zip(axes[0], groups, strict=True):
        ctrls = [c for c in controllers if c in by_c] + [c for c in by_c if c not in controllers]
        ivs = [mean_interval([r.get("roi_view_error_px_mean") for r in by_c[c].values()])
               for c in ctrls]
        m = np.array([iv.mean for iv in ivs])
        err = np.array([[iv.mean - (iv.lo if iv.lo is not None else iv.mean) for iv in ivs],
                        [(iv.hi if iv.hi is not None else iv.mean) - iv.mean for iv in ivs]])
        ax.bar(range(len(ctrls)), m, yerr=err, capsize=4, color="tab:blue", alpha=0.8)
        ax.set_xticks(range(len(ctrls)), ctrls, rotation=30, ha="right")
        ax.set(title=f"{scene} ({variant})", ylabel="ROI view error [px], 95 % CI")
    try:
        atomic_save_figure(fig, Path(path), dpi=80)
    finally:
        plt.close(fig)


def paired_figure(rows: list[dict], controllers: list[str], path: Path) -> None:
    """Paired differences (first controller of each pair minus the second) of the ROI,
    tracked-ROI and whole-view errors with their 95 % intervals, one panel per scene."""
    import matplotlib  # deferred: matplotlib, only when the figures are written

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # matplotlib: only when a figure is drawn

    groups = sorted(_groups(rows).items())
    panels = []
    for (scene, variant), by_c in groups:
        ctrls = [c for c in controllers if c in by_c]
        prs = [(a, b) for a, b in pairs_of(ctrls) if a in by_c and b in by_c and b != "open_loop"]
        if prs:
            panels.append((scene, variant, by_c, prs))
    if not panels:
        return
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.6), squeeze=False,
                             constrained_layout=True, sharey=False)
    colors = ("tab:blue", "tab:orange", "tab:green")
    for ax, (scene, variant, by_c, prs) in zip(axes[0], panels, strict=True):
        for j, (k, label) in enumerate(PAIRED):
            ivs = [paired_difference({s: r.get(k) for s, r in by_c[a].items()},
                                     {s: r.get(k) for s, r in by_c[b].items()}) for a, b in prs]
            y = np.arange(len(prs)) + (j - 1) * 0.25
            m = np.array([iv.mean for iv in ivs])
            lo = np.array([iv.lo if iv.lo is not None else iv.mean for iv in ivs])
            hi = np.array([iv.hi if iv.hi is not None else iv.mean for iv in ivs])
            ax.errorbar(m, y, xerr=[m - lo, hi - m], fmt="o", color=colors[j], capsize=3,
                        label=label.replace(" [px]", ""))
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_yticks(range(len(prs)), [f"{a} - {b}" for a, b in prs])
        ax.set(title=f"{scene} ({variant})", xlabel="paired difference [px], 95 % CI")
    axes[0][0].legend(loc="best", fontsize=8)
    try:
        atomic_save_figure(fig, Path(path), dpi=80)
    finally:
        plt.close(fig)


def write_reports(rows: list[dict], controllers: list[str], out: Path) -> None:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(rows, out / "results.csv")
    atomic_write_text(out / "summary.md", summary_markdown(rows, controllers))
    summary_figure(rows, controllers, out / "summary.png")
    paired_figure(rows, controllers, out / "paired.png")
