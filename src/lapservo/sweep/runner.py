"""Run a sweep on Ray: one task per run, resumable, retried once, interrupted cleanly.

Local (no ``address``): ``ray.init(address="local", num_cpus=workers)`` always starts a private
Ray instance for this sweep (the machine's cores by default) and never joins one already
running on the machine (``ray start``, another sweep, a test); it is shut down at the end. A
cluster: ``ray.init(address=address)`` joins it (its resources are the cluster's).

A run that fails with one of lapservo's errors (:mod:`lapservo.errors`: a run error, bad input
found late, an output error) is a ``failed`` row naming the error's type and message, without a
retry (it is deterministic); anything else raised in a task (a bug, a dead worker) is retried
once by Ray, then is a ``failed`` row naming the original error's type.
Each task runs with one BLAS/OpenCV thread and ``MUJOCO_GL=egl``; a worker process keeps the
closed loops (each with its scene) it built, so runs of the same configuration on one worker
reuse them and only ``reset`` between seeds.
"""

from __future__ import annotations

import json
import os
import time
from collections import OrderedDict
from pathlib import Path

from lapservo.config import config_from_dict
from lapservo.errors import LapservoError
from lapservo.metrics import read_metrics
from lapservo.sweep.spec import RunSpec

#: Environment of every task (one thread per task: the runs are the parallelism).
TASK_ENV = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENCV_FOR_THREADS_NUM": "1",
    "MUJOCO_GL": "egl",
    "PYOPENGL_PLATFORM": "egl",
}

# Per worker process: config without the seed -> its Scene and its ClosedLoop. Each loop has a
# scene of its own: a loop built on a scene that another loop had already reset (its liver
# stiffness rescaled by a drawn young_pa) took that as its baseline and compounded it (issue
# 19, `_stiffness0`); tests/test_sweep.py checks that reused and fresh runs agree. Once
# ClosedLoop takes its baselines from the configuration, scenes can be shared again by their
# scene-level sections (liver, arm, placement, render, physics, breathing, retraction, forces).
_scenes: OrderedDict = OrderedDict()
_loops: OrderedDict = OrderedDict()


def _cached(cache: OrderedDict, key: str, make, size: int = 3, close=None):
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    while len(cache) >= size:
        _, old = cache.popitem(last=False)
        if close is not None:
            close(old)
    cache[key] = make()
    return cache[key]


def run_one(config: dict, seed: int, run_dir: str, labels: dict) -> dict:
    """One run (inside a Ray task or in-process): metrics.json etc. in ``run_dir``; returns
    the row of results.csv."""
    # deferred: the loop and the scene (MuJoCo, OpenCV, mink) load in the worker, not the driver
    from lapservo.loop import ClosedLoop, run_closed_loop  # SciPy, MuJoCo, OpenCV, mink
    from lapservo.scene import build_scene  # MuJoCo, dm_control

    # one core per run: the loop's observer thread and tracking process would only contend with
    # the other workers (both give the same numbers without them)
    config = {**config, "run": {**config.get("run", {}), "observer_thread": False,
                                "pipeline": False}}
    loop_cfg = {k: v for k, v in config.items() if k != "run"}
    loop_key = json.dumps({**loop_cfg, "run": {**config["run"], "seed": 0}}, sort_keys=True)
    out = Path(run_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.json").write_text(json.dumps(labels, indent=1))
    t0 = time.perf_counter()
    try:
        cfg = config_from_dict(config, f"<sweep run {labels.get('run_id')}>")
        scene = _cached(_scenes, loop_key, lambda: build_scene(cfg))
        loop = _cached(_loops, loop_key, lambda: ClosedLoop(cfg, scene=scene),
                       close=lambda lp: lp.close())
        res = run_closed_loop(cfg, out, loop=loop, seed=seed)
    except LapservoError as e:  # deterministic: a failed row, no retry
        row = failed_row(labels, str(out), type(e).__name__, str(e))
    else:
        row = result_row(res.metrics, labels, str(out))
    row["task_wall_s"] = time.perf_counter() - t0
    row["worker_pid"] = os.getpid()
    return row


#: Metrics summarised in results.csv (mean, p95, max each).
METRICS = (
    "roi_view_error_px", "roi_tracked_view_error_px", "view_error_px", "pose_deviation_mm",
    "pose_deviation_deg", "rcm_error_mm", "tracker_error_px", "tracker_valid_fraction",
    "twist_lin_mm_s", "twist_ang_deg_s", "scope_liver_clearance_mm",
)
#: The estimate's metrics (issue 20): columns only in sweeps where some run had an estimator,
#: so a sweep without one writes the same results.csv as before they existed.
ESTIMATE_METRICS = (
    "estimate_error_mm", "estimate_roi_error_mm", "estimate_roi_untracked_error_mm",
    "estimate_view_error_px",
)


def result_row(m: dict, labels: dict, run_dir: str) -> dict:
    row = {k: labels[k] for k in ("scene", "controller", "seed", "variant", "run_id")}
    row["status"] = m.get("status")
    for k in METRICS + tuple(k for k in ESTIMATE_METRICS if k in m):
        v = m.get(k) or {}
        for stat in ("mean", "p95", "max"):
            row[f"{k}_{stat}"] = v.get(stat)
    row["real_time_factor"] = m.get("real_time_factor")
    row["wall_time_s"] = m.get("wall_time_s")
    row["warnings"] = len(m.get("warnings") or [])
    row["run_dir"] = run_dir
    return row


def failed_row(labels: dict, run_dir: str, error_type: str, message: str) -> dict:
    """The row of a run that failed: its labels, ``status: failed``, the error's type and the
    last line of its message."""
    lines = [ln for ln in str(message).splitlines() if ln.strip()]
    return {**{k: labels[k] for k in ("scene", "controller", "seed", "variant", "run_id")},
            "status": "failed", "error_type": error_type,
            "error": (lines[-1] if lines else "")[:300], "run_dir": run_dir}


def _ray_init(ray, address: str | None, workers: int | None) -> None:
    """A private local Ray (``address="local"``: never a running one), or join ``address``."""
    kw: dict = {"address": address} if address else {"address": "local",
                                                       "num_cpus": workers or os.cpu_count()}
    if not address or address.split(":")[0] in ("127.0.0.1", "localhost"):
        # a local Ray stays on the loopback interface (no traffic on the machine's network)
        kw["_node_ip_address"] = "127.0.0.1"
    ray.init(include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": TASK_ENV}, **kw)


def finished(run_dir: Path) -> dict | None:
    """The metrics of a run that completed (status ok or degraded), else None."""
    m = read_metrics(run_dir)
    return m if m is not None and m.get("completed") else None


def run_sweep(
    runs: list[RunSpec],
    out: Path,
    address: str | None = None,
    workers: int | None = None,
    log=print,
) -> list[dict]:
    """Run every run not finished yet; returns the rows of every finished run (old and new).

    Ctrl-C cancels what is still running and keeps every finished run."""
    import ray  # deferred: Ray is the optional extra lapservo[sweep]

    out = Path(out).resolve()  # the workers' working folder is not the driver's
    rows, todo = [], []
    for r in runs:
        d = out / "runs" / r.run_id
        m = finished(d)
        if m is not None:
            rows.append(result_row(m, r.labels, str(d)))
        else:
            todo.append(r)
    log(f"sweep: {len(runs)} runs, {len(rows)} already finished (skipped), {len(todo)} to run")
    if not todo:
        return rows
    started = not ray.is_initialized()  # a caller's own ray.init() is used as it is
    if started:
        _ray_init(ray, address, workers)
    task = ray.remote(num_cpus=1, max_retries=1, retry_exceptions=True)(run_one)
    pending = {
        task.remote(r.config, r.seed, str(out / "runs" / r.run_id), r.labels): r for r in todo
    }
    t0, n_done, n_fail = time.perf_counter(), 0, 0
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            ref = ready[0]
            r = pending.pop(ref)
            try:
                row = ray.get(ref)
            except ray.exceptions.RayError as e:  # Ray's family: a task's bug (retried once
                # already), a dead worker; the original error's type is named
                cause = getattr(e, "cause", None)
                kind = type(cause).__name__ if cause is not None else type(e).__name__
                row = failed_row(r.labels, str(out / "runs" / r.run_id), kind,
                                 str(cause if cause is not None else e))
            rows.append(row)
            if row["status"] == "failed":
                n_fail += 1
                what = f"FAILED ({row['error_type']}: {row['error'][:120]})"
            else:
                n_done += 1
                what = (f"{row['status']:9s} roi {row['roi_view_error_px_mean'] or float('nan'):6.2f} px"
                        f" rcm max {row['rcm_error_mm_max'] or float('nan'):.3f} mm")
            el = time.perf_counter() - t0
            k = n_done + n_fail
            eta = el / k * (len(todo) - k)
            log(f"[{k}/{len(todo)}] {r.scene} {r.controller} seed {r.seed} {r.variant}: {what}"
                f"  (elapsed {el:.0f} s, ETA {eta:.0f} s)")
    except KeyboardInterrupt:
        # A cluster this sweep started is ended by ray.shutdown() below, its workers with it.
        # Cancelling there raced with a run finishing at the same moment (the Ctrl-C test
        # presses it just then): Ray's driver aborted in about 1 in 3 tries here
        # ("task_manager.cc: Tried to complete task that was not pending", exit 1). On a
        # cluster it joined, the runs still queued or running are cancelled.
        if not started:
            for ref in pending:
                ray.cancel(ref, force=True)
        log(f"sweep: interrupted; {n_done} runs finished and kept, {len(pending)} cancelled "
            "(start the sweep again to run them)")
        raise
    finally:
        if started:
            ray.shutdown()
    return rows
