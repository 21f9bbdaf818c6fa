"""The layout of a run's recording in the Rerun viewer (one function, as Rerun's examples do).

Left: the 3-D scene (tabs: an overview from about 0.45 m on a light background, and a close
view from behind the scope: frustum, image plane, trocar, ROI), under it the event log and the
run's summary, configuration and provenance. Right: the scope image pinned to its bounds, under
it the plots in tabs (servo, tracker and controller, scenario, developer diagnostics), one unit
per plot: every entity under ``plots/`` ends in the unit of its panel (:data:`PANELS`).
"""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb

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

#: Where each panel's legend goes (inside the plot, a corner its data seldom reaches).
_LEGEND = {
    "plots/view_error_px": rrb.Corner2D.LeftTop,
    "plots/twist_mm_s": rrb.Corner2D.LeftTop,
    "plots/twist_deg_s": rrb.Corner2D.LeftTop,
    "plots/scenario_mm": rrb.Corner2D.RightTop,
    "plots/estimate_error_mm": rrb.Corner2D.RightTop,
    "plots/joints_rad": rrb.Corner2D.RightBottom,
    "plots/timing_ms": rrb.Corner2D.RightTop,
}

#: The 3-D views' background: light, so that the dark arm and scope stand out.
BACKGROUND = [236, 238, 242]


def _eye(eye: tuple[np.ndarray, np.ndarray] | None) -> rrb.EyeControls3D | None:
    if eye is None:
        return None
    return rrb.EyeControls3D(position=np.asarray(eye[0], float),
                             look_target=np.asarray(eye[1], float), eye_up=[0, 0, 1])


def _plot(origin: str, title: str) -> rrb.TimeSeriesView:
    corner = _LEGEND.get(origin, rrb.Corner2D.RightBottom)  # a bound's label: bottom right
    return rrb.TimeSeriesView(name=title, origin=origin, plot_legend=corner)


def plot_tabs(with_estimate: bool, active: int = 0) -> rrb.Tabs:
    """The plot panels in their tabs (the estimate's panel only with an estimator), tab
    ``active`` shown."""
    tabs: dict[str, list] = {}
    for tab, origin, title, _unit in PANELS:
        if origin == "plots/estimate_error_mm" and not with_estimate:
            continue
        tabs.setdefault(tab, []).append(_plot(origin, title))
    return rrb.Tabs(*[rrb.Grid(*views, name=tab, grid_columns=2) for tab, views in tabs.items()],
                    active_tab=int(active))


def blueprint(eye: tuple[np.ndarray, np.ndarray] | None = None,
              eye_close: tuple[np.ndarray, np.ndarray] | None = None,
              image_size: tuple[int, int] | None = None,
              with_estimate: bool = False, active: tuple[int, int, int] = (0, 0, 0)
              ) -> rrb.Blueprint:
    """The default layout. ``eye`` / ``eye_close``: (position, look target) of the overview's
    and the close view's camera (world, m; None: the viewer's default); ``image_size`` (W, H):
    the scope image pinned to its bounds (px); ``with_estimate``: the estimate's panel;
    ``active``: the tab shown of the 3-D views, of the texts and of the plots."""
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
        rrb.TextLogView(name="events", origin="events"),
        rrb.TextDocumentView(name="summary", origin="run/summary"),
        rrb.TextDocumentView(name="configuration", origin="run/config"),
        rrb.TextDocumentView(name="provenance", origin="run/provenance"),
        active_tab=int(active[1]),
    )
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(scene, text, row_shares=[3, 2]),
            rrb.Vertical(
                rrb.Spatial2DView(name="scope image", origin="world/camera/image",
                                  visual_bounds=bounds),
                plot_tabs(with_estimate, active[2]),
                row_shares=[1, 1],
            ),
            column_shares=[1, 1],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="sim_time"),
    )


def blueprint_of_layout(layout: dict, active: tuple[int, int, int] = (0, 0, 0)) -> rrb.Blueprint:
    """The layout of a recording from its ``run/layout`` document (eyes, image size, estimate
    panel), with other tabs shown (``active``, as :func:`blueprint`)."""
    def eye(v):
        return None if v is None else (np.asarray(v[0], float), np.asarray(v[1], float))

    size = layout.get("image_size")
    return blueprint(eye(layout.get("eye")), eye(layout.get("eye_close")),
                     None if size is None else (int(size[0]), int(size[1])),
                     bool(layout.get("with_estimate")), active)
