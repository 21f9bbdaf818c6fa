"""lapservo/ViewHold-v0 in a few lines: one random-action episode and one thesis-policy episode.

    MUJOCO_GL=egl python scripts/example_gym.py --seconds 2 --seed 0

Both episodes run on the same seeded scenario of scenes/randomized.toml (``reset(seed=...)``
draws it without rebuilding the model); the returns (minus the summed ROI view error, px per
frame) are printed. docs/env.md describes the spaces, the reward and the options.

``--bench N``: instead, the environment's speed (docs/benchmarks.md): N random-action steps with
the KLT tracker and with the ground-truth tracker (no image tracking), and the reset times.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym

import lapservo  # noqa: F401 - registers lapservo/ViewHold-v0
from lapservo.env import make_policy


def episode(env, seed: int, act) -> tuple[float, int, dict]:
    obs, info = env.reset(seed=seed)
    ret, n = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(act(obs))
        ret += reward
        n += 1
        if terminated or truncated:
            return ret, n, info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="randomized", help="packaged scene name or TOML path")
    ap.add_argument("--seconds", type=float, default=2.0, help="episode length (s)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tracker", default=None, help="klt | truth (default: the scene's)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of the scene (repeatable), as lapservo run --set")
    ap.add_argument("--bench", type=int, default=0, metavar="N",
                    help="measure steps/s over N random-action steps per tracker, and reset times")
    args = ap.parse_args(argv)
    if args.bench:
        return bench(args)

    env = gym.make("lapservo/ViewHold-v0", scene=args.scene, seconds=args.seconds,
                   tracker=args.tracker, overrides=args.sets, render_mode="rgb_array")
    env.action_space.seed(args.seed)
    thesis = make_policy("thesis", env)
    for name, act in (("random", lambda obs: env.action_space.sample()), ("thesis", thesis)):
        t0 = time.perf_counter()
        ret, n, info = episode(env, args.seed, act)
        wall = time.perf_counter() - t0
        end = info.get("termination", "truncated")
        print(f"{name:>7}: return {ret:9.1f} over {n} steps ({end}), mean ROI view error "
              f"{-ret / n:6.2f} px, {n / wall:5.1f} steps/s")
    frame = env.render()
    print(f"scenario of seed {args.seed}: {env.unwrapped.loop.episode.info.get('scenario', {})}")
    print(f"last scope image {frame.shape} {frame.dtype}")
    env.close()
    return 0


def bench(args) -> int:
    """Steps/s with random actions (episodes restarted as they end) and reset times. Reports
    1 / median step time (robust to other jobs on the machine) and steps over total wall time."""
    import statistics

    for tracker in ("klt", "truth"):
        env = gym.make("lapservo/ViewHold-v0", scene=args.scene, seconds=args.seconds,
                       tracker=tracker, overrides=args.sets)
        env.action_space.seed(args.seed)
        t0 = time.perf_counter()
        env.reset(seed=args.seed)
        build = time.perf_counter() - t0
        resets, dts, seed = [], [], args.seed
        while len(dts) < args.bench:
            t0 = time.perf_counter()
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            dts.append(time.perf_counter() - t0)
            if term or trunc:
                seed += 1
                _, info = env.reset(seed=seed)
                resets.append(info["reset_time_s"])
        u = env.unwrapped
        reset_txt = (f"reset median {statistics.median(resets) * 1e3:.0f} ms, max "
                     f"{max(resets) * 1e3:.0f} ms" if resets else "no reset")
        print(f"tracker {tracker}: {1.0 / statistics.median(dts):5.1f} steps/s (1/median step; "
              f"{len(dts) / sum(dts):5.1f} over the wall time) at {u.cfg.render.width}x"
              f"{u.cfg.render.height}, {len(dts)} steps; first reset with the build {build:.2f} s;"
              f" {reset_txt} ({len(resets)} resets)")
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
