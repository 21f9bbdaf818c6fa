"""The recording's colour legend: one class id per kind of mark, with its name and colour.

Logged once as an ``rr.AnnotationContext`` at ``world`` (and at the root of a comparison), so
that the viewer names every point, outline and arrow of the scope image and of the 3-D view
(hover a mark, or select the entity, to read its class). The per-frame rows then carry 2-byte
class ids instead of 4-byte colours.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from lapservo.loop.record import STAGES

if TYPE_CHECKING:
    import rerun as rr

#: class id -> (name, RGB)
CLASSES = {
    1: ("tracked, valid", (40, 220, 40)),
    2: ("tracked, invalid", (230, 40, 40)),
    3: ("reference IM0(t)", (0, 200, 255)),
    4: ("truth (ground-truth projection)", (255, 255, 255)),
    5: ("ROI now (true outline)", (255, 200, 0)),
    6: ("ROI reference outline", (0, 200, 255)),
    7: ("error: tracked -> reference (ROI)", (255, 120, 200)),
    8: ("estimated ROI (projection)", (190, 90, 255)),
    9: ("ROI vertex (3-D)", (255, 200, 0)),
}
TRACKED_VALID, TRACKED_INVALID, REFERENCE, TRUTH = 1, 2, 3, 4
ROI_NOW, ROI_REFERENCE, ERROR_ARROW, ESTIMATE_ROI, ROI_VERTEX = 5, 6, 7, 8, 9


def annotation_context() -> rr.AnnotationContext:
    """The legend as an annotation context (class ids, names, colours)."""
    import rerun as rr  # Rerun: deferred, a run without a recording never loads it

    return rr.AnnotationContext(
        [rr.AnnotationInfo(id=i, label=name, color=rgb) for i, (name, rgb) in CLASSES.items()]
    )


def legend_markdown() -> str:
    """The legend as a markdown table (the scope image's colours), for the summary panel."""
    rows = [f"| {name} | rgb{rgb} |" for name, rgb in CLASSES.values()]
    return "| mark | colour |\n|---|---|\n" + "\n".join(rows) + (
        "\n\nTriangles: the controller's weight, blue (low) to yellow (high).")


def weight_colors(w: np.ndarray) -> np.ndarray:
    """(T,) weights -> (T, 3) uint8 colours, blue (low) to yellow (high), by rank-free scaling."""
    w = np.asarray(w, dtype=float)
    k = int(0.95 * (w.size - 1))
    top = float(np.partition(w, k)[k]) if w.size and w.max() > 0 else 1.0  # ~95th percentile
    u = np.clip(w / max(top, 1e-12), 0.0, 1.0)
    return np.stack([255 * u, 200 * u + 40, 255 * (1 - u)], axis=1).astype(np.uint8)


#: The error colour map's stops: 0, ``max_mm`` / 2, ``max_mm``: white, blue, red (no green or
#: orange: the tracked and the ROI vertices are); its green channel falls all the way.
ERROR_STOPS = np.array([[235, 235, 245], [40, 90, 255], [230, 30, 30]], float)


def error_colors(err_mm: np.ndarray, max_mm: float = 10.0) -> np.ndarray:
    """(M,) errors (mm; NaN: as large as ``max_mm``) -> (M, 3) uint8 colours: white at 0, blue
    at ``max_mm`` / 2, red at ``max_mm`` and above, linear between."""
    u = np.clip(np.nan_to_num(np.asarray(err_mm, float), nan=max_mm) / max_mm, 0.0, 1.0)
    u = u.reshape(-1, 1)
    lo = u < 0.5
    a = np.where(lo, 2 * u, 2 * u - 1)
    rgb = np.where(lo, (1 - a) * ERROR_STOPS[0] + a * ERROR_STOPS[1],
                   (1 - a) * ERROR_STOPS[1] + a * ERROR_STOPS[2])
    return np.round(rgb).astype(np.uint8)


#: The plots' series colours (Okabe and Ito's palette, told apart with colour blindness) and
#: their names in the panels' titles; red is kept for the health bounds.
SERIES_RGB = {
    "blue": (0, 114, 178), "orange": (230, 159, 0), "green": (0, 158, 115),
    "pink": (204, 121, 167), "sky blue": (86, 180, 233), "yellow": (240, 228, 66),
}
BOUND_RGB = (200, 30, 30)

#: The health bound drawn on a plot (``plots/<panel>/health_bound``): panel -> its name.
BOUNDS = {
    "view_error_px": "health bound (ROI p95)",
    "pose_deviation_mm": "health bound (max)",
    "rcm_error_mm": "health bound (max)",
    "roi_visible_fraction": "view lost below",
    "tracker_valid_fraction": "health bound (min mean)",
}

#: The series of each plot entity under ``plots/`` (its name, or a grouped entity's names in
#: order), drawn in the colours of :data:`SERIES_RGB` in order (a child entity's one series:
#: the next colour of its panel).
SERIES = {
    "view_error_px": ["ROI", "all vertices"],
    "pose_deviation_mm": ["pose deviation"],
    "pose_deviation_deg": ["pose deviation"],
    "rcm_error_mm": ["RCM error"],
    "roi_visible_fraction": ["ROI visible"],
    "tracker_error_px": ["tracker error"],
    "tracker_valid_fraction": ["valid"],
    "controller_triangles_count": ["triangles"],
    "controller_fallback_flag": ["fallback"],
    "twist_mm_s": ["vx", "vy", "vz"],
    "twist_deg_s": ["wx", "wy", "wz"],
    "scenario_mm": ["retraction depth", "breathing displacement"],
    "estimate_error_mm/all": ["all"],
    "estimate_error_mm/roi": ["ROI"],
    "estimate_error_mm/roi_untracked": ["ROI, untracked"],
    "joints_rad": [f"q{i + 1}" for i in range(6)],
}

#: Every plot entity's series names: :data:`SERIES` and the stage times' (from the loop). The
#: recording logs them and the titles' keys name them. Here, not in the blueprint module, so
#: that a run without a recording never imports Rerun.
SERIES_NAMES = {**SERIES, "timing_ms": list(STAGES[:-1])}


def series_colors(entity: str, n: int | None = None) -> list[tuple[int, int, int]]:
    """The colours of the series of plot entity ``entity`` (under ``plots/``; ``n`` series
    where :data:`SERIES` does not list it): the palette in order, a panel's child entities
    after each other."""
    names = list(SERIES_RGB.values())
    panel = entity.split("/")[0]
    start = 0
    for key, labels in SERIES.items():  # the children listed before it in its panel
        if key == entity:
            break
        if key.split("/")[0] == panel and "/" in key:
            start += len(labels)
    k = len(SERIES.get(entity, [])) if n is None else int(n)
    return [names[(start + i) % len(names)] for i in range(k)]


def series_key(panel: str) -> str:
    """The colour key of a panel (a ``plots/`` entity and its children) for its title: each
    series' colour and name (:data:`SERIES_NAMES`; none for a single series), then its health
    bound's ("red: ...", :data:`BOUNDS`)."""
    bound = BOUNDS.get(panel)
    palette = {rgb: name for name, rgb in SERIES_RGB.items()}
    parts = []
    entries = [(k, labels) for k, labels in SERIES_NAMES.items() if k.split("/")[0] == panel]
    shown = [(lab, rgb) for k, labels in entries
             for lab, rgb in zip(labels, series_colors(k, len(labels)), strict=True)]
    if len(shown) > 1:
        parts = [f"{palette[rgb]}: {lab}" for lab, rgb in shown]
    if bound:
        parts.append(f"red: {bound}")
    return ", ".join(parts)


def run_colors(i: int, n: int) -> list[tuple[int, int, int]]:
    """The colours of run ``i``'s ``n`` series in a comparison: the run's palette colour
    (:data:`SERIES_RGB` in order), its later series lighter."""
    base = np.array(list(SERIES_RGB.values())[i % len(SERIES_RGB)], float)
    return [tuple(int(round(c)) for c in base + (255 - base) * min(0.6, 0.3 * j))
            for j in range(int(n))]


def run_key(panel: str, runs: list[str], series: list[str] | None = None) -> str:
    """A comparison panel's colour key: each run's colour and name, then (a run's several
    ``series``) their order from the run's colour to lighter, then the bound's."""
    names = list(SERIES_RGB)
    key = ", ".join(f"{names[i % len(names)]}: {r}" for i, r in enumerate(runs))
    if series is not None and len(series) > 1:
        key += "; dark to light: " + ", ".join(series)
    if BOUNDS.get(panel):
        key += f"; red: {BOUNDS[panel]}"
    return key
