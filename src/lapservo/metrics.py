"""Per-frame metric series and their summaries (``metrics.json``), pure Python/numpy.

Stable names other tools read (issue 5): ``roi_view_error_px``, ``view_error_px``,
``rcm_error_mm``, ``pose_deviation_mm``, ``pose_deviation_deg``, ``tracker_error_px``, each
summarised as ``{"mean", "p95", "max"}`` over the frames where it is defined.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import secrets
from pathlib import Path

import numpy as np

from lapservo.faults import fault_point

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

    def write(self, path: Path, extra: dict | None = None, series: bool = False,
              final: bool = False) -> dict:
        """Atomically write ``metrics.json`` (summary + ``extra``); returns what was written.
        ``final``: the run's last write (it may use the reserved space, :func:`reserve_space`)."""
        doc = dict(extra or {})
        doc.update(self.summary())
        if series:
            doc["series"] = {
                k: [None if not math.isfinite(x) else x for x in v] for k, v in self.series.items()
            }
        atomic_write_text(Path(path), json.dumps(doc, indent=1), reserve=final,
                          fault="metrics_final" if final else "metrics")
        return doc


#: errno values of a full disk or an exhausted quota.
NO_SPACE = (errno.ENOSPC, errno.EDQUOT)
_RESERVES: dict[Path, Path] = {}


@contextlib.contextmanager
def atomic_target(path: Path, suffix: str = ".tmp", fault: str | None = None):
    """Yield a uniquely named temp path in ``path``'s folder; on success it is renamed onto
    ``path`` atomically (readers see the old file or the new one, never a part; two writers
    never share a temp file), on an error (disk full) it is removed and the old file stays.
    The temp file is created with mode 0666 less the user's umask (0644 typically), as
    ``open()`` creates files. ``fault``: a :mod:`lapservo.faults` point, after the write."""
    path = Path(path)
    while True:
        tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}{suffix}"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield str(tmp)
        if fault:
            fault_point(fault)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _atomic(path: Path, write, suffix: str, fault: str | None, reserve: bool) -> None:
    """``write(tmp)`` through :func:`atomic_target`; with ``reserve``, a full disk releases the
    folder's :func:`reserve_space` and the write is tried once more."""
    try:
        with atomic_target(path, suffix, fault) as tmp:
            write(tmp)
    except OSError as e:
        if not (reserve and e.errno in NO_SPACE and release_space(Path(path).parent)):
            raise
        with atomic_target(path, suffix, fault) as tmp:
            write(tmp)


def atomic_write_text(path: Path, text: str, *, reserve: bool = False, fault: str | None = None) -> None:
    """Write ``path`` atomically (:func:`atomic_target`); ``reserve``: a final file, that may
    use the folder's reserved space when the disk is full."""
    _atomic(Path(path), lambda tmp: Path(tmp).write_text(text), ".tmp", fault, reserve)


def atomic_save_figure(fig, path: Path, dpi: int = 80, *, reserve: bool = False,
                       fault: str | None = None) -> None:
    """Save a matplotlib figure to ``path`` atomically (:func:`atomic_target`)."""
    _atomic(Path(path), lambda tmp: fig.savefig(tmp, dpi=dpi), Path(path).suffix, fault, reserve)


def reserve_space(folder: Path, nbytes: int) -> bool:
    """Keep ``nbytes`` of ``folder``'s disk (at most half of what is free) for a run's final
    files, in a hidden file ``.reserve``: a final write that finds the disk full releases it
    and tries again (:func:`atomic_write_text` with ``reserve``). False when it cannot be made."""
    folder = Path(folder)
    path = folder / RESERVE_NAME
    try:
        st = os.statvfs(folder)
        n = int(min(nbytes, st.f_bavail * st.f_frsize // 2))
        with open(path, "wb") as f:
            f.write(bytes(n))  # written zeros: real blocks (a sparse file would reserve none)
            f.flush()
            os.fsync(f.fileno())
    except OSError:
        with contextlib.suppress(OSError):
            path.unlink()
        return False
    _RESERVES[folder.resolve()] = path
    return True


def release_space(folder: Path) -> bool:
    """Delete ``folder``'s reserve (True when there was one)."""
    path = _RESERVES.pop(Path(folder).resolve(), None)
    if path is None:
        return False
    with contextlib.suppress(OSError):
        path.unlink()
    return True


#: The file name of :func:`reserve_space`.
RESERVE_NAME = ".reserve"


def input_notes(info: dict, config: dict | None) -> list[str]:
    """What a run did other than asked without degrading it (``notes`` of metrics.json): a
    tracked subset smaller than ``tracker.n_vertices``. ``info``: the episode's info."""
    asked = (config or {}).get("tracker", {}).get("n_vertices")
    got = info.get("n_tracked")
    if asked is None or got is None or got >= asked:
        return []
    return [f"tracker.n_vertices = {asked} asked, {got} tracked: the well-spread liver vertices "
            "visible in the home view"]


def read_metrics(run_dir: Path) -> dict | None:
    """The metrics.json of a run folder, or None when it is missing or unreadable."""
    try:
        return json.loads((Path(run_dir) / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
