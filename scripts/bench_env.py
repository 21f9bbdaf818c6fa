"""Benchmark ViewHold-v0's steps per second: today's observation vs the fast state mode.

    MUJOCO_GL=egl python scripts/bench_env.py --steps 150 --repeats 3 --out docs/data/env_fast_bench.json

Truth tracker, scenes/randomized.toml, 4 s episodes, random actions in [-0.3, 0.3]. Modes, each
one env on ONE core (``sched_setaffinity``; BLAS/OpenMP threads 1), interleaved in every repeat
so that the machine's load hits them alike:

- ``default``: today's default observation (``rgb``, ``uv``, ``valid``, ``uv_ref``): renders;
- ``state, rendering``: the state keys with ``fast=False`` (the env before the fast mode: it
  rendered an image nobody read);
- ``fast``: the state keys and the scope keys (``trocar``, ``trocar_rate``, ``plan_time``), the
  fast state mode (renders nothing).

A repeat times ``--steps`` calls of ``step`` (resets between episodes are not timed: seeds 0
and 1 alternate, so the plan check's cache is warm). The rate is the median over repeats. Then
``fast`` on 2 envs (Gymnasium's ``AsyncVectorEnv``, spawn, on both cores): env steps per second
of the pair, from built and reset envs. Ratios are against ``default`` of the same run.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OPENCV_FOR_THREADS_NUM"):
    os.environ.setdefault(_v, "1")  # before numpy

import argparse  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

STATE = ("uv", "valid", "uv_ref", "tracked")
MODES = {
    "default": {"observations": ("rgb", "uv", "valid", "uv_ref")},
    "state, rendering": {"observations": STATE, "fast": False},
    "fast": {"observations": STATE + ("trocar", "trocar_rate", "plan_time")},
}


def timed_steps(env, steps: int, rng: np.random.Generator, seed: list) -> float:
    """Wall seconds of ``steps`` env steps (resets not timed)."""
    wall = 0.0
    for _ in range(steps):
        a = rng.uniform(-0.3, 0.3, env.action_space.shape).astype(np.float32)
        t0 = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        wall += time.perf_counter() - t0
        if term or trunc:
            seed[0] = 1 - seed[0]
            env.reset(seed=seed[0])
    return wall


def vector_rate(kwargs: dict, steps: int) -> float:
    """Env steps per second of 2 async envs (both cores), built and reset before the clock."""
    import gymnasium as gym

    import lapservo  # noqa: F401 - registers the env

    vec = gym.make_vec("lapservo/ViewHold-v0", num_envs=2, vectorization_mode="async",
                       vector_kwargs={"context": "spawn"}, **kwargs)
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        vec.step(rng.uniform(-0.3, 0.3, vec.action_space.shape).astype(np.float32))
    wall = time.perf_counter() - t0
    vec.close()
    return 2 * steps / wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=150, help="timed steps per mode and repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--vec-steps", type=int, default=200, help="steps of the 2-env vector (each)")
    ap.add_argument("--out", type=Path, default=None, help="write the JSON here")
    args = ap.parse_args(argv)
    from lapservo.env.view_hold import ViewHoldEnv

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=Path(__file__).parent).stdout.strip()
    cores = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cores[0]})
    common = {"scene": "randomized", "tracker": "truth", "seconds": 4.0}
    envs = {name: ViewHoldEnv(**common, **kw) for name, kw in MODES.items()}
    seeds = {name: [0] for name in MODES}
    for name, env in envs.items():
        env.reset(seed=0)
        timed_steps(env, 10, np.random.default_rng(9), seeds[name])  # warm up
    load0 = os.getloadavg()[0]
    rates: dict[str, list[float]] = {name: [] for name in MODES}
    for r in range(args.repeats):
        for name, env in envs.items():
            wall = timed_steps(env, args.steps, np.random.default_rng(r), seeds[name])
            rates[name].append(args.steps / wall)
    for env in envs.values():
        env.close()
    os.sched_setaffinity(0, set(cores))
    vec = vector_rate({**common, **MODES["fast"]}, args.vec_steps) if len(cores) > 1 else None
    base = statistics.median(rates["default"])
    rows = [{"mode": n, "envs": 1, "cores": 1, "steps_per_s": statistics.median(v),
             "repeats": v, "ratio": statistics.median(v) / base} for n, v in rates.items()]
    if vec is not None:
        rows.append({"mode": "fast", "envs": 2, "cores": 2, "steps_per_s": vec,
                     "ratio": vec / base})
    out = {"commit": commit, "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
           "steps": args.steps, "repeats": args.repeats, "vec_steps": args.vec_steps,
           "load_average_1min": [load0, os.getloadavg()[0]], "rows": rows}
    for row in rows:
        print(f"{row['mode']:>18} envs={row['envs']} {row['steps_per_s']:7.1f} steps/s  "
              f"x{row['ratio']:.2f}")
    print(f"load average {out['load_average_1min'][0]:.1f} -> {out['load_average_1min'][1]:.1f}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
