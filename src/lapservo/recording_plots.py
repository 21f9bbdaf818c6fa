"""The plots of a run's recording (a part of :class:`lapservo.recording.RunRecorder`): the
scalar series under ``plots/`` (buffered with the other per-frame rows), their names and
colours, constant lines (the health bounds), steps, and each panel's value range, from which
the layout's ranges are made when the recording closes
(:func:`lapservo.recording_blueprint.nice_range`)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from lapservo.recording_blueprint import nice_range
from lapservo.recording_style import BOUND_RGB, series_colors


class PlotLog:
    """The plot methods of a recorder that has ``rec`` (an ``rr.RecordingStream``), ``_add``
    (entity, kind, frame, time, row: buffered) and ``_ranges`` (panel -> [min, max])."""

    rec: rr.RecordingStream
    _ranges: dict[str, list[float]]

    def _add(self, entity: str, kind: str, index: int, t_s: float, row) -> None:
        raise NotImplementedError  # pragma: no cover - the recorder's

    def log_scalars(self, index: int, t_s: float, scalars: dict) -> None:
        """Scalars under plots/ at a frame: 'group/name' -> value (non-finite: not logged), or
        a name -> list of values (one entity, several series; names by log_series_names)."""
        for name, value in scalars.items():
            if np.ndim(value):
                v = np.asarray(value, dtype=float)
                self._add(f"plots/{name}", "scalar", int(index), float(t_s), v)
                if np.isfinite(v).any():
                    self._extend(name, float(np.nanmin(v)), float(np.nanmax(v)))
            elif value is not None and np.isfinite(value):
                self._add(f"plots/{name}", "scalar", int(index), float(t_s), float(value))
                self._extend(name, float(value), float(value))

    def _extend(self, name: str, lo: float, hi: float) -> None:
        """The value range of the panel (``plots/<panel>``) of series ``name`` grows to lo, hi."""
        r = self._ranges.setdefault("plots/" + name.split("/")[0], [lo, hi])
        r[0], r[1] = min(r[0], lo), max(r[1], hi)

    def log_steps(self, names: list[str]) -> None:
        """These plots/ series are drawn as steps (logged where they change, held between)."""
        for name in names:
            self.rec.log(f"plots/{name}", rr.SeriesLines(interpolation_mode="StepAfter"),
                         static=True)

    def log_constants(self, entity: str, value: float, n_frames: int, dt_frame: float,
                      name: str) -> None:
        """A constant line ``value`` over the whole run (e.g. a health bound) at ``entity``
        (under ``plots/``: its panel's range includes it)."""
        if entity.startswith("plots/") and np.isfinite(value):
            self._extend(entity.removeprefix("plots/"), float(value), float(value))
        self.rec.log(entity, rr.SeriesLines(names=[name], colors=[BOUND_RGB], widths=[1.0]),
                     static=True)
        last = max(int(n_frames) - 1, 0)
        self.rec.send_columns(
            entity,
            indexes=[rr.TimeColumn("frame", sequence=[0, last]),
                     rr.TimeColumn("sim_time", duration=[0.0, last * float(dt_frame)])],
            columns=rr.Scalars.columns(scalars=[float(value)] * 2))

    def log_series_names(self, groups: dict[str, list[str] | str]) -> None:
        """Static names and colours (:func:`lapservo.recording_style.series_colors`) of the
        scalar series under plots/ (a list: a grouped entity's, in order)."""
        for name, labels in groups.items():
            labels = [labels] if isinstance(labels, str) else list(labels)
            colors = series_colors(name, len(labels))
            self.rec.log(f"plots/{name}", rr.SeriesLines(names=labels, colors=colors),
                         static=True)

    def plot_ranges(self) -> dict[str, tuple[float, float]]:
        """Each panel's value range for the layout: its data and bounds with ends the viewer
        labels (panels without a finite, non-zero span are left to the viewer's own fit)."""
        ranges = {k: nice_range(*v) for k, v in self._ranges.items()}
        return {k: v for k, v in ranges.items() if v is not None}
