"""The layout of a run's recording in the Rerun viewer (one function, as Rerun's examples do).

Top, left to right: the 3-D scene (tabs: an overview from about 0.45 m on a light background,
and a close view from behind the scope: frustum, image plane, trocar, ROI), the scope image
pinned to its bounds, and the event log with the run's summary, configuration and provenance.
Bottom, across the whole width: the plots in tabs (servo, tracker and controller, scenario,
developer diagnostics), two a row, one unit per plot: every entity under ``plots/`` ends in the
unit of its panel (:data:`PANELS`).

The plots span the width because the viewer labels a time axis only in steps of 1 s, 10 s,
..., and only where they are far enough apart (none at 48 points a second, all at 70): a 10 s
run gets its +1s ... +9s labels in a plot about 700 points wide (a 1600-point window gives
about 780), and only "+0s" in the half-width plots of before. They carry no legend over the
data: the title names each series' colour and the health bound's
(:func:`lapservo.recording_style.series_key`; hovering a line names it too). In a comparison
each run has a colour of its own, named in the titles, and a run's several series (view
error, twist, ...) go from that colour to lighter shades in the order the title names them.
"""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb

from lapservo.recording_style import SERIES_NAMES, run_key, series_key

#: The plot panels: (tab, origin entity, title, unit). The origin's name carries the unit.
PANELS = (
    ("servo", "plots/view_error_px", "view error [px]", "px"),
    ("servo", "plots/pose_deviation_mm", "pose deviation, position [mm]", "mm"),
    ("servo", "plots/pose_deviation_deg", "pose deviation, orientation [deg]", "deg"),
    ("servo", "plots/rcm_error_mm", "RCM (trocar) error [mm]", "mm"),
    ("servo", "plots/roi_visible_fraction", "ROI visible fraction [1]", "fraction"),
    ("tracker & controller", "plots/tracker_error_px", "tracker error vs truth [px]", "px"),
    ("tracker & controller", "plots/tracker_valid_fraction", "tracker valid fraction [1]",
     "fraction"),
    ("tracker & controller", "plots/controller_triangles_count", "triangles used [count]",
     "count"),
    ("tracker & controller", "plots/controller_fallback_flag", "controller fallback [0/1]",
     "flag"),
    ("tracker & controller", "plots/twist_mm_s", "camera twist, linear [mm/s]", "mm_s"),
    ("tracker & controller", "plots/twist_deg_s", "camera twist, angular [deg/s]", "deg_s"),
    ("scenario", "plots/scenario_mm", "scenario drivers [mm]", "mm"),
    ("scenario", "plots/estimate_error_mm", "surface estimate error [mm]", "mm"),
    ("diagnostics", "plots/joints_rad", "joints [rad]", "rad"),
    ("diagnostics", "plots/timing_ms", "stage time [ms]", "ms"),
)


#: The 3-D views' background: light, so that the dark arm and scope stand out.
BACKGROUND = [236, 238, 242]


def _eye(eye: tuple[np.ndarray, np.ndarray] | None) -> rrb.EyeControls3D | None:
    if eye is None:
        return None
    return rrb.EyeControls3D(position=np.asarray(eye[0], float),
                             look_target=np.asarray(eye[1], float), eye_up=[0, 0, 1])


def nice_range(lo: float, hi: float, pad: float = 0.06) -> tuple[float, float] | None:
    """A plot's value range around the data's [lo, hi] (0 included) whose ends are labelled
    ticks: the viewer labels only the multiples of one power of ten d, and only where they are
    far enough apart, so the end is the next multiple of d while the data span at most 4 d,
    else 10 d (data up to 8.2 deg get 0 and 10, not a lone "0"); ``pad`` of the span added at
    each end. None where there is no finite, non-zero span."""
    lo, hi = min(float(lo), 0.0), max(float(hi), 0.0)
    a = max(-lo, hi)
    if not (np.isfinite(lo) and np.isfinite(hi)) or a <= 0.0:
        return None
    d = 10.0 ** np.floor(np.log10(a))

    def up(x: float) -> float:
        m = x / d
        return float(np.ceil(m - 1e-9) if m <= 4.0 else 10.0) * d

    top, bottom = up(hi), up(-lo)
    span = top + bottom
    return (float(-bottom - pad * span), float(top + pad * span))


def _plot(origin: str, title: str, runs: list[str] | None,
          y_range: tuple[float, float] | None = None) -> rrb.TimeSeriesView:
    axis = None if y_range is None else rrb.ScalarAxis(range=tuple(map(float, y_range)))
    panel = origin.removeprefix("plots/")
    if runs is None:
        key = series_key(panel)
    else:  # a comparison: the runs' colours, and a run's series from dark to light
        key = run_key(panel, runs, SERIES_NAMES.get(panel))
    return rrb.TimeSeriesView(name=f"{title}  ·  {key}" if key else title, origin=origin,
                              plot_legend=rrb.PlotLegend(visible=False), axis_y=axis)


def plot_tabs(with_estimate: bool, active: int = 0, runs: list[str] | None = None,
              y_ranges: dict | None = None) -> rrb.Tabs:
    """The plot panels in their tabs, two a row (the estimate's panel only with an estimator),
    tab ``active`` shown, the colour key in each title; ``runs``: a comparison's (its runs in
    the colours of :func:`lapservo.recording_style.run_colors`); ``y_ranges``: origin ->
    (lo, hi), a panel's value range (the viewer's own fit where absent)."""
    y_ranges = y_ranges or {}
    tabs: dict[str, list] = {}
    for tab, origin, title, _unit in PANELS:
        if origin == "plots/estimate_error_mm" and not with_estimate:
            continue
        tabs.setdefault(tab, []).append(_plot(origin, title, runs, y_ranges.get(origin)))
    return rrb.Tabs(*[rrb.Grid(*views, name=tab, grid_columns=min(2, len(views)))
                      for tab, views in tabs.items()], active_tab=int(active))


def event_log(origin: str = "events") -> rrb.TextLogView:
    """The event log: sim time, level and text (the entity path, always ``events``, hidden)."""
    kinds = [("LogLevel", True), ("Body", True), ("EntityPath", False)]
    return rrb.TextLogView(name="events", origin=origin, columns=rrb.TextLogColumns(
        text_log_columns=[rrb.encodings.TextLogColumn(k, visible=v) for k, v in kinds]))


def blueprint(eye: tuple[np.ndarray, np.ndarray] | None = None,
              eye_close: tuple[np.ndarray, np.ndarray] | None = None,
              image_size: tuple[int, int] | None = None,
              with_estimate: bool = False, active: tuple[int, int, int] = (0, 0, 0),
              y_ranges: dict | None = None) -> rrb.Blueprint:
    """The default layout. ``eye`` / ``eye_close``: (position, look target) of the overview's
    and the close view's camera (world, m; None: the viewer's default); ``image_size`` (W, H):
    the scope image pinned to its bounds (px); ``with_estimate``: the estimate's panel;
    ``active``: the tab shown of the 3-D views, of the texts and of the plots; ``y_ranges``:
    the plots' value ranges (:func:`plot_tabs`)."""
    bounds = None
    if image_size is not None:
        bounds = rrb.VisualBounds2D(x_range=[0, image_size[0]], y_range=[0, image_size[1]])
    scene = rrb.Tabs(
        rrb.Spatial3DView(name="scene", origin="world", eye_controls=_eye(eye),
                          background=BACKGROUND),
        rrb.Spatial3DView(name="behind the scope", origin="world",
                          eye_controls=_eye(eye_close), background=BACKGROUND),
        active_tab=int(active[0]),
    )
    text = rrb.Tabs(
        event_log(),
        rrb.TextDocumentView(name="summary", origin="run/summary"),
        rrb.TextDocumentView(name="configuration", origin="run/config"),
        rrb.TextDocumentView(name="provenance", origin="run/provenance"),
        active_tab=int(active[1]),
    )
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                scene,
                rrb.Spatial2DView(name="scope image", origin="world/camera/image",
                                  visual_bounds=bounds),
                text,
                column_shares=[3, 3, 2],
            ),
            plot_tabs(with_estimate, active[2], y_ranges=y_ranges),
            row_shares=[1, 1],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="sim_time"),
    )


def blueprint_of_layout(layout: dict, active: tuple[int, int, int] = (0, 0, 0)) -> rrb.Blueprint:
    """The layout of a recording from its ``run/layout`` document (eyes, image size, estimate
    panel, the plots' value ranges), with other tabs shown (``active``, as :func:`blueprint`)."""
    def eye(v):
        return None if v is None else (np.asarray(v[0], float), np.asarray(v[1], float))

    size = layout.get("image_size")
    return blueprint(eye(layout.get("eye")), eye(layout.get("eye_close")),
                     None if size is None else (int(size[0]), int(size[1])),
                     bool(layout.get("with_estimate")), active,
                     {k: tuple(v) for k, v in (layout.get("y_ranges") or {}).items()})
