"""Reading a recording back (for tests and checks): entity paths, chunk and row counts, the
rows of one component, and the text of the event log."""

from __future__ import annotations

from pathlib import Path

from rerun.chunk import RrdReader


def read_entities(path: Path) -> dict[str, int]:
    """Entity path -> number of chunks in a recording (a reader for tests and checks)."""
    counts: dict[str, int] = {}
    for ch in RrdReader(Path(path)).stream():
        counts[ch.entity_path] = counts.get(ch.entity_path, 0) + 1
    return counts


def read_rows(path: Path) -> dict[str, int]:
    """Entity path -> number of temporal rows in a recording (frames logged, whatever the
    chunking)."""
    rows: dict[str, int] = {}
    for ch in RrdReader(Path(path)).stream():
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    return rows


def read_component(path: Path, entity: str, component: str) -> list[tuple[int, object]]:
    """(frame, value) rows of one component of ``entity`` (e.g. ``"/plots/rcm_error_mm"``,
    ``"Scalars:scalars"``) over its temporal chunks, in frame order."""
    rows = []
    for ch in RrdReader(Path(path)).stream():
        if ch.entity_path != entity or ch.is_static:
            continue
        rb = ch.to_record_batch()
        if component in rb.schema.names and "frame" in rb.schema.names:
            rows += list(zip(rb.column("frame").to_pylist(), rb.column(component).to_pylist(),
                             strict=True))
    return sorted(rows, key=lambda r: r[0])


def read_static(path: Path, entity: str, component: str) -> list:
    """The static values of one component of ``entity`` (e.g. a text document's text)."""
    out = []
    for ch in RrdReader(Path(path)).stream():
        if ch.entity_path == entity and ch.is_static:
            rb = ch.to_record_batch()
            if component in rb.schema.names:
                out += rb.column(component).to_pylist()
    return out
