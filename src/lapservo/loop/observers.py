"""Observers of the closed loop's frame records: metrics.json, the Rerun recording, progress,
user callbacks. Each has ``on_start(loop)``, ``on_frame(loop, rec)`` and ``on_end(loop, error)``,
where ``loop`` is the loop's read-only :class:`lapservo.loop.view.LoopView` (camera, plan,
trocar, scope axes, rest geometry, frame period, wall clock), never the loop itself; none of
them changes what the loop computes."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lapservo.errors import OutputError  # noqa: F401 - re-exported here
from lapservo.loop.health import assess, status_of
from lapservo.loop.record import STAGES, FrameRecord
from lapservo.loop.view import LoopView
from lapservo.metrics import MetricsLog, input_notes
from lapservo.recording_observer import RecordingObserver  # noqa: F401 - re-exported here


class Observer:
    """Base class with no-op hooks; ``loop`` is the loop's :class:`LoopView`."""

    def on_start(self, loop: LoopView) -> None:
        pass

    def on_frame(self, loop: LoopView, rec: FrameRecord) -> None:
        pass

    def on_end(self, loop: LoopView, error: BaseException | None) -> None:
        pass


class Callback(Observer):
    """A plain function ``f(rec)`` called after every frame."""

    def __init__(self, fn) -> None:
        self.fn = fn

    def on_frame(self, loop: LoopView, rec: FrameRecord) -> None:
        self.fn(rec)


def as_observer(o: Any) -> Observer:
    """An observer as is; a callable as a :class:`Callback`."""
    if all(hasattr(o, h) for h in ("on_start", "on_frame", "on_end")):
        return o
    if callable(o):
        return Callback(o)
    raise TypeError(f"{o!r} is neither an observer (on_start/on_frame/on_end) nor a callable")


@dataclass
class RunResult:
    """What a run produced: the metrics document and where its files are."""

    metrics: dict
    out_dir: Path | None
    frames: int
    completed: bool
    error: str | None = None
    series: dict = field(default_factory=dict)


class MetricsWriter(Observer):
    """Per-frame series and their summaries; ``metrics.json`` (and ``summary.png`` at the end)
    in ``out_dir``, rewritten every ``run.metrics_every_s`` of sim time so that a killed run
    leaves what it did. ``out_dir`` None: in memory only (:meth:`result`).

    The final document has ``status`` (ok | degraded | failed | interrupted, see
    :mod:`lapservo.loop.health`), ``warnings`` (one per broken ``[health]`` bound, plus any
    observer's problem reported through :meth:`warn`) and, per metric, ``n``: the number of
    frames it covers (a metric undefined in a frame, e.g. the ROI error with the ROI out of view,
    is left out of its summary)."""

    def __init__(self, out_dir: Path | None, extra: dict | None = None) -> None:
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.extra = dict(extra or {})
        self.log = MetricsLog()
        self.doc: dict = {}
        self.completed = False
        self.error: str | None = None
        self.status = "running"
        self.notes: list[str] = []
        self.signal: str | None = None
        self.wall_end: float | None = None
        self.output_error: OutputError | None = None

    def warn(self, message: str) -> None:
        """A problem an observer met (e.g. the recording could not be written)."""
        if message not in self.notes:
            self.notes.append(message)

    def on_start(self, loop: LoopView) -> None:
        self.log = MetricsLog()
        self.info = dict(loop.episode.info)
        self.fallback_reasons: dict[str, int] = {}
        self.wall0 = time.perf_counter()
        self.next_write_t = loop.cfg.run.metrics_every_s
        self.frames = 0
        self.dt_frame = loop.dt_frame
        self.status, self.error, self.completed = "running", None, False
        self.wall_end, self.output_error = None, None
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)

    def on_frame(self, loop: LoopView, rec: FrameRecord) -> None:
        self.frames = rec.index + 1
        self.log.add(**{k: v for k, v in rec.metrics.items()})
        self.log.add(**{f"t_{s}_ms": rec.timings_ms.get(s, 0.0) for s in STAGES[:-1]})
        if rec.control.case == "fallback":
            reason = rec.control.info.get("reason", "?")
            self.fallback_reasons[reason] = self.fallback_reasons.get(reason, 0) + 1
        if self.out_dir is not None and rec.t_s + loop.dt_frame >= self.next_write_t:
            self.next_write_t += loop.cfg.run.metrics_every_s
            try:
                self._write(loop, final=False)
            except OSError as e:  # disk full: keep running, the last good file stays
                self.output_error = self.output_error or OutputError(
                    f"metrics.json could not be rewritten during the run ({e})")
                self.warn(f"metrics.json could not be rewritten during the run: {e}")

    def on_end(self, loop: LoopView, error: BaseException | None) -> None:
        """summary.png, then the final metrics.json; a file that cannot be written (a full
        disk) makes the run ``failed``, its :class:`OutputError` named."""
        out_err = self.output_error
        self.wall_end = time.perf_counter()  # the stepping's end (before the summary is drawn)
        self.completed = error is None and loop.done
        late = None  # a Ctrl-C while the summary was drawn (the CLI defers signals instead)
        if self.out_dir is not None and self.frames > 1:
            from lapservo.summary import try_summary_figure  # defers matplotlib

            problem, disk, late = try_summary_figure(self.log.series, self.info,
                                                     self.out_dir / "summary.png")
            if problem:
                self.warn(problem)
            out_err = out_err or (OutputError(problem) if disk else None)
        cause = error or late or out_err
        self.error = None if cause is None else f"{type(cause).__name__}: {cause}".rstrip(": ")
        self.signal = getattr(cause, "signal_name", None) or (
            "SIGINT" if isinstance(cause, KeyboardInterrupt) else None
        )
        self.health_warnings = assess(self.log.series, self.dt_frame, loop.cfg.health)
        self.status = status_of(self.completed and cause is None, cause,
                                self.health_warnings + self.notes)
        self._write_final(loop)
        if late is not None:
            raise late

    def _write_final(self, loop) -> None:
        """The final metrics.json; on a full disk one without series; else the last good file
        stays and :class:`OutputError` says so."""
        try:
            self.doc = self._write(loop, final=True)
            return
        except OSError as e:
            first = e
        self.doc = self._doc(loop, final=True)
        self.status, self.doc["status"] = "failed", "failed"
        err = f"OutputError: metrics.json could not be written with its series ({first})"
        if self.error is None or self.error.startswith("OutputError"):
            self.error = self.doc["error"] = err
        try:
            self.log.write(self.out_dir / "metrics.json", self.doc, series=False, final=True)
        except OSError as e:
            raise OutputError(
                f"{self.out_dir / 'metrics.json'}: cannot be written ({e}); the file there holds "
                f"the run up to its last periodic write (status 'running')"
            ) from e

    def _doc(self, loop: LoopView, final: bool) -> dict:
        # wall time of the stepping only: from after every observer's setup (the Rerun import
        # and recorder start are not the loop's cost) to now
        end = self.wall_end if final and self.wall_end is not None else time.perf_counter()
        wall = end - (self.wall0 if loop.t_start is None else loop.t_start)
        sim = self.frames * self.dt_frame
        s = self.log.series
        clear = [x for x in s.get("scope_liver_clearance_mm", []) if np.isfinite(x)]
        doc = dict(self.info)
        doc.update(
            status=self.status if final else "running",
            completed=self.completed and final,
            error=self.error,
            signal=self.signal if final else None,
            warnings=(self.health_warnings + self.notes) if final else list(self.notes),
            frames=self.frames,
            sim_time_s=sim,
            wall_time_s=wall,
            real_time_factor=(sim / wall if wall > 0 else None),
            controller_fallbacks=int(np.nansum(s.get("controller_fallback", []))),
            controller_fallback_reasons=dict(self.fallback_reasons),
            joint_limit_violations=int(np.nansum(s.get("joint_limit_violation", []))),
            min_scope_liver_clearance_mm=(min(clear) if clear else None),
            stage_time_ms=loop.stage_time_ms(),
            notes=input_notes(self.info, self.extra.get("config")),
        )
        doc.update(self.extra)
        return doc

    def _write(self, loop, final: bool) -> dict:
        extra = self._doc(loop, final)
        if self.out_dir is None:
            return {**extra, **self.log.summary()}
        return self.log.write(self.out_dir / "metrics.json", extra, series=final, final=final)

    def result(self) -> RunResult:
        return RunResult(
            self.doc, self.out_dir, self.frames, self.completed, self.error, self.log.series
        )


class Progress(Observer):
    """Progress with an ETA on stderr: a tqdm bar on a terminal, plain periodic lines
    (every ``every_s`` of wall time) when stderr is not a terminal (CI logs, pipes)."""

    def __init__(self, stream=None, every_s: float = 5.0) -> None:
        self.stream = stream or sys.stderr
        self.every_s = every_s
        self.bar = None

    def on_start(self, loop: LoopView) -> None:
        self.n = loop.n_frames
        self.t0 = self.last = time.perf_counter()
        if getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm  # tqdm: only on a terminal

            self.bar = tqdm(total=self.n, file=self.stream, unit="frame", leave=False,
                            desc=loop.cfg.name)

    def on_frame(self, loop: LoopView, rec: FrameRecord) -> None:
        m = rec.metrics
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(
                f"roi {m['roi_view_error_px']:5.2f} px rcm {m['rcm_error_mm']:5.3f} mm", refresh=False
            )
            return
        now = time.perf_counter()
        k = rec.index + 1
        if now - self.last >= self.every_s or k == self.n:
            self.last = now
            el = now - self.t0
            eta = el / k * (self.n - k)
            self.stream.write(
                f"[{loop.cfg.name}] frame {k}/{self.n} ({100 * k / self.n:.0f} %), "
                f"sim {rec.t_s + loop.dt_frame:.1f} s, elapsed {el:.0f} s, ETA {eta:.0f} s, "
                f"roi err {m['roi_view_error_px']:.2f} px, rcm {m['rcm_error_mm']:.3f} mm\n"
            )
            self.stream.flush()

    def on_end(self, loop: LoopView, error: BaseException | None) -> None:
        if self.bar is not None:
            self.bar.close()
