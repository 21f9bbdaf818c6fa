"""``[tracker]``: which vertex tracker, how many vertices, injected noise; ``[tracker.klt]``:
the KLT tracker's own settings (defined once, in :mod:`lapservo.tracking.klt.config`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lapservo.plugins import is_import_path
from lapservo.schema import check_fields, param
from lapservo.tracking.klt.config import KLTConfig

#: The trackers that ship with lapservo.
BUILTIN_TRACKERS = ("klt", "truth")


@dataclass(frozen=True)
class TrackerConfig:
    """[tracker]: the tracker and the tracked vertex subset (pixels px)."""

    kind: str = param(
        "klt", doc="klt (markerless, OpenCV) | truth (ground truth) | 'package.module:Class'"
    )
    n_vertices: int = param(
        120, range=(6, 5000), doc="tracked vertices, well spread over the view"
    )
    roi_fraction: float = param(
        0.4, range=(0.0, 1.0), doc="share of the tracked vertices spread over the ROI itself"
    )
    dropout: float = param(
        0.0, range=(0.0, 0.9), doc="probability that a valid point is dropped, per frame"
    )
    pixel_noise_px: float = param(
        0.0, range=(0.0, 20.0), doc="std of Gaussian noise added to valid tracked pixels"
    )
    klt: KLTConfig = field(default_factory=KLTConfig)

    def __post_init__(self) -> None:
        check_fields(self)
        if not (self.kind in BUILTIN_TRACKERS or is_import_path(self.kind)):
            raise ValueError(
                f"key 'kind' = {self.kind!r} is not a tracker; choose one of "
                f"{BUILTIN_TRACKERS} or an import path 'package.module:ClassName'"
            )
