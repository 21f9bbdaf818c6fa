"""Benchmark the ch. 5 weighted least-squares solve at 1k, 20k and 130k triangles on one core.

One "solve" is the whole per-frame controller step from measurements to correction: projected
areas of all triangles, eq. A.47 weights with the floor, per-vertex interaction matrices, the
vertex-reduced normal equations and the rank-case solve. The naive baseline stacks the 6T x 6
weighted matrix and takes its pseudo-inverse (the thesis's W^+).

    python scripts/bench_controller.py [--out out/bench_controller.json] [--repeats 30]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"  # one core, as the issue asks; must precede the numpy import

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from lapservo.camera import world_to_camera  # noqa: E402
from lapservo.control import (  # noqa: E402
    MeshWeightedLS,
    combine_weights,
    thesis_weights,
    weighted_ls_correction,
    weighted_ls_correction_points,
)
from lapservo.features import point_interaction_matrices  # noqa: E402
from lapservo.geometry import grid_mesh, look_at, se3_exp, triangle_areas_2d  # noqa: E402

F_PX = 1500.0  # the thesis's focal length


def make_case(n_side: int, seed: int = 0):
    V, F = grid_mesh(n_side, 1.0)
    V[:, 2] = 0.5 * np.exp(-(V[:, 0] ** 2 + V[:, 1] ** 2) / 0.05)  # the thesis's bump
    T_ref = look_at([0.0, 0.0, 1.5], [0, 0, 0], up=[0, 1, 0])
    P0 = world_to_camera(T_ref, V)
    xy0 = P0[:, :2] / P0[:, 2:]
    if np.median(triangle_areas_2d(xy0, F)) < 0:
        F = np.ascontiguousarray(F[:, ::-1])
    a0 = triangle_areas_2d(xy0, F)
    rng = np.random.default_rng(seed)
    T = T_ref @ se3_exp(rng.normal(0, 0.01, 6))
    P = world_to_camera(T, V)
    return F, xy0, a0, P[:, :2] / P[:, 2:], P[:, 2]


def solve_mesh(F, xy0, a0, xy, Z):
    """Functional path: no state kept between frames."""
    a = triangle_areas_2d(xy, F)
    w = combine_weights(thesis_weights(a, a0, area_scale=F_PX**2), floor=1.0)
    return weighted_ls_correction_points(xy, Z, xy - xy0, F, w)


def solve_object(solver, xy0, a0, xy, Z):
    """A control loop's path: the mesh's solver (work arrays) is built once, reused per frame."""
    a = solver.areas(xy)
    w = combine_weights(thesis_weights(a, a0, area_scale=F_PX**2), floor=1.0)
    return solver.solve(xy, Z, xy - xy0, w)


def solve_naive(F, xy0, a0, xy, Z):
    a = triangle_areas_2d(xy, F)
    w = combine_weights(thesis_weights(a, a0, area_scale=F_PX**2), floor=1.0)
    L = point_interaction_matrices(xy, Z)[F].reshape(-1, 6, 6)
    W = (L * w[:, None, None]).reshape(-1, 6)
    E = ((xy - xy0)[F].reshape(-1, 6) * w[:, None]).reshape(-1)
    return -np.linalg.pinv(W) @ E


def timeit(fn, args, repeats):
    fn(*args)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), float(np.percentile(ts, 90))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench_controller.json"))
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--sizes", default="1k,20k,130k", help="comma list of 1k, 20k, 130k")
    args = ap.parse_args(argv)
    rows = []
    sizes = {"1k": 24, "20k": 101, "130k": 256}
    for label in args.sizes.split(","):
        n_side = sizes[label]
        F, xy0, a0, xy, Z = make_case(n_side)
        solver = MeshWeightedLS(F, len(xy))
        med, p90 = timeit(solve_object, (solver, xy0, a0, xy, Z), args.repeats)
        fmed, _ = timeit(solve_mesh, (F, xy0, a0, xy, Z), args.repeats)
        naive_med, _ = timeit(solve_naive, (F, xy0, a0, xy, Z), max(3, args.repeats // 5))
        # Same answer as the generic stacked solve (sanity, not timed).
        gen = weighted_ls_correction(
            point_interaction_matrices(xy, Z)[F].reshape(-1, 6, 6),
            (xy - xy0)[F].reshape(-1, 6),
            combine_weights(thesis_weights(triangle_areas_2d(xy, F), a0, F_PX**2), floor=1.0),
        )
        dc = solve_object(solver, xy0, a0, xy, Z).dc
        rows.append(
            {
                "label": label,
                "triangles": int(len(F)),
                "vertices": int(len(xy)),
                "median_ms": med * 1e3,
                "p90_ms": p90 * 1e3,
                "solves_per_s": 1.0 / med,
                "functional_median_ms": fmed * 1e3,
                "naive_pinv_median_ms": naive_med * 1e3,
                "speedup_vs_naive": naive_med / med,
                "max_abs_diff_vs_stacked": float(np.abs(dc - gen.dc).max()),
            }
        )
    hdr = f"{'mesh':>5} {'triangles':>9} {'vertices':>8} {'median ms':>9} {'p90 ms':>7} {'solves/s':>9} {'func ms':>8} {'naive ms':>9} {'speedup':>7}"
    print(hdr)
    for r in rows:
        print(
            f"{r['label']:>5} {r['triangles']:>9} {r['vertices']:>8} {r['median_ms']:>9.3f} "
            f"{r['p90_ms']:>7.3f} {r['solves_per_s']:>9.0f} {r['functional_median_ms']:>8.3f} "
            f"{r['naive_pinv_median_ms']:>9.2f} "
            f"{r['speedup_vs_naive']:>7.1f}"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps({"benchmark": "weighted_ls_solve", "one_core": True, "rows": rows}, indent=2)
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
