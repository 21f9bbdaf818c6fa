"""The ``lapservo`` command: argparse subcommands, each a thin driver of the library.

    lapservo run SCENE [--controller SPEC] [--tracker SPEC] [--set KEY=VALUE ...] --out DIR
    lapservo demo [--out DIR]                 the default closed-loop run, embedded defaults
    lapservo compare SCENE --controllers a,b  several controllers, same scene and seed
    lapservo config SCENE [--set ...]         the fully resolved configuration as TOML
    lapservo replicate ch2|ch3|ch4|ch5|all    the thesis's experiments (free camera)
    lapservo bench NAME                       benchmarks (from a source checkout)

SCENE is a TOML file or the name of a packaged scene (``combined``, ``breathing``, ...).
Every option that sets a configuration value goes through the same validation as the file.
"""

from __future__ import annotations

import argparse
import json
import os
import runpy
import sys
from pathlib import Path

# lapservo's matrices are small (6 x 2N normal equations, 6x6 solves): multi-threaded BLAS only
# adds overhead there (measured 5x slower on 2 threads), and the second core is better left to
# rendering. The same holds for OpenCV's thread pool on the tracker's many small calls (one
# thread: 15-20 % faster per frame than two). Set before numpy is imported; a user's setting wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENCV_FOR_THREADS_NUM"):
    os.environ.setdefault(_var, "1")

_SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
_BENCHES = {
    "controller": "bench_controller.py",
    "scene": "bench_scene.py",
    "tracking": "bench_tracking.py",
    "ik": "bench_ik.py",
    "loop": "bench_loop.py",
    "growth": "bench_growth.py",
}
SUMMARY_KEYS = (
    "roi_view_error_px",
    "roi_tracked_view_error_px",
    "view_error_px",
    "pose_deviation_mm",
    "pose_deviation_deg",
    "rcm_error_mm",
    "tracker_error_px",
)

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


def choose_gl_backend(environ=os.environ) -> str | None:
    """Pick ``MUJOCO_GL=egl`` when there is no display (a headless shell), unless the user set
    it; returns the backend chosen (None: left alone)."""
    if environ.get("MUJOCO_GL"):
        return None
    if sys.platform.startswith("linux") and not (
        environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY")
    ):
        environ["MUJOCO_GL"] = "egl"
        environ.setdefault("PYOPENGL_PLATFORM", "egl")
        return "egl"
    return None


# ----------------------------------------------------------------------------- parser


def _version() -> str:
    from lapservo import __version__

    return __version__


def build_parser() -> argparse.ArgumentParser:
    fmt = argparse.ArgumentDefaultsHelpFormatter
    ap = argparse.ArgumentParser(
        prog="lapservo",
        description="Visual servoing of an arm-held laparoscope on a deforming liver.",
        formatter_class=fmt,
        allow_abbrev=False,
    )
    ap.add_argument("-V", "--version", action="version", version=f"lapservo {_version()}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)

    def scene_arg(p):
        p.add_argument("scene", help="scene TOML file, or a packaged scene name (e.g. combined)")

    def config_opts(p):
        p.add_argument(
            "--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
            help="override any configuration key, e.g. --set controller.gain=3 (repeatable)",
        )

    def run_opts(p, single_controller=True):
        if single_controller:
            p.add_argument("--controller", metavar="SPEC", default=None,
                           help="built-in name (open_loop, stacked, averaged, deformation, thesis)"
                           " or 'package.module:Class' (default: the file's controller.name)")
        p.add_argument("--tracker", metavar="SPEC", default=None,
                       help="klt, truth or 'package.module:Class' (default: the file's tracker.kind)")
        p.add_argument("--seconds", type=float, default=None, help="sim time (default: run.seconds)")
        p.add_argument("--seed", type=int, default=None, help="seed (default: run.seed)")
        config_opts(p)
        p.add_argument("--out", type=Path, default=None,
                       help="output folder (default: runs/<scene name>)")
        p.add_argument("--no-record", action="store_true", help="skip the Rerun recording")
        p.add_argument("--overwrite", action="store_true",
                       help="reuse a non-empty output folder (its old run files are removed first)")
        p.add_argument("--quiet", action="store_true", help="no progress output")

    p = sub.add_parser("run", allow_abbrev=False, help="run one closed-loop scene", formatter_class=fmt,
                       description="Run one closed-loop scene (arm, scope, liver, tracker).")
    scene_arg(p)
    run_opts(p)
    p = sub.add_parser("demo", allow_abbrev=False, help="run the default closed-loop demo", formatter_class=fmt,
                       description="The default demo (embedded defaults, no file needed).")
    run_opts(p)
    p = sub.add_parser("compare", allow_abbrev=False, help="compare controllers on one scene and seed",
                       formatter_class=fmt)
    scene_arg(p)
    p.add_argument("--controllers", default="open_loop,stacked,thesis",
                   help="comma-separated controller specs")
    run_opts(p, single_controller=False)
    p = sub.add_parser("config", allow_abbrev=False, help="print the fully resolved configuration as TOML",
                       formatter_class=fmt)
    p.add_argument("scene", help="scene TOML file, a packaged scene name, or 'demo'")
    config_opts(p)
    p = sub.add_parser("sweep", allow_abbrev=False, formatter_class=fmt,
                       help="run scenes x controllers x seeds x variants on Ray",
                       description="A resumable study on Ray: every run in its own folder "
                       "named by a hash of its resolved configuration, results.csv, summary.md "
                       "(intervals over seeds, paired differences) and summary.png.")
    p.add_argument("specs", nargs="+", metavar="SCENE_OR_SPEC",
                   help="scene files or names, or one sweep spec TOML (studies/*.toml)")
    p.add_argument("--controllers", default=None, help="comma-separated (default open_loop,stacked,thesis)")
    p.add_argument("--seeds", default=None, help="e.g. 0-9 or 0,3,5 (default 0-9)")
    p.add_argument("--variants", default=None, help="none,noise:3,latency:0.1,... (default none)")
    config_opts(p)
    p.add_argument("--seconds", type=float, default=None, help="sim time per run (default 10)")
    p.add_argument("--record", action="store_true", help="write every run's Rerun recording")
    p.add_argument("--out", type=Path, required=True, help="sweep folder (reused: resumes)")
    p.add_argument("--address", default=None, help="a Ray cluster's address (default: a local Ray)")
    p.add_argument("--workers", type=int, default=None,
                   help="parallel runs on the local Ray (default: the machine's cores)")
    p.add_argument("--allow-identical-seeds", action="store_true",
                   help="run seeds that all draw the same scenario (refused by default: a "
                   "scene without [randomize] repeats one run, and intervals over it mean nothing)")
    p = sub.add_parser("replicate", help="replicate the thesis's experiments (free camera)",
                       add_help=False)
    p.add_argument("args", nargs=argparse.REMAINDER)
    p = sub.add_parser("bench", help="run a benchmark (source checkout)", formatter_class=fmt)
    p.add_argument("name", choices=sorted(_BENCHES))
    p.add_argument("args", nargs=argparse.REMAINDER, help="the benchmark's own options")
    return ap


# ----------------------------------------------------------------------------- commands


def load_cli_config(scene: str | None, sets: list[str], ns=None):
    """The resolved config of a scene file/name (or the demo when ``scene`` is None) with the
    command's options turned into ``--set`` overrides (same validation as the file)."""
    from lapservo.config import config_from_dict, load_config

    sets = list(sets)
    if ns is not None:
        for opt, key in (("controller", "controller.name"), ("tracker", "tracker.kind"),
                         ("seconds", "run.seconds"), ("seed", "run.seed")):
            v = getattr(ns, opt, None)
            if v is not None:
                sets.append(f"{key}={json.dumps(v) if isinstance(v, str) else repr(v)}")
        if getattr(ns, "no_record", False):
            sets.append("recording.enabled=false")
    if scene is None or scene == "demo":
        return config_from_dict(DEMO, "<demo>", ".", sets)
    from lapservo.resources import scene_path

    return load_config(scene_path(scene), sets)


def _print_summary(m: dict) -> None:
    n = m.get("frames") or 0
    print(
        f"scene {m.get('scene')} | controller {m.get('controller')} | tracker {m.get('tracker')}"
        f" | {n} frames, {m.get('sim_time_s', 0):.1f} s sim in "
        f"{m.get('wall_time_s', 0):.1f} s (RTF {m.get('real_time_factor') or 0:.2f})"
    )
    for k in SUMMARY_KEYS:
        v = m.get(k) or {}
        if v.get("mean") is not None:
            cover = "" if v.get("n") == n else f"  (over {v.get('n')} of {n} frames)"
            print(
                f"  {k:<26} mean {v['mean']:8.3f}  p95 {v['p95']:8.3f}  max {v['max']:8.3f}{cover}"
            )
        else:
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


#: Files a run writes into its folder (removed first by --overwrite).
RUN_FILES = ("metrics.json", "summary.png", "recording.rrd", "traceback.txt",
             "comparison.json", "comparison.md")


class BadInput(Exception):
    """Bad input found before any expensive work: exit code 2, one line, no traceback."""


def check_out_dir(out: Path, overwrite: bool) -> None:
    """Refuse an output path that is a file, or a non-empty folder without ``--overwrite``
    (nothing is created here)."""
    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise BadInput(
            f"--out {out}: the folder is not empty (an earlier run?); choose another folder or "
            "pass --overwrite to replace its run files"
        )


def prepare_out_dir(out: Path, overwrite: bool) -> None:
    """Create ``out`` and check that it is writable; with ``overwrite``, remove the old run's
    files first (so no stale recording sits beside new metrics)."""
    import shutil
    import tempfile

    try:
        out.mkdir(parents=True, exist_ok=True)
        if overwrite:
            for name in RUN_FILES:
                (out / name).unlink(missing_ok=True)
            for sub in out.iterdir():  # compare: one folder per controller
                if sub.is_dir() and (sub / "metrics.json").exists():
                    shutil.rmtree(sub)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".write-test."):
            pass
    except OSError as e:
        raise BadInput(f"--out {out}: cannot write there ({e.strerror or e})") from e


class RunInterrupted(KeyboardInterrupt):
    """SIGTERM / SIGHUP, handled like Ctrl-C: the run stops at the current frame, the recording
    is finalised and metrics.json says ``status: interrupted`` and the signal."""

    def __init__(self, signum: int) -> None:
        import signal

        self.signum = signum
        self.signal_name = signal.Signals(signum).name
        super().__init__(self.signal_name)


def _install_signal_handlers() -> None:
    import signal

    def handler(signum, frame):
        for s in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(s, signal.SIG_IGN)  # one interruption; let the outputs be finalised
        raise RunInterrupted(signum)

    for s in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, handler)


def _build_loop(cfg):
    """The closed loop, built before any output is written; bad plans, plug-ins or meshes are
    bad input (exit 2)."""
    from lapservo.loop import ClosedLoop

    try:
        return ClosedLoop(cfg)
    except (ValueError, ImportError) as e:  # PlanError, PluginError, OrganMeshError, ...
        raise BadInput(str(e)) from e


def _prepare_and_build(cfg, out: Path, overwrite: bool):
    """Output folder checked writable first (cheap), then the loop built; a build refused as bad
    input leaves no folder behind that this call created."""
    import shutil

    created = not out.exists()
    prepare_out_dir(out, overwrite)
    try:
        return _build_loop(cfg)
    except BaseException:
        if created and out.is_dir() and not any(out.iterdir()):
            shutil.rmtree(out, ignore_errors=True)
        raise


def _run(cfg, out: Path, quiet: bool, loop) -> tuple[dict, int]:
    """Run with the standard observers; (metrics, exit code)."""
    import traceback

    from lapservo.loop import run_closed_loop
    from lapservo.loop.health import EXIT_FAILED, exit_code
    from lapservo.metrics import read_metrics

    try:
        res = run_closed_loop(cfg, out, progress=not quiet, loop=loop)
    except KeyboardInterrupt as e:
        m = read_metrics(out) or {}
        sig = getattr(e, "signal_name", "SIGINT")
        print(f"lapservo: interrupted by {sig} after {m.get('frames', 0)} frames; "
              f"{out}/metrics.json and the recording hold them", file=sys.stderr)
        return m, exit_code("interrupted", getattr(e, "signum", 2))
    except Exception as e:  # noqa: BLE001 - a failed run: one line here, the traceback in a file
        try:
            (out / "traceback.txt").write_text(traceback.format_exc())
        except OSError:
            pass  # the disk that failed the run may not take the trace either
        m = read_metrics(out) or {}
        print(f"lapservo: error: the run failed after {m.get('frames', 0)} frames: "
              f"{type(e).__name__}: {e} (metrics.json has the error, traceback.txt the trace)",
              file=sys.stderr)
        return m, EXIT_FAILED
    return res.metrics, exit_code(res.metrics.get("status", "failed"))


def cmd_run(ns) -> int:
    cfg = load_cli_config(None if ns.command == "demo" else ns.scene, ns.sets, ns)
    out = ns.out or Path("runs") / cfg.name
    check_out_dir(out, ns.overwrite)
    if ns.seed is not None:
        from lapservo.scenario import seed_note

        note = seed_note(cfg)
        if note:
            print(f"lapservo: {note}", file=sys.stderr)
    loop = _prepare_and_build(cfg, out, ns.overwrite)
    try:
        m, code = _run(cfg, out, ns.quiet, loop)
    finally:
        loop.close()
    if m:
        _print_summary(m)
        files = "metrics.json, summary.png" + (", recording.rrd" if cfg.recording.enabled else "")
        print(f"wrote {out}/: {files}")
    return code


def cmd_compare(ns) -> int:
    import dataclasses

    from lapservo.config import with_overrides

    names = [c.strip() for c in ns.controllers.split(",") if c.strip()]
    if not names:
        raise BadInput("--controllers is empty")
    base = load_cli_config(ns.scene, ns.sets, ns)
    out = ns.out or Path("runs") / base.name
    check_out_dir(out, ns.overwrite)
    cfgs = {}
    for name in names:  # every controller spec checked before anything runs
        cfg = with_overrides(base, [f"controller.name={json.dumps(name)}"])
        cfgs[name] = dataclasses.replace(cfg, name=base.name)
    prepare_out_dir(out, ns.overwrite)
    table, worst = {}, 0
    for name, cfg in cfgs.items():
        print(f"== {name}")
        sub = out / name.replace(":", "_")
        loop = _prepare_and_build(cfg, sub, True)
        try:
            m, code = _run(cfg, sub, ns.quiet, loop)
        finally:
            loop.close()
        if m:
            _print_summary(m)
            table[name] = m
        worst = max(worst, code)
        if code > 3:  # interrupted: stop the comparison
            break
    write_comparison(out, table)
    print(f"wrote {out / 'comparison.md'} and {out / 'comparison.json'}")
    return worst


def write_comparison(out: Path, table: dict) -> None:
    """``comparison.json`` as ``{"controllers": {NAME: metrics}}`` and a markdown table."""
    out.mkdir(parents=True, exist_ok=True)
    slim = {k: {kk: vv for kk, vv in v.items() if kk != "series"} for k, v in table.items()}
    from lapservo.metrics import atomic_write_text

    atomic_write_text(out / "comparison.json", json.dumps({"controllers": slim}, indent=1))
    cols = SUMMARY_KEYS
    lines = [
        "| controller | " + " | ".join(f"{c} mean / p95" for c in cols) + " | fallbacks |",
        "|---" * (len(cols) + 2) + "|",
    ]
    for name, m in slim.items():
        cells = []
        for c in cols:
            v = m.get(c) or {}
            cells.append("n/a" if v.get("mean") is None else f"{v['mean']:.2f} / {v['p95']:.2f}")
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {m.get('controller_fallbacks')} |")
    atomic_write_text(out / "comparison.md", "\n".join(lines) + "\n")


def cmd_config(ns) -> int:
    from lapservo.config import to_toml

    cfg = load_cli_config(ns.scene, ns.sets)
    sys.stdout.write(to_toml(cfg))
    return 0


def cmd_sweep(ns) -> int:
    try:
        import ray  # noqa: F401
    except ImportError:
        raise BadInput("lapservo sweep needs Ray: pip install 'lapservo[sweep]'") from None
    from lapservo.schema import ConfigError
    from lapservo.sweep import SweepSpec, expand, load_spec
    from lapservo.sweep.report import write_reports
    from lapservo.sweep.runner import run_sweep
    from lapservo.sweep.seeds import check_seeds_differ

    given = {k: getattr(ns, k) for k in ("controllers", "seeds", "variants", "seconds")
             if getattr(ns, k) is not None}
    one = ns.specs[0]
    if len(ns.specs) == 1 and one.endswith(".toml") and Path(one).is_file() and _is_spec(one):
        if given or ns.sets or ns.record:
            raise BadInput(f"{one} is a sweep spec: change it there, not with "
                           f"{', '.join('--' + k for k in given) or '--set/--record'}")
        spec = load_spec(one)
    else:
        try:
            spec = SweepSpec(
                scenes=list(ns.specs),
                controllers=(given.get("controllers") or "open_loop,stacked,thesis").split(","),
                seeds=given.get("seeds", "0-9"),
                variants=(given.get("variants") or "none").split(","),
                set=list(ns.sets),
                seconds=given.get("seconds", 10.0),
                record=ns.record,
            )
        except ConfigError as e:  # a lapservo family (InputError)
            raise BadInput(f"sweep: {e}") from None
    runs = expand(spec)
    if not (ns.allow_identical_seeds or spec.allow_identical_seeds):
        check_seeds_differ(runs)  # ConfigError: exit 2, one line
    rows = []
    try:
        rows = run_sweep(runs, ns.out, address=ns.address, workers=ns.workers)
    except KeyboardInterrupt:
        from lapservo.sweep.runner import finished, result_row

        rows = [result_row(m, r.labels, str(ns.out / "runs" / r.run_id)) for r in runs
                if (m := finished(ns.out / "runs" / r.run_id)) is not None]
        write_reports(rows, spec.controllers, ns.out)
        print(f"wrote {ns.out}/results.csv, summary.md, summary.png ({len(rows)} runs)")
        return 130
    write_reports(rows, spec.controllers, ns.out)
    failed = sum(r.get("status") == "failed" for r in rows)
    print(f"wrote {ns.out}/results.csv, summary.md, summary.png ({len(rows)} runs, {failed} failed)")
    return 1 if failed else 0


def _is_spec(path: str) -> bool:
    from lapservo.schema import read_toml

    data, _ = read_toml(path)
    return "sweep" in data


def cmd_replicate(ns) -> int:
    from lapservo.replicate import main as replicate_main

    return int(replicate_main(ns.args) or 0)


def cmd_bench(ns) -> int:
    path = _SCRIPTS / _BENCHES[ns.name]
    if not path.exists():
        print(f"lapservo bench: {path} not found (benchmarks run from a source checkout)",
              file=sys.stderr)
        return 2
    sys.argv = [str(path), *ns.args]
    try:
        runpy.run_path(str(path), run_name="__main__")
    except SystemExit as e:  # the scripts end with raise SystemExit(main())
        return int(e.code or 0)
    return 0


_COMMANDS = {
    "run": cmd_run,
    "demo": cmd_run,
    "compare": cmd_compare,
    "config": cmd_config,
    "replicate": cmd_replicate,
    "sweep": cmd_sweep,
    "bench": cmd_bench,
}


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code (README, "Exit codes"): 0 completed and healthy,
    1 failed, 2 bad input, 3 completed but degraded, 128 + N interrupted by signal N."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ns = build_parser().parse_args(argv)
    choose_gl_backend()
    from lapservo.config import ConfigError
    from lapservo.plugins import PluginError

    if ns.command in ("run", "demo", "compare"):
        _install_signal_handlers()
    try:
        return _COMMANDS[ns.command](ns)
    except (BadInput, ConfigError, PluginError, FileNotFoundError) as e:
        print(f"lapservo: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:  # before the run started (e.g. while the scene was built)
        print("lapservo: interrupted before the run started; nothing written", file=sys.stderr)
        return 128 + getattr(e, "signum", 2)


if __name__ == "__main__":
    raise SystemExit(main())
