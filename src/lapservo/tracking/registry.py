"""Trackers by name: the built-ins of :data:`TRACKERS` and users' import paths.

Every tracker implements :class:`lapservo.tracking.base.VertexTracker` (``register`` once on the
first frame, ``update`` per frame -> :class:`TrackResult`). Factories are called as
``factory(cfg, scene=..., surface_offset_m=...)`` with the ``[tracker]`` section; a user's class
gets the same through ``from_config(cfg, **context)`` when it defines it, else ``Cls()``.
"""

from __future__ import annotations

from typing import Any

from lapservo.plugins import Registry, check_kind, is_import_path, load_object
from lapservo.tracking.config import TrackerConfig
from lapservo.tracking.noise import NoiseConfig, NoisyTracker
from lapservo.tracking.oracle import OracleTracker

TRACKERS = Registry("tracker")


def _klt(cfg: TrackerConfig, **context: Any):
    from lapservo.tracking.klt import KLTTracker  # OpenCV: only when a KLT tracker is made

    tr = KLTTracker(cfg.klt)
    tr.name = "klt"
    return tr


def _truth(cfg: TrackerConfig, scene=None, surface_offset_m: float = 0.0, **context: Any):
    if scene is None:
        raise ValueError("the 'truth' tracker needs the scene (ground-truth vertex positions)")
    tr = OracleTracker(scene.liver_surface_vertices_world, surface_offset_m)
    tr.name = "truth"
    return tr


TRACKERS.add("klt", _klt)
TRACKERS.add("truth", _truth)


def make_tracker(spec: Any, cfg: TrackerConfig | None = None, **context: Any):
    """A tracker from a registered name, an import path, a class, or an object (as is);
    wrapped in :class:`lapservo.tracking.noise.NoisyTracker` when the section asks for pixel
    noise or dropout. A constructor that raises, or an object without ``register()`` and
    ``update()``, is a :class:`PluginError` naming the class."""
    cfg = cfg or TrackerConfig()
    spec = cfg.kind if spec is None else spec
    tracker = check_kind(TRACKERS.build(spec, cfg, **context), "tracker", ("register", "update"),
                         spec)
    if cfg.dropout > 0 or cfg.pixel_noise_px > 0:
        tracker = NoisyTracker(
            tracker, NoiseConfig(sigma_px=cfg.pixel_noise_px, dropout_prob=cfg.dropout)
        )
    return tracker


def check_tracker_spec(spec: Any) -> None:
    """Refuse before any scene is built: an import path that cannot be loaded, or a class
    without ``register()`` and ``update()`` (e.g. a controller given as ``--tracker``);
    PluginError naming the class. Names and objects are checked when built."""
    if isinstance(spec, str) and is_import_path(spec):
        obj = load_object(spec, "tracker")
        if isinstance(obj, type):
            check_kind(obj, "tracker", ("register", "update"), spec)
