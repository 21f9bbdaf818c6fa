"""The recording's event log and summary document, from the frame records. Pure Python/numpy.

:class:`EventLog` turns each frame into the events that happen at it: the scenario's schedule
(retraction onset, hold, release, end), instruments entering and leaving, the view of the ROI
lost and regained, controller fallbacks and their end, and health bounds as they break (the
RCM and pose-deviation bounds per excursion, the view-lost time once it exceeds its bound).
:func:`summary_markdown` writes the run's summary panel from metrics.json's document.
"""

from __future__ import annotations

import math
from typing import Any

INFO, WARN = "INFO", "WARN"


def _finite(x: Any) -> bool:
    """A finite number (Python's or numpy's, any width)."""
    try:
        return x is not None and math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


class EventLog:
    """Events of a run, frame by frame.

    Args:
        schedule: (time s, text) of scheduled events, e.g. the retraction's.
        health: the ``[health]`` section (its bounds); dt_frame: the camera period (s).
    """

    def __init__(self, schedule: list[tuple[float, str]], health: Any, dt_frame: float) -> None:
        self.pending = sorted(schedule)
        self.h, self.dt = health, float(dt_frame)
        self.view_lost = False
        self.lost_s = 0.0
        self.lost_reported = False
        self.fallback = False
        self.over = {"rcm": False, "pose": False}
        self.shown: dict[str, bool] = {}

    def frame(self, t_s: float, metrics: dict, case: str, reason: str | None,
              instruments: dict[str, bool] | None = None) -> list[tuple[str, str]]:
        """The (level, text) events of the frame at ``t_s``: ``metrics`` its metric values,
        ``case`` the controller's case (``fallback``: no feedback, with its ``reason``),
        ``instruments`` name -> shown in the abdomen."""
        out: list[tuple[str, str]] = []
        while self.pending and self.pending[0][0] <= t_s + 0.5 * self.dt:
            out.append((INFO, self.pending.pop(0)[1]))
        for name, shown in (instruments or {}).items():
            if shown != self.shown.get(name, False):
                out.append((INFO, f"instrument {name} {'enters' if shown else 'leaves'}"))
            self.shown[name] = shown
        out += self._view(metrics)
        if (case == "fallback") != self.fallback:
            self.fallback = case == "fallback"
            out.append((WARN, f"controller fallback (no feedback): {reason or '?'}")
                       if self.fallback else (INFO, "controller feedback resumed"))
        out += self._bounds(metrics)
        return out

    def _view(self, m: dict) -> list[tuple[str, str]]:
        vis = m.get("roi_visible_fraction")
        lost = not (_finite(vis) and vis >= self.h.min_roi_visible_fraction)
        out = []
        if lost != self.view_lost:
            self.view_lost = lost
            out.append((WARN, f"view of the ROI lost: {100 * (vis or 0):.0f} % visible < "
                              f"{100 * self.h.min_roi_visible_fraction:.0f} %") if lost
                       else (INFO, f"view of the ROI regained: {100 * vis:.0f} % visible"))
        if lost:
            self.lost_s += self.dt
            if self.lost_s > self.h.max_view_lost_s and not self.lost_reported:
                self.lost_reported = True
                out.append((WARN, f"health: view lost for {self.lost_s:.2f} s in all > "
                                  f"health.max_view_lost_s = {self.h.max_view_lost_s} s"))
        return out

    def _bounds(self, m: dict) -> list[tuple[str, str]]:
        out = []
        for key, metric, bound, unit in (
            ("rcm", "rcm_error_mm", self.h.max_rcm_error_mm, "mm"),
            ("pose", "pose_deviation_mm", self.h.max_pose_deviation_mm, "mm"),
        ):
            v = m.get(metric)
            over = _finite(v) and v > bound
            if over and not self.over[key]:
                bound_key = "max_rcm_error_mm" if key == "rcm" else "max_pose_deviation_mm"
                out.append((WARN, f"health: {metric} {v:.2f} {unit} > health.{bound_key} = "
                                  f"{bound} {unit}"))
            elif self.over[key] and not over:
                out.append((INFO, f"{metric} back under its bound ({bound} {unit})"))
            self.over[key] = over
        return out


def _fmt(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


#: The summary's metrics: (metrics.json key, unit).
SUMMARY_METRICS = (
    ("roi_view_error_px", "px"), ("view_error_px", "px"), ("tracker_error_px", "px"),
    ("pose_deviation_mm", "mm"), ("pose_deviation_deg", "deg"), ("rcm_error_mm", "mm"),
    ("tracker_valid_fraction", "1"), ("estimate_error_mm", "mm"),
    ("estimate_roi_error_mm", "mm"),
)


def summary_markdown(doc: dict, scenario: dict | None, health: dict | None,
                     legend: str = "") -> str:
    """The run's summary panel (markdown) from metrics.json's document ``doc``: the scene,
    controller and tracker, the drawn scenario, the status and warnings, the final metrics,
    the health bounds and the image legend."""
    w = doc.get("warnings") or []
    lines = [
        f"# {doc.get('scene', '?')}: {doc.get('controller', '?')} + {doc.get('tracker', '?')}",
        "",
        f"**status: {doc.get('status', '?')}** ({doc.get('frames', '?')} frames, "
        f"{_fmt(doc.get('sim_time_s', '?'))} s simulated, seed {doc.get('seed', '?')}, "
        f"real-time factor {_fmt(doc.get('real_time_factor'))})",
        "",
        "## Warnings", "",
        *([f"- {x}" for x in w] or ["none"]),
        "", "## Final metrics", "", "| metric | mean | p95 | max | n |", "|---|---|---|---|---|",
    ]
    for key, unit in SUMMARY_METRICS:
        s = doc.get(key)
        if isinstance(s, dict) and "mean" in s:
            lines.append(f"| {key} [{unit}] | {_fmt(s.get('mean'))} | {_fmt(s.get('p95'))} | "
                         f"{_fmt(s.get('max'))} | {s.get('n', '')} |")
    lines += ["", f"controller fallbacks: {doc.get('controller_fallbacks', '?')}, joint-limit "
                  f"violations: {doc.get('joint_limit_violations', '?')}", ""]
    lines += ["## Scenario", ""] + [f"- {k}: {_fmt(v)}" for k, v in (scenario or {}).items()]
    lines += ["", "## Health bounds", ""] + [f"- {k} = {_fmt(v)}" for k, v in
                                             (health or {}).items()]
    if legend:
        lines += ["", "## Scope image legend", "", legend]
    return "\n".join(lines) + "\n"
