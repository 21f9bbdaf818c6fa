"""The ``lapservo`` command: argparse subcommands, each a thin driver of the library.

    lapservo run SCENE [--controller SPEC] [--tracker SPEC] [--set KEY=VALUE ...] --out DIR
    lapservo demo [--out DIR]                 the default closed-loop run, embedded defaults
    lapservo compare SCENE --controllers a,b  several controllers, same scene and seed
    lapservo config SCENE [--set ...]         the fully resolved configuration as TOML
    lapservo replicate ch2|ch3|ch4|ch5|all    the thesis's experiments (free camera)
    lapservo bench NAME                       benchmarks (from a source checkout)
    lapservo train --timesteps N --out DIR    PPO on vectorized envs (needs lapservo[rl])
    lapservo evaluate [--policy P.zip]        a policy beside the controllers, paired seeds

SCENE is a TOML file or the name of a packaged scene (``combined``, ``breathing``, ...).
Every option that sets a configuration value goes through the same validation as the file.
"""

from __future__ import annotations

import argparse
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
# Rerun's file sink logs its own lines when a write fails (a full disk); the CLI names an
# incomplete recording itself, in one line (cli_outputs.finish_run_files). A user's RUST_LOG wins.
os.environ.setdefault("RUST_LOG", "warn,re_log_encoding=off,re_sdk::recording_stream=off")

from lapservo import __version__, interrupts  # noqa: E402 - after the thread settings
from lapservo.cli_outputs import (  # noqa: E402, F401 - re-exported (the CLI's API)
    RUN_FILES,
    SUMMARY_KEYS,
    BadInput,
    check_out_dir,
    out_path,
    prepare_out_dir,
    write_comparison,
)
from lapservo.cli_run import DEMO, cmd_compare, cmd_run, load_cli_config, write_merged  # noqa: E402, F401
from lapservo.config import to_toml  # noqa: E402
from lapservo.errors import InputError, LapservoError  # noqa: E402
from lapservo.interrupts import RunInterrupted  # noqa: E402, F401 - re-exported
from lapservo.learn import commands as learn_commands  # noqa: E402
from lapservo.replicate import main as replicate_main  # noqa: E402
from lapservo.schema import ConfigError, read_toml  # noqa: E402
from lapservo.sweep import SweepSpec, expand, load_spec  # noqa: E402
from lapservo.sweep.report import write_reports  # noqa: E402
from lapservo.sweep.runner import finished, result_row, run_sweep  # noqa: E402
from lapservo.sweep.seeds import check_seeds_differ  # noqa: E402

_SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
_BENCHES = {
    "controller": "bench_controller.py",
    "scene": "bench_scene.py",
    "tracking": "bench_tracking.py",
    "ik": "bench_ik.py",
    "loop": "bench_loop.py",
    "growth": "bench_growth.py",
    "estimator": "bench_estimator.py",
    "learn": "bench_learn.py",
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
        p.add_argument("--estimator", metavar="SPEC", default=None,
                       help="none, rest, rigid, deform, deform_depth or 'package.module:Class' "
                       "(default: the file's estimator.name; docs/estimation.md)")
        p.add_argument("--seconds", type=float, default=None, help="sim time (default: run.seconds)")
        p.add_argument("--seed", type=int, default=None, help="seed (default: run.seed)")
        config_opts(p)
        p.add_argument("--out", type=out_path, default=None,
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
    p.add_argument("--out", type=out_path, required=True, help="sweep folder (reused: resumes)")
    p.add_argument("--address", default=None, help="a Ray cluster's address (default: a local Ray)")
    p.add_argument("--workers", type=int, default=None,
                   help="parallel runs on the local Ray (default: the machine's cores)")
    p.add_argument("--compare-seed", type=int, default=None, metavar="SEED",
                   help="with --record: also write OUT/comparison_seed_SEED.rrd, that seed's "
                   "runs in one recording (as lapservo compare)")
    p.add_argument("--allow-identical-seeds", action="store_true",
                   help="run seeds that all draw the same scenario (refused by default: a "
                   "scene without [randomize] repeats one run, and intervals over it mean nothing)")
    p = sub.add_parser("replicate", allow_abbrev=False, formatter_class=fmt,
                       help="replicate the thesis's experiments (free camera)",
                       description="Replicate the thesis's kinematic experiments (free camera).")
    p.add_argument("chapters", nargs="+", choices=["ch2", "ch3", "ch4", "ch5", "all"])
    p.add_argument("--out", type=out_path, required=True, help="output folder")
    p.add_argument("--quick", action="store_true", help="small sizes (tests, CI)")

    learn_commands.add_parsers(sub, fmt)  # train, evaluate (lapservo.learn; docs/learning.md)
    p = sub.add_parser("bench", help="run a benchmark (source checkout)", formatter_class=fmt)
    p.add_argument("name", choices=sorted(_BENCHES))
    p.add_argument("args", nargs=argparse.REMAINDER, help="the benchmark's own options")
    return ap


# ----------------------------------------------------------------------------- commands


def cmd_config(ns) -> int:
    cfg = load_cli_config(ns.scene, ns.sets)
    sys.stdout.write(to_toml(cfg))
    return 0


def cmd_sweep(ns) -> int:
    try:
        import ray  # noqa: F401 - Ray: only to say it is missing, in one line
    except ImportError:
        raise BadInput("lapservo sweep needs Ray: pip install 'lapservo[sweep]'") from None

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
    _check_compare_seed(ns.compare_seed, spec, runs)
    if not (ns.allow_identical_seeds or spec.allow_identical_seeds):
        check_seeds_differ(runs)  # ConfigError: exit 2, one line
    rows = []
    try:
        rows = run_sweep(runs, ns.out, address=ns.address, workers=ns.workers)
    except KeyboardInterrupt:
        rows = [result_row(m, r.labels, str(ns.out / "runs" / r.run_id)) for r in runs
                if (m := finished(ns.out / "runs" / r.run_id)) is not None]
        write_reports(rows, spec.controllers, ns.out)
        print(f"wrote {ns.out}/results.csv, summary.md, summary.png ({len(rows)} runs)")
        return 130
    write_reports(rows, spec.controllers, ns.out)
    failed = sum(r.get("status") == "failed" for r in rows)
    print(f"wrote {ns.out}/results.csv, summary.md, summary.png ({len(rows)} runs, {failed} failed)")
    if ns.compare_seed is not None:
        _sweep_comparison(ns.out, ns.compare_seed, runs[0].config)
    return 1 if failed else 0


def _check_compare_seed(seed: int | None, spec: SweepSpec, runs) -> None:
    if seed is None:
        return
    if not spec.record:
        raise BadInput("--compare-seed needs --record (record = true in a spec): it merges the "
                       "runs' recordings")
    if seed not in {r.seed for r in runs}:
        raise BadInput(f"--compare-seed {seed}: not one of the sweep's seeds ({spec.seeds})")


def _sweep_comparison(out: Path, seed: int, cfg: dict) -> None:
    """OUT/comparison_seed_SEED.rrd: the seed's runs in one recording (said when none exist)."""
    from lapservo.recording_compare import sweep_recordings  # Rerun: only with recordings

    runs = sweep_recordings(out, seed)
    if not runs:
        print(f"lapservo: no recording of seed {seed} to merge", file=sys.stderr)
        return
    size = (cfg["render"]["width"], cfg["render"]["height"])
    path = write_merged(runs, out / f"comparison_seed_{seed}.rrd", f"sweep-seed-{seed}", size)
    if path is not None:
        print(f"wrote {path} ({len(runs)} runs of seed {seed} overlaid, each scope image in a tab)")


def _is_spec(path: str) -> bool:
    data, _ = read_toml(path)
    return "sweep" in data


def cmd_replicate(ns) -> int:
    argv = [*ns.chapters, "--out", str(ns.out), *(["--quick"] if ns.quick else [])]
    return int(replicate_main(argv) or 0)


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
    "train": lambda ns: _learn("cmd_train", ns),
    "evaluate": lambda ns: _learn("cmd_evaluate", ns),
}


def _learn(name: str, ns) -> int:

    return getattr(learn_commands, name)(ns)


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit code (README, "Exit codes"): 0 completed and healthy,
    1 failed, 2 bad input, 3 completed but degraded, 128 + N interrupted by signal N."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ns = build_parser().parse_args(argv)
    choose_gl_backend()
    previous = interrupts.install() if ns.command in ("run", "demo", "compare") else {}
    try:
        return _COMMANDS[ns.command](ns)
    except InputError as e:  # ConfigError, PluginError, PlanError, OrganMeshError, ...
        print(f"lapservo: error: {e}", file=sys.stderr)
        return 2
    except FileNotFoundError as e:  # resources.scene_path's documented error (the sweep's scenes)
        print(f"lapservo: error: {e}", file=sys.stderr)
        return 2
    except LapservoError as e:  # RunError, OutputError, ... outside a run (a run reports its own)
        print(f"lapservo: error: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as e:  # outside a run's deferred signals (e.g. the scene's build)
        when = ("outside a run; every run that started has its files finished"
                if interrupts.ran() else "before the run started; nothing written")
        print(f"lapservo: interrupted by {getattr(e, 'signal_name', 'SIGINT')} {when}",
              file=sys.stderr)
        return 128 + getattr(e, "signum", 2)
    finally:
        interrupts.restore(previous)  # main() called in-process (tests) leaves them as found


if __name__ == "__main__":
    raise SystemExit(main())
