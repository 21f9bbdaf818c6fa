"""Benchmark the training loop's env steps per second: PPO (stable-baselines3, CPU torch) on 1
and 2 vectorized ViewHold-v0 envs, truth tracker, state observations, today's env.

    MUJOCO_GL=egl python scripts/bench_learn.py --steps 1500 --out docs/data/learn_bench.json

Per configuration, the envs are built and reset first (not timed); then ``model.learn`` runs
``--steps`` env steps (rollouts of ``--n-steps`` per env, PPO updates included: the rate a
training sees). ``env only`` is one env stepped with random actions and no learner (the env's
own rate, resets included). The machine is shared: the load average before and after each
configuration is recorded beside its rate. This is the baseline the env's fast state mode must
beat by 1.5x (1 env) and 1.8x (2 envs) (issue 23).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OPENCV_FOR_THREADS_NUM"):
    os.environ.setdefault(_v, "1")  # before numpy

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from lapservo.learn.observations import STATE_KEYS  # noqa: E402
from lapservo.learn.threads import pin_threads  # noqa: E402


def env_only(env_kwargs: dict, steps: int) -> dict:
    from lapservo.learn.vec import make_env

    env = make_env(env_kwargs, seed=0, env_index=0)
    env.reset()
    env.action_space.seed(0)
    t0, episodes = time.perf_counter(), 0
    for _ in range(steps):
        _obs, _r, term, trunc, _info = env.step(env.action_space.sample())
        if term or trunc:
            episodes += 1
            env.reset()
    wall = time.perf_counter() - t0
    env.close()
    return {"steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "episodes": episodes}


def ppo_loop(env_kwargs: dict, n_envs: int, steps: int, n_steps: int) -> dict:
    from stable_baselines3 import PPO

    from lapservo.learn.vec import make_vec_env

    vec = make_vec_env(n_envs, env_kwargs, seed=0)
    model = PPO("MlpPolicy", vec, n_steps=n_steps, batch_size=64, seed=0, device="cpu", verbose=0)
    vec.reset()  # builds the envs (not timed)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    vec.close()
    done = int(model.num_timesteps)
    return {"steps": done, "wall_s": wall, "steps_per_s": done / wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1500, help="env steps per configuration")
    ap.add_argument("--n-steps", type=int, default=250, help="PPO rollout length per env")
    ap.add_argument("--seconds", type=float, default=4.0, help="episode length (s)")
    ap.add_argument("--envs", default="1,2", help="comma-separated env counts for the PPO loop")
    ap.add_argument("--out", type=Path, default=None, help="write the JSON here")
    args = ap.parse_args(argv)
    pin_threads()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()  # at the start: the code run
    kw = {"scene": "randomized", "tracker": "truth", "seconds": args.seconds,
          "observations": STATE_KEYS}
    rows = []
    configs = [("env only", 1)] + [("PPO", int(n)) for n in args.envs.split(",")]
    for name, n in configs:
        load0 = os.getloadavg()[0]
        r = env_only(kw, args.steps) if name == "env only" else ppo_loop(kw, n, args.steps, args.n_steps)
        rows.append({"config": name, "envs": n, **r, "load_before": load0,
                     "load_after": os.getloadavg()[0]})
        print(f"{name}, {n} env(s): {r['steps_per_s']:.1f} env steps/s ({r['steps']} steps, "
              f"{r['wall_s']:.1f} s; load {load0:.1f} -> {rows[-1]['load_after']:.1f})", flush=True)
    print("\n| loop | envs | env steps/s | steps | wall s | load (1 min) before -> after |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['config']} | {r['envs']} | {r['steps_per_s']:.1f} | {r['steps']} | "
              f"{r['wall_s']:.1f} | {r['load_before']:.1f} -> {r['load_after']:.1f} |")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({
            "what": "env steps/s of the PPO training loop, ViewHold-v0, truth tracker, state obs",
            "args": {k: str(v) for k, v in vars(args).items()}, "env_kwargs": kw, "rows": rows,
            "commit": commit, "cpus": os.cpu_count(), "python": platform.python_version(),
        }, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
