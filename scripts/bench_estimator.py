"""Per-frame cost of the surface estimators (one core): a table and JSON.

    python scripts/bench_estimator.py --vertices 1500 12226 --repeats 200 \
        --out docs/data/estimator_bench.json

The rest surface is the project's generated liver at each size (12,226: the thesis-scale liver of
scenes/thesis_liver.toml), seen by a 320x240 camera 120 mm from the region of interest, pushed
by 15 mm there; ~100 visible vertices are tracked and a z-depth image is rendered from the
deformed surface. Each estimator is reset once (its ``reset`` cost reported apart: the basis is
built there), then ``update`` is timed on a sequence of frames whose tracks move (a breathing-
like translation, so every frame iterates). The repeats run in interleaved blocks (every
estimator's block in turn, so a slow spell of the machine falls on all of them). Reported: the
median and p90 over the repeats and the range of the block medians, as the thread's CPU time
(the cost on one core, robust to other processes sharing the machine), and the wall time's
median. BLAS is pinned to one thread (set before numpy loads).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from lapservo.camera import PinholeCamera  # noqa: E402
from lapservo.errors import LapservoError  # noqa: E402
from lapservo.estimation import EstimatorInput, RestSurface, make_estimator  # noqa: E402
from lapservo.estimation.base import NormalOperator, project_all, visibility  # noqa: E402
from lapservo.geometry import look_at  # noqa: E402

CAMERA = PinholeCamera(320, 240, 45.0)


def bench_case(n_vertices: int, n_tracked: int = 100):
    """(rest, T_world_cam, deformed V, tracked ids, a depth image) of the generated liver."""
    from lapservo.scene.liver import generate_liver_mesh

    mesh = generate_liver_mesh(n_vertices, seed=0)
    roi = np.zeros(mesh.n_vertices, bool)
    roi[mesh.regions["superior_medial"]] = True
    rest = RestSurface(mesh.vertices, mesh.faces, roi)
    N = mesh.vertex_normals()
    p0, n0 = mesh.vertices[roi].mean(0), N[roi].mean(0) / np.linalg.norm(N[roi].mean(0))
    T = look_at(p0 + 0.12 * n0, p0, up=(0.0, 1.0, 0.0))
    w = np.exp(-np.sum((mesh.vertices - p0) ** 2, 1) / (2 * 0.03**2))
    V = mesh.vertices - 0.015 * w[:, None] * n0
    uv, P = project_all(V, T, CAMERA)
    vis = visibility(uv, P, NormalOperator(mesh.faces, len(V))(V), T, CAMERA, 4.0)
    cand = np.flatnonzero(vis & CAMERA.in_image(np.where(vis[:, None], uv, -1), 12.0))
    ids = np.sort(np.random.default_rng(0).choice(cand, min(n_tracked, cand.size), replace=False))
    depth = np.zeros((CAMERA.height, CAMERA.width))
    ij = np.rint(uv[vis]).astype(int)
    depth[np.clip(ij[:, 1], 0, 239), np.clip(ij[:, 0], 0, 319)] = P[vis, 2]  # sparse splat
    return rest, T, V, ids, depth


def _frame(case, k: int) -> EstimatorInput:
    """Frame k of the bench sequence: the pushed surface translated by a breathing-like 4 mm."""
    rest, T, V, ids, depth = case
    Vk = V + np.array([0.0, 0.004 * np.sin(2 * np.pi * 0.25 * k / 30), 0.0])
    uv, _ = project_all(Vk[ids], T, CAMERA)
    return EstimatorInput(k / 30, T, CAMERA, ids, uv, np.ones(len(ids), bool), depth)


def time_estimators(names: list[str], case, repeats: int, blocks: int) -> list[dict]:
    """Each estimator reset once, then ``repeats`` timed frames in ``blocks`` interleaved
    blocks (estimator a's block, b's, ..., then a's next): slow spells of a shared machine fall
    on every estimator alike, and the spread of the block medians shows them."""
    rest = case[0]
    ests, reset_s = {}, {}
    for name in names:
        est = make_estimator(name)
        t0 = time.perf_counter()
        est.reset(rest, CAMERA)
        reset_s[name] = time.perf_counter() - t0
        for k in range(5):  # the first frames converge from rest
            est.update(_frame(case, k))
        ests[name] = est
    per_block = max(1, repeats // blocks)
    wall = {n: [] for n in names}
    cpu = {n: [] for n in names}
    for b in range(blocks):
        for name in names:
            w, c = [], []
            for k in range(5 + b * per_block, 5 + (b + 1) * per_block):
                inp = _frame(case, k)
                t0, c0 = time.perf_counter(), time.thread_time()
                ests[name].update(inp)
                w.append(time.perf_counter() - t0)
                c.append(time.thread_time() - c0)
            wall[name].append(w)
            cpu[name].append(c)
    rows = []
    for name in names:
        t = np.asarray(wall[name]) * 1e3
        c = np.asarray(cpu[name]) * 1e3
        blk = np.median(c, axis=1)
        rows.append({"estimator": name, "vertices": len(case[2]), "tracked": len(case[3]),
                     "reset_s": reset_s[name], "ms_median": float(np.median(t)),
                     "ms_p90": float(np.percentile(t, 90)), "cpu_ms_median": float(np.median(c)),
                     "cpu_ms_p90": float(np.percentile(c, 90)),
                     "cpu_ms_block_medians": [float(v) for v in blk],
                     "repeats": int(c.size), "blocks": blocks})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vertices", nargs="+", type=int, default=[1500, 12226])
    ap.add_argument("--estimators", nargs="+", default=["rest", "rigid", "deform", "deform_depth"])
    ap.add_argument("--repeats", type=int, default=200, help="timed frames per estimator")
    ap.add_argument("--blocks", type=int, default=5,
                    help="interleaved blocks the repeats are split into (default 5)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.blocks < 1 or args.repeats < args.blocks:
        ap.error(f"--blocks must be >= 1 and --repeats >= --blocks, got --blocks {args.blocks} "
                 f"and --repeats {args.repeats}")
    rows = []
    for n in args.vertices:
        try:
            case = bench_case(n)
            timed = time_estimators(args.estimators, case, args.repeats, args.blocks)
        except (ValueError, LapservoError) as e:  # a bad size or estimator name: one line
            print(f"bench_estimator: {e}", file=sys.stderr)
            return 2
        for r in timed:
            rows.append(r)
            b = r["cpu_ms_block_medians"]
            print(f"{n:6d} {r['estimator']:13s} {r['ms_median']:7.2f} ms wall (p90 "
                  f"{r['ms_p90']:.2f}), {r['cpu_ms_median']:.2f} ms CPU (blocks {min(b):.2f}-"
                  f"{max(b):.2f}), reset {r['reset_s']:.2f} s", flush=True)
    print("\n| vertices | estimator | tracked | CPU ms/frame median | block medians | p90 | "
          "wall ms median | reset (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        b = r["cpu_ms_block_medians"]
        print(f"| {r['vertices']} | {r['estimator']} | {r['tracked']} | {r['cpu_ms_median']:.2f} | "
              f"{min(b):.2f}-{max(b):.2f} | {r['cpu_ms_p90']:.2f} | {r['ms_median']:.2f} | "
              f"{r['reset_s']:.2f} |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        meta = {"machine": platform.processor() or platform.machine(), "python":
                platform.python_version(), "cpu_count": os.cpu_count(),
                "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS")}
        args.out.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
