"""The ``lapservo`` command: one subcommand per job, each delegating to the library.

    lapservo replicate ch2|ch3|ch4|ch5|all --out DIR [--quick]
    lapservo bench controller [--out FILE]
    lapservo demo [--out DIR]        (the default closed-loop run, once it exists)

Subcommands import their modules lazily so ``lapservo --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import os
import runpy
import sys
from pathlib import Path

# lapservo's matrices are small (6 x 2N normal equations, 6x6 solves): multi-threaded BLAS only adds
# overhead there (measured 5x slower on 2 threads), and the second core is better left to rendering.
# Must be set before numpy is imported; a user's explicit setting wins.
# The same holds for OpenCV's thread pool on the tracker's many small calls (one thread: about
# 15-20 % faster per frame than two here).
for _var in (
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "OPENCV_FOR_THREADS_NUM",
):
    os.environ.setdefault(_var, "1")

_SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"

#: Subcommands handled by a library module's ``main(argv) -> int``.
_MODULE_COMMANDS = {
    "replicate": ("lapservo.replicate", "Replicate the thesis's experiments (kinematic camera)."),
    "run": ("lapservo.loop_cli", "Run one closed-loop scene (arm, scope, liver, tracker)."),
    "demo": ("lapservo.loop_cli", "Run the default closed-loop demo."),
    "compare": ("lapservo.loop_cli", "Compare controllers on one scene and seed."),
}

_BENCHES = {
    "controller": "bench_controller.py",
    "scene": "bench_scene.py",
    "tracking": "bench_tracking.py",
    "ik": "bench_ik.py",
    "loop": "bench_loop.py",
}


def _bench(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="lapservo bench", description="Run a benchmark script.")
    ap.add_argument("name", choices=sorted(_BENCHES))
    ns, rest = ap.parse_known_args(argv)
    path = _SCRIPTS / _BENCHES[ns.name]
    if not path.exists():
        print(
            f"lapservo bench: {path} not found (benchmarks run from a source checkout)",
            file=sys.stderr,
        )
        return 2
    sys.argv = [str(path), *rest]
    try:
        runpy.run_path(str(path), run_name="__main__")
    except SystemExit as e:  # the scripts end with raise SystemExit(main())
        return int(e.code or 0)
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = {**{k: v[1] for k, v in _MODULE_COMMANDS.items()}, "bench": "Run a benchmark."}
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: lapservo COMMAND [ARGS]\n\ncommands:")
        for name, desc in commands.items():
            print(f"  {name:<10} {desc}")
        return 0 if argv else 2
    if argv[0] in ("-V", "--version"):
        from lapservo import __version__

        print(__version__)
        return 0
    cmd, rest = argv[0], argv[1:]
    if cmd == "bench":
        return _bench(rest)
    if cmd not in _MODULE_COMMANDS:
        print(
            f"lapservo: unknown command {cmd!r}; choose from {', '.join(commands)}", file=sys.stderr
        )
        return 2
    module = importlib.import_module(_MODULE_COMMANDS[cmd][0])
    if cmd == "replicate":
        return int(module.main(rest) or 0)
    return int(module.main([cmd, *rest]) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
