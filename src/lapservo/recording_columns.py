"""Buffered rows of the recording's per-frame entities and their archetype columns.

:class:`lapservo.recording.RunRecorder` keeps each entity's rows (frame, sim time, payload)
until a flush, then writes them as one chunk with ``rr.send_columns``. A row's payload depends
on its kind (see :func:`columns`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import rerun as rr


@dataclass
class Rows:
    """Rows of one entity waiting for a flush: (frame, sim time, payload)."""

    frames: list[int] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    rows: list = field(default_factory=list)

    def add(self, index: int, t_s: float, row) -> None:
        self.frames.append(index)
        self.times.append(t_s)
        self.rows.append(row)


def finite_rows(uv: np.ndarray) -> np.ndarray:
    """(K, 2) float32 of the rows of ``uv`` with finite coordinates (behind the camera: NaN)."""
    uv = np.asarray(uv, np.float32)
    return uv[np.isfinite(uv).all(axis=1)]


def _lens(rows: list) -> list[int]:
    return [len(r[0]) for r in rows]


def _points2d(rows: list):
    """(uv (K, 2), colors (K, 3) or None, class ids (K,) or None) per row."""
    pos = np.concatenate([r[0] for r in rows]).astype(np.float32)
    kw = {}
    if rows[0][1] is not None:
        kw["colors"] = np.concatenate([r[1] for r in rows])
    if len(rows[0]) > 2 and rows[0][2] is not None:
        kw["class_ids"] = np.concatenate([r[2] for r in rows]).astype(np.uint16)
    return rr.Points2D.columns(positions=pos, **kw).partition(_lens(rows))


def columns(kind: str, rows: list):
    """The archetype columns of a buffered entity's rows.

    Kinds and their row payloads: ``scalar`` float or (k,) floats; ``pose`` (position (3,),
    quaternion xyzw (4,)); ``pose_scaled`` (position, quaternion, scale: 0 hides the entity);
    ``points2d`` (uv (K, 2), colors (K, 3) uint8 or None[, class ids (K,)]); ``strips2d``
    (strips (S, k, 2), colors (S, 3)); ``strips2d_class`` (strips (S, k, 2), class ids (S,));
    ``arrows2d`` (origins (K, 2), vectors (K, 2)); ``strip3d`` one (k, 3) strip;
    ``point3d`` one (3,) point; ``points3d`` ((K, 3) positions, class ids (K,) or None);
    ``textlog`` (text, level).
    """
    if kind == "scalar":
        return rr.Scalars.columns(scalars=np.asarray(rows, dtype=float))
    if kind == "pose":
        return rr.Transform3D.columns(translation=np.array([r[0] for r in rows], np.float32),
                                      quaternion=np.array([r[1] for r in rows], np.float32))
    if kind == "pose_scaled":
        return rr.Transform3D.columns(
            translation=np.array([r[0] for r in rows], np.float32),
            quaternion=np.array([r[1] for r in rows], np.float32),
            scale=np.array([[r[2]] * 3 for r in rows], np.float32))
    if kind == "points2d":
        return _points2d(rows)
    if kind == "strips2d":  # one array: rerun's fast path
        strips = np.concatenate([r[0] for r in rows]).astype(np.float32)
        return rr.LineStrips2D.columns(strips=strips, colors=np.concatenate([r[1] for r in rows])
                                       ).partition(_lens(rows))
    if kind == "strips2d_class":  # strips of different lengths: a list of arrays
        strips = [np.asarray(s, np.float32) for r in rows for s in r[0]]
        ids = np.concatenate([r[1] for r in rows]).astype(np.uint16)
        return rr.LineStrips2D.columns(strips=strips, class_ids=ids).partition(_lens(rows))
    if kind == "arrows2d":
        return rr.Arrows2D.columns(
            origins=np.concatenate([r[0] for r in rows]).astype(np.float32),
            vectors=np.concatenate([r[1] for r in rows]).astype(np.float32),
        ).partition(_lens(rows))
    if kind == "strip3d":
        return rr.LineStrips3D.columns(strips=[np.asarray(r, np.float32) for r in rows])
    if kind == "point3d":
        return rr.Points3D.columns(positions=np.array(rows, np.float32))
    if kind == "points3d":
        pos = np.concatenate([r[0] for r in rows]).astype(np.float32)
        kw = {}
        if rows[0][1] is not None:
            kw["class_ids"] = np.concatenate([r[1] for r in rows]).astype(np.uint16)
        return rr.Points3D.columns(positions=pos, **kw).partition(_lens(rows))
    if kind == "textlog":
        return rr.TextLog.columns(text=[r[0] for r in rows], level=[r[1] for r in rows])
    raise ValueError(f"unknown buffered row kind {kind!r}")
