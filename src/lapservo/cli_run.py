"""``lapservo run``, ``demo`` and ``compare``: each run's inputs checked before any output is
made (the config, the plug-ins, the plan and the render size at the first reset), then run with
signals deferred to a frame's end, then reported as its files say (:mod:`lapservo.cli_outputs`).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from lapservo import interrupts
from lapservo.cli_outputs import (
    SUMMARY_KEYS,
    BadInput,
    check_out_dir,
    finish_run_files,
    prepare_out_dir,
    write_comparison,
    write_failure,
    write_traceback,
    written_files,
)
from lapservo.errors import InputError
from lapservo.faults import fault_point
from lapservo.metrics import release_space, reserve_space
from lapservo.scenario import seed_note

#: The default demo, embedded (no file needed): breathing plus the thesis's 22 mm retraction of
#: the superior medial region, a circular survey, the thesis controller, KLT tracking.
DEMO = {
    "name": "demo",
    "liver": {"target_vertices": 1500},
    "physics": {"timestep_s": 0.002},
    "breathing": {"enabled": True},
    "retraction": {"enabled": True, "start_s": 2.0, "ramp_s": 1.5, "hold_s": 2.0, "release_s": 1.5},
    "plan": {"kind": "circle", "duration_s": 10.0},
    "run": {"seconds": 10.0},
}
EXIT_FAILED = 1


def load_cli_config(scene: str | None, sets: list[str], ns=None):
    """The resolved config of a scene file/name (or the demo when ``scene`` is None) with the
    command's options turned into ``--set`` overrides (same validation as the file)."""
    from lapservo.config import config_from_dict, load_config  # defers OpenCV (issue 19)
    from lapservo.resources import scene_path

    sets = list(sets)
    if ns is not None:
        for opt, key in (("controller", "controller.name"), ("tracker", "tracker.kind"),
                         ("estimator", "estimator.name"), ("seconds", "run.seconds"),
                         ("seed", "run.seed")):
            v = getattr(ns, opt, None)
            if v is not None:
                sets.append(f"{key}={json.dumps(v) if isinstance(v, str) else repr(v)}")
        if getattr(ns, "no_record", False):
            sets.append("recording.enabled=false")
    if scene is None or scene == "demo":
        return config_from_dict(DEMO, "<demo>", ".", sets)
    try:
        path = scene_path(scene)
    except FileNotFoundError as e:  # scene_path's documented error: an unknown scene name
        raise BadInput(str(e)) from None
    return load_config(path, sets)


def print_summary(m: dict) -> None:
    n = m.get("frames") or 0
    print(
        f"scene {m.get('scene')} | controller {m.get('controller')} | tracker {m.get('tracker')}"
        f" | {n} frames, {m.get('sim_time_s') or 0:.1f} s sim in "
        f"{m.get('wall_time_s') or 0:.1f} s (RTF {m.get('real_time_factor') or 0:.2f})"
    )
    for k in SUMMARY_KEYS:
        v = m.get(k) or {}
        if v.get("mean") is not None:
            cover = "" if v.get("n") == n else f"  (over {v.get('n')} of {n} frames)"
            print(
                f"  {k:<26} mean {v['mean']:8.3f}  p95 {v['p95']:8.3f}  max {v['max']:8.3f}{cover}"
            )
        elif k in m:
            print(f"  {k:<26} undefined in every frame")
    clear = m.get("min_scope_liver_clearance_mm")
    print(
        f"  controller fallbacks {m.get('controller_fallbacks')}, joint-limit violations "
        f"{m.get('joint_limit_violations')}, min scope-liver clearance "
        f"{clear if clear is not None else float('nan'):.1f} mm"
    )
    print(f"  status: {m.get('status')}" + (f" ({m.get('signal')})" if m.get("signal") else ""))
    for w in m.get("warnings") or []:
        print(f"  warning: {w}")
    for note in m.get("notes") or []:
        print(f"  note: {note}")


def build_checked(cfg):
    """``(loop, None)``: the loop built and reset once, before any output folder is made: a
    plug-in, a plan, a render too small for it or a tracked subset that cannot be used is bad
    input (InputError raised, nothing written). ``(None, error)``: any other error (a failure,
    exit 1: :func:`report_build_failure`)."""
    from lapservo.loop import ClosedLoop  # defers MuJoCo and OpenCV
    from lapservo.tracking.registry import check_tracker_spec

    loop = None
    try:
        fault_point("build")
        check_tracker_spec(cfg.tracker.kind)  # a controller given as --tracker, before the scene
        loop = ClosedLoop(cfg)
        loop.reset()  # the plan, the render size and the tracked subset are checked here
    except (InputError, KeyboardInterrupt):
        if loop is not None:
            loop.close()
        raise
    except Exception as e:  # noqa: BLE001 - a bug while building: the trace is kept, exit 1
        if loop is not None:
            loop.close()
        return None, e
    return loop, None


def report_build_failure(out: Path, cfg, e: BaseException) -> int:
    """A failure before the first frame: metrics.json (``status: failed``) and traceback.txt in
    the prepared ``out``, one line; the exit code."""
    write_failure(out, cfg, e)
    print(f"lapservo: error: the run failed before its first frame: {type(e).__name__}: {e}",
          file=sys.stderr)
    print(f"wrote {out}/: {written_files(out, None) or 'nothing'}")
    return EXIT_FAILED


def run_one(cfg, out: Path, quiet: bool, loop) -> tuple[dict | None, int]:
    """One run into the prepared ``out`` with the standard observers; (metrics, exit code).
    Called inside :func:`lapservo.interrupts.deferred`: a signal stops the run at a frame's end,
    or, after the last frame, once every file is finished."""
    from lapservo.loop import run_closed_loop  # defers MuJoCo and OpenCV
    from lapservo.loop.health import exit_code

    error: BaseException | None = None
    gate = interrupts.FrameGate()
    try:
        reserve_space(out, 512 * 1024 + 2048 * loop.n_frames)  # the final files on a full disk
        try:
            run_closed_loop(cfg, out, progress=not quiet, loop=loop, observers=(gate,))
        except KeyboardInterrupt as e:
            error = e
        except Exception as e:  # noqa: BLE001 - a failed run: one line, the trace in a file
            error = e
            write_traceback(out, e)
        late = interrupts.take_pending()
        m = finish_run_files(out, cfg.recording.enabled, late if error is None else None, error)
    finally:
        release_space(out)
    status = (m or {}).get("status")
    if isinstance(error, KeyboardInterrupt):
        sig = getattr(error, "signal_name", "SIGINT")
        held = f"{written_files(out, m)} in {out}/ hold them" if m else "nothing was written"
        print(f"lapservo: interrupted by {sig} after {gate.frames} frames; {held}", file=sys.stderr)
        return m, exit_code("interrupted", getattr(error, "signum", 2))
    if error is not None or status == "failed":
        what = f"{type(error).__name__}: {error}" if error is not None else m.get("error")
        print(f"lapservo: error: the run failed after {gate.frames} frames: {what}",
              file=sys.stderr)
        return m, EXIT_FAILED
    sig = getattr(late, "signum", None) if status == "interrupted" else None
    return m, exit_code(status or "failed", sig)


def cmd_run(ns) -> int:
    cfg = load_cli_config(None if ns.command == "demo" else ns.scene, ns.sets, ns)
    out = ns.out or Path("runs") / cfg.name
    check_out_dir(out, ns.overwrite)
    if ns.seed is not None:
        note = seed_note(cfg)
        if note:
            print(f"lapservo: {note}", file=sys.stderr)
    loop, err = build_checked(cfg)
    with interrupts.deferred():  # from here until the report (see run_one)
        try:
            prepare_out_dir(out, ns.overwrite)
            if err is not None:
                return report_build_failure(out, cfg, err)
            m, code = run_one(cfg, out, ns.quiet, loop)
        finally:
            if loop is not None:
                loop.close()
        if m and "frames" in m:
            print_summary(m)
        print(f"wrote {out}/: {written_files(out, m) or 'nothing'}")
        interrupts.take_pending()  # every file finished and reported: the exit code is the run's
    return code


def cmd_compare(ns) -> int:
    from lapservo.config import with_overrides  # defers OpenCV (issue 19)
    from lapservo.control.controllers import make_controller

    names = [c.strip() for c in ns.controllers.split(",") if c.strip()]
    if not names:
        raise BadInput("--controllers is empty")
    base = load_cli_config(ns.scene, ns.sets, ns)
    out = ns.out or Path("runs") / base.name
    check_out_dir(out, ns.overwrite)
    cfgs = {}
    for name in names:  # every controller checked (found, built, of the right kind) first
        cfg = with_overrides(base, [f"controller.name={json.dumps(name)}"])
        make_controller(None, cfg.controller)
        cfgs[name] = dataclasses.replace(cfg, name=base.name)
    table, worst = {}, 0
    for i, (name, cfg) in enumerate(cfgs.items()):
        sub = out / name.replace(":", "_")
        loop, err = build_checked(cfg)  # the first one before any folder is made
        m = None
        with interrupts.deferred():
            try:
                prepare_out_dir(out, ns.overwrite and i == 0)
                prepare_out_dir(sub, True)
                print(f"== {name}")
                if err is not None:
                    code = report_build_failure(sub, cfg, err)
                    table[name] = {"status": "failed", "error": f"{type(err).__name__}: {err}"}
                else:
                    m, code = run_one(cfg, sub, ns.quiet, loop)
            finally:
                if loop is not None:
                    loop.close()
            if m and "frames" in m:
                print_summary(m)
                table[name] = m
            late = interrupts.take_pending()  # after this run's files: stop before the next
        worst = max(worst, code)
        if late is not None:
            print(f"lapservo: interrupted by {late.signal_name} after {name}; the comparison "
                  "stops", file=sys.stderr)
            worst = max(worst, late.signum + 128)
        if worst > 3:  # interrupted: stop the comparison
            break
    write_comparison(out, table)
    print(f"wrote {out / 'comparison.md'} and {out / 'comparison.json'}")
    if base.recording.enabled:
        merged = compare_recording(out, [n.replace(":", "_") for n in cfgs], base)
        if merged is not None:
            print(f"wrote {merged} (every controller's series overlaid, its scope image in a tab)")
    return worst


def compare_recording(out: Path, subs: list[str], cfg) -> Path | None:
    """``comparison.rrd``: the controllers' recordings in one (None: none was written, or it
    could not be written: said on stderr, the comparison's other files stand)."""
    runs = {s: out / s / "recording.rrd" for s in subs if (out / s / "recording.rrd").exists()}
    if not runs:
        return None
    return write_merged(runs, out / "comparison.rrd", f"{cfg.name}-compare",
                        (cfg.render.width, cfg.render.height))


def write_merged(runs: dict[str, Path], path: Path, recording_id: str,
                 image_size: tuple[int, int]) -> Path | None:
    """``path``: the recordings ``{name: rrd}`` in one (None where it could not be written:
    said on stderr, the run's other files stand)."""
    from lapservo.recording_compare import merge_recordings  # Rerun: only with recordings

    try:
        merge_recordings(runs, path, recording_id, image_size)
    except (OSError, ValueError, RuntimeError) as e:  # a full disk, a recording Rerun refuses
        print(f"lapservo: {path.name} could not be written ({e})", file=sys.stderr)
        return None
    return path
