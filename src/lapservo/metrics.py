"""Per-frame metric series and their summaries (``metrics.json``), pure Python/numpy.

Stable names other tools read (issue 5): ``roi_view_error_px``, ``view_error_px``,
``rcm_error_mm``, ``pose_deviation_mm``, ``pose_deviation_deg``, ``tracker_error_px``, each
summarised as ``{"mean", "p95", "max"}`` over the frames where it is defined.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path

import numpy as np

REQUIRED = (
    "roi_view_error_px",
    "view_error_px",
    "rcm_error_mm",
    "pose_deviation_mm",
    "pose_deviation_deg",
    "tracker_error_px",
)


def summarize(values: list[float]) -> dict:
    """{"mean", "p95", "max", "n"} of the finite values (NaN entries are skipped; None if empty)."""
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"mean": None, "p95": None, "max": None, "n": 0}
    return {
        "mean": float(a.mean()),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
        "n": int(a.size),
    }


class MetricsLog:
    """Collects named per-frame series; :meth:`write` dumps summaries (and optionally series)."""

    def __init__(self) -> None:
        self.series: dict[str, list[float]] = {}

    def add(self, **values: float) -> None:
        for k, v in values.items():
            self.series.setdefault(k, []).append(float("nan") if v is None else float(v))

    def summary(self) -> dict:
        out = {k: summarize(v) for k, v in self.series.items()}
        for k in REQUIRED:
            out.setdefault(k, summarize([]))
        return out

    def write(self, path: Path, extra: dict | None = None, series: bool = False) -> dict:
        """Atomically write ``metrics.json`` (summary + ``extra``); returns what was written."""
        doc = dict(extra or {})
        doc.update(self.summary())
        if series:
            doc["series"] = {
                k: [None if not math.isfinite(x) else x for x in v] for k, v in self.series.items()
            }
        atomic_write_text(Path(path), json.dumps(doc, indent=1))
        return doc


@contextlib.contextmanager
def atomic_target(path: Path, suffix: str = ".tmp"):
    """Yield a uniquely named temp path in ``path``'s folder; on success it is renamed onto
    ``path`` atomically (readers see the old file or the new one, never a part; two writers
    never share a temp file), on an error (disk full) it is removed and the old file stays."""
    import tempfile

    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``path`` atomically (:func:`atomic_target`)."""
    with atomic_target(path) as tmp:
        Path(tmp).write_text(text)


def atomic_save_figure(fig, path: Path, dpi: int = 80) -> None:
    """Save a matplotlib figure to ``path`` atomically (:func:`atomic_target`)."""
    with atomic_target(path, suffix=Path(path).suffix) as tmp:
        fig.savefig(tmp, dpi=dpi)


def read_metrics(run_dir: Path) -> dict | None:
    """The metrics.json of a run folder, or None when it is missing or unreadable."""
    try:
        return json.loads((Path(run_dir) / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
