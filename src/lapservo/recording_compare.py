"""One recording of several runs (``lapservo compare``): every run's series under its own name,
overlaid in one panel per metric, and each run's scope image in a tab of its own.

The runs' own recordings are read back (``rerun.chunk.RrdReader``) and their chunks re-pathed
(``Chunk.with_entity_path``), not re-logged, so the comparison holds what each run recorded:

    plots/<metric>/<run>      each scalar series (its legend names prefixed by the run's name;
                              the health bounds once, from the first run)
    scope/<run>               the scope image with its marks (tracked, reference, truth, ...)
    events/<run>              the run's event log
    summary/<run>             the run's summary document

A sweep run with ``--record`` can write the same for one seed:
``merge_recordings(sweep_recordings("runs/study", seed=3), "runs/study/seed3.rrd")``.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb
from rerun.chunk import RrdReader

from lapservo.recording_blueprint import BACKGROUND, PANELS, plot_tabs
from lapservo.recording_style import annotation_context, run_colors

_IMAGE = "/world/camera/image"


def _safe(name: str) -> str:
    """A run's name as one entity-path part."""
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name) or "run"


def _target(entity: str, run: str, first: bool) -> str | None:
    """Where an entity of ``run``'s recording goes in the comparison (None: left out)."""
    if entity.startswith("/plots/"):
        if entity.endswith("/health_bound"):
            return entity if first else None
        return f"{entity}/{run}"
    if entity == _IMAGE or entity.startswith(_IMAGE + "/"):
        return f"/scope/{run}{entity[len(_IMAGE):]}"
    if entity == "/events":
        return f"/events/{run}"
    if entity == "/run/summary":
        return f"/summary/{run}"
    return None


def _series_names(chunk) -> list[str] | None:
    rb = chunk.to_record_batch()
    if "SeriesLines:names" not in rb.schema.names:
        return None
    rows = rb.column("SeriesLines:names").to_pylist()
    return rows[-1] if rows and rows[-1] else None


def _copy_run(rec: rr.RecordingStream, path: Path, run: str, index: int) -> int:
    """Re-path the ``index``-th run ``run``'s chunks into ``rec`` (its series in the run's
    colours, :func:`lapservo.recording_style.run_colors`); returns the number of chunks
    copied."""
    first = index == 0
    named: set[str] = set()
    series: set[str] = set()
    n = 0
    for ch in RrdReader(Path(path)).stream():
        dest = _target(ch.entity_path, run, first)
        if dest is None:
            continue
        if dest.startswith("/plots/") and ch.is_static and not dest.endswith("/health_bound"):
            names = _series_names(ch)
            if names is not None:  # the run's legend names, prefixed by the run's name,
                # in the run's colour (the titles name it)
                colors = run_colors(index, len(names))
                names = [run] if len(names) == 1 else [f"{run} {x}" for x in names]
                rec.log(dest, rr.SeriesLines(names=names, colors=colors), static=True)
                named.add(dest)
                continue
        if dest.startswith("/plots/"):
            series.add(dest)
        rec.send_chunks(ch.with_entity_path(dest))
        n += 1
    for dest in sorted(series - named):  # a single series: the run's name as its legend
        if not dest.endswith("/health_bound"):
            rec.log(dest, rr.SeriesLines(names=[run], colors=run_colors(index, 1)), static=True)
    return n


def compare_blueprint(runs: list[str], image_size: tuple[int, int] | None) -> rrb.Blueprint:
    """Scope images in tabs (one per run), the event logs and summaries in tabs, the plots
    (:data:`lapservo.recording_blueprint.PANELS`, each run's series overlaid)."""
    bounds = None if image_size is None else rrb.VisualBounds2D(
        x_range=[0, image_size[0]], y_range=[0, image_size[1]])
    images = rrb.Tabs(*[rrb.Spatial2DView(name=f"scope: {r}", origin=f"/scope/{r}",
                                          visual_bounds=bounds, background=BACKGROUND)
                        for r in runs])
    texts = rrb.Tabs(rrb.TextLogView(name="events", origin="/events"),
                     *[rrb.TextDocumentView(name=f"summary: {r}", origin=f"/summary/{r}")
                       for r in runs])
    return rrb.Blueprint(  # the plots across the width, as a run's (recording_blueprint)
        rrb.Vertical(rrb.Horizontal(images, texts, column_shares=[3, 2]),
                     plot_tabs(with_estimate=False, runs=runs), row_shares=[1, 1]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="sim_time"),
    )


def merge_recordings(runs: dict[str, Path], out_path: Path, recording_id: str = "compare",
                     image_size: tuple[int, int] | None = None) -> dict[str, int]:
    """Write one recording ``out_path`` of the runs ``{name: recording.rrd}`` (those whose file
    exists), through a temporary name and an atomic rename. Returns name -> chunks copied."""
    out_path = Path(out_path)
    tmp = out_path.with_name(f".{out_path.name}.tmp-{os.getpid()}")
    have = {_safe(k): Path(v) for k, v in runs.items() if Path(v).exists()}
    rec = rr.RecordingStream("lapservo", recording_id=recording_id)
    rec.set_log_time_enabled(False)
    copied: dict[str, int] = {}
    try:
        rec.save(str(tmp))
        rec.send_blueprint(compare_blueprint(list(have), image_size))
        rec.log("/", annotation_context(), static=True)
        for i, (name, path) in enumerate(have.items()):
            copied[name] = _copy_run(rec, path, name, i)
        rec.flush()
    finally:
        rec.disconnect()
    os.replace(tmp, out_path)
    return copied


def sweep_recordings(sweep_dir: Path, seed: int, scene: str | None = None,
                     variant: str | None = None) -> dict[str, Path]:
    """{name: recording.rrd} of a sweep's runs of one ``seed`` (``lapservo sweep --record``;
    its ``results.csv``), for :func:`merge_recordings`; named by controller, with the scene and
    the variant when the chosen runs have several. ``scene`` / ``variant``: only those."""
    sweep_dir = Path(sweep_dir)
    with open(sweep_dir / "results.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("seed") == str(seed)
                and (scene is None or r.get("scene") == scene)
                and (variant is None or r.get("variant") == variant)]
    several = {k: len({r.get(k) for r in rows}) > 1 for k in ("scene", "variant")}
    out = {}
    for r in rows:
        name = "_".join([r[k] for k in ("scene",) if several[k]] + [r["controller"]]
                        + [r[k] for k in ("variant",) if several[k]])
        # the sweep's layout (<sweep>/runs/<run id>), else the folder the row names
        for path in (sweep_dir / "runs" / r.get("run_id", ""), Path(r.get("run_dir", ""))):
            if (path / "recording.rrd").exists():
                out[name] = path / "recording.rrd"
                break
    return out


#: The panels' origins, for tests: every metric's panel of a comparison.
PANEL_ORIGINS = tuple(origin for _tab, origin, _title, _unit in PANELS)
