"""``run_closed_loop``: one run of a :class:`ClosedLoop` with the standard observers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lapservo.config import SceneConfig, config_to_dict, to_toml
from lapservo.loop.closed_loop import ClosedLoop
from lapservo.loop.observers import MetricsWriter, Progress, RecordingObserver, RunResult
from lapservo.provenance import provenance


def run_closed_loop(
    cfg: SceneConfig,
    out_dir: Path | str | None = None,
    *,
    controller: Any = None,
    tracker: Any = None,
    progress: bool = False,
    observers: tuple = (),
    seed: int | None = None,
    loop: ClosedLoop | None = None,
) -> RunResult:
    """Run one closed-loop experiment; writes ``metrics.json``, ``summary.png`` and (when
    ``recording.enabled``) ``recording.rrd`` into ``out_dir`` (None: nothing written).

    ``controller`` / ``tracker``: plug-ins (objects, classes, names or ``"module:Class"``;
    None: the config's). ``observers``: more observers or callables ``f(rec)``. ``loop``: an
    existing :class:`ClosedLoop` of ``cfg`` to reuse (it is reset, not rebuilt, and left open).
    A run that fails midway still leaves its metrics (``completed: false`` and the error) and a
    readable recording of every finished frame, then re-raises.
    """
    out = Path(out_dir) if out_dir is not None else None
    own = loop is None
    loop = loop or ClosedLoop(cfg, controller=controller, tracker=tracker)
    try:
        prov = provenance()
        metrics = MetricsWriter(out, {"config": config_to_dict(cfg), **prov})
        obs: list = [metrics]
        if out is not None and cfg.recording.enabled:
            obs.append(RecordingObserver(out / "recording.rrd", to_toml(cfg), prov, metrics.warn,
                                         metrics=metrics))  # its summary: the metrics' end
        if progress:
            obs.append(Progress())
        obs += list(observers)
        loop.run(obs, seed=seed)  # on an error every observer is ended first, then it re-raises
        return metrics.result()
    finally:
        if own:
            loop.close()
