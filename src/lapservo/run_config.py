"""Run-level TOML sections: ``[plan]``, ``[controller]``, ``[tracker]``, ``[run]``.

They live in the same scene files as the scene sections (see :mod:`lapservo.config`, which skips
them) and use its validating loader, so a bad value gives one error naming the file and key.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lapservo.config import _f, load_section


@dataclass(frozen=True)
class PlanSection:
    """Reference camera path gamma(t) about the trocar (lapservo.trajectory)."""

    kind: str = _f("circle", choices=("hold", "sweep", "circle", "waypoints"))
    duration_s: float = _f(10.0, range=(0.1, 1e5), doc="one pass (sweep out-and-back, one circle)")
    amplitude_m: float = _f(0.005, range=(0.0, 0.1), doc="sweep length / circle radius of the tip")
    direction_deg: float = _f(0.0, range=(-360.0, 360.0), doc="sweep direction about the shaft")
    waypoints: list[list[float]] = _f(
        [], doc="rows (t_s, pan_deg, tilt_deg, roll_deg, depth_mm) for kind = 'waypoints'"
    )
    roi_region: str = _f("superior_medial", doc="liver region whose view must stay steady")
    roi_weight: float = _f(4.0, range=(0.0, 1000.0), doc="painted weight of ROI triangles")
    min_visible_fraction: float = _f(
        0.6, range=(0.0, 1.0), doc="plan refused if less of the ROI is in view at any time"
    )


@dataclass(frozen=True)
class ControllerSection:
    """View controller (lapservo.control.servo)."""

    name: str = _f("thesis", choices=("open_loop", "stacked", "averaged", "deformation", "thesis"))
    gain: float = _f(6.0, range=(0.0, 50.0), doc="1/s (6: best ROI error of 3, 6, 10 on the demo)")
    interaction: str = _f("current", choices=("current", "desired", "mean"))
    depth: str = _f("model", choices=("model", "image"), doc="depth of the tracked vertices")
    thesis_floor_px2: float = _f(2.0, range=(0.0, 1e6))
    deformation_floor: float = _f(0.02, range=(0.0, 100.0))
    min_triangles: int = _f(2, range=(1, 100000))
    weight_smoothing: float = _f(
        0.9,
        range=(0.0, 0.99),
        doc="low-pass alpha per frame on the areas behind the weights (0.9 at 30 Hz: tau 0.3 s)",
    )
    max_twist_change: tuple[float, float] = _f(
        (0.05, 0.5),
        range=(0.0, 100.0),
        length=2,
        doc="largest change of the feedback twist per second^2: (m/s^2, rad/s^2); no jumps",
    )
    rcm_subspace: bool = _f(
        True, doc="solve for the 4 trocar-feasible DoF (pan, tilt, roll, insertion), not 6"
    )
    latency_s: float = _f(0.0, range=(0.0, 1.0), doc="added measurement latency")
    pixel_noise_px: float = _f(0.0, range=(0.0, 20.0), doc="Gaussian noise on tracked pixels")


@dataclass(frozen=True)
class TrackerSection:
    """Vertex tracker (lapservo.tracking)."""

    kind: str = _f("klt", choices=("klt", "truth"))
    n_vertices: int = _f(120, range=(6, 5000), doc="tracked vertices, well spread over the view")
    roi_fraction: float = _f(
        0.4, range=(0.0, 1.0), doc="share of the tracked vertices spread over the ROI itself"
    )
    dropout: float = _f(0.0, range=(0.0, 0.9), doc="fraction of points dropped per frame")


@dataclass(frozen=True)
class RunSection:
    """Run length, seed, recording."""

    seconds: float = _f(8.0, range=(0.1, 3600.0))
    seed: int = _f(0, range=(0, 2**31 - 1))
    record: bool = _f(True)
    image_every: int = _f(1, range=(1, 1000), doc="log every k-th camera image to Rerun")
    metrics_every_s: float = _f(1.0, range=(0.1, 1e4), doc="metrics.json rewritten this often")


@dataclass(frozen=True)
class RunConfig:
    plan: PlanSection = field(default_factory=PlanSection)
    controller: ControllerSection = field(default_factory=ControllerSection)
    tracker: TrackerSection = field(default_factory=TrackerSection)
    run: RunSection = field(default_factory=RunSection)


def load_run_config(path: str | Path) -> RunConfig:
    """Read the run sections of a scene file (missing sections take their defaults)."""
    return RunConfig(
        plan=load_section(path, "plan", PlanSection),
        controller=load_section(path, "controller", ControllerSection),
        tracker=load_section(path, "tracker", TrackerSection),
        run=load_section(path, "run", RunSection),
    )
