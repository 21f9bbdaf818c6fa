"""Offline accuracy of the surface estimators on the real closed-loop simulation.

    MUJOCO_GL=egl python scripts/eval_estimator.py --seconds 6 --seeds 0 1 2 \
        --out docs/data/estimator_eval.json --cache /tmp/est_cache

Runs the closed loop (``lapservo.loop.run_closed_loop``; scenes retraction and combined with
``randomize.enabled = true`` draws; trackers truth and KLT) with an observer that keeps each
frame's tracked pixels, validity, camera pose and depth image, and, for the ground truth only,
the simulated liver. The estimators then see only what a robot has (:class:`EstimatorInput`)
and the script reports the RMS 3-D error (mm) of every frame over all surface vertices, over
the ROI, and over the ROI vertices the tracker does not follow, averaged over the frames of a
run, for rest / rigid / deform / deform_depth: a table on stdout and JSON (``--out``).
The ground-truth surface point of a vertex is the vertex plus the flex radius along its normal
(the rendered surface, :func:`lapservo.tracking.oracle.surface_points`). ``--cache`` keeps the
simulated runs (npz) so the estimators can be evaluated again without simulating.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: small dense solves (docs/estimation.md)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from lapservo.camera import PinholeCamera  # noqa: E402
from lapservo.estimation import (  # noqa: E402
    EstimatorConfig,
    EstimatorInput,
    RestSurface,
    make_estimator,
)
from lapservo.schema import from_dict  # noqa: E402

ESTIMATORS = ("rest", "rigid", "deform", "deform_depth")

#: The [randomize] draws of each scene (its own character kept: the retraction's depth and onset,
#: the stiffness, the camera's start offset; the breathing's phase and amplitude where it breathes).
DRAWS = {
    "retraction": ["randomize.retraction_depth_m=[0.016, 0.024]",
                   "randomize.retraction_start_s=[0.5, 1.5]",
                   "randomize.liver_young_pa=[3500.0, 6000.0]",
                   "randomize.start_pan_deg=[-4.0, 4.0]", "randomize.start_tilt_deg=[-4.0, 4.0]"],
}
DRAWS["combined"] = DRAWS["retraction"] + ["randomize.breathing_phase=[0.0, 1.0]",
                                           "randomize.breathing_amplitude_m=[0.008, 0.012]",
                                           "randomize.force_scale=[0.5, 1.5]"]
DRAWS["thesis_liver"] = DRAWS["combined"]  # the combined scenario on the 12,226-vertex liver


class Collector:
    """Observer keeping what the estimators read (and the truth) of every frame."""

    def __init__(self) -> None:
        self.frames: list[dict] = []

    def on_start(self, loop) -> None:
        from lapservo.scene.liver import VertexNormals
        from lapservo.tracking.oracle import surface_points

        self.loop = loop
        self.faces = np.asarray(loop.scene.liver.faces)
        self.off = float(loop.scene.liver_surface_offset_m)
        self._normals = VertexNormals(self.faces, len(loop.V_rest))
        self._surface = surface_points
        self.rest = dict(V=np.array(loop.V_rest), faces=self.faces, roi=np.array(loop.roi_mask_all),
                         ids=np.array(loop.episode.vertex_ids), cam=np.array(
                             [loop.camera.width, loop.camera.height, loop.camera.fovy_deg]))

    def on_frame(self, loop, rec) -> None:
        V = np.asarray(rec.liver_vertices_world, float)
        truth = self._surface(V, self._normals(V), self.off)
        depth = rec.frame.depth_m if rec.frame is not None else None
        self.frames.append(dict(t=rec.t_s, T=np.array(rec.T_world_cam), uv=np.array(rec.uv_tracked_px),
                                valid=np.array(rec.valid, bool), truth=truth.astype(np.float32),
                                depth=None if depth is None else np.array(depth, np.float32)))

    def on_end(self, loop, error) -> None:
        pass

    def arrays(self) -> dict:
        f = self.frames
        out = {k: np.stack([x[k] for x in f]) for k in ("t", "T", "uv", "valid", "truth")}
        out["depth"] = np.stack([x["depth"] for x in f]) if f[0]["depth"] is not None else None
        return {**out, **self.rest}


def simulate(scene: str, tracker: str, seed: int, seconds: float, extra: list[str]) -> dict:
    """One closed-loop run's arrays (see :class:`Collector`)."""
    from lapservo.config import load_config
    from lapservo.loop import run_closed_loop

    sets = [f"run.seconds={seconds}", f"tracker.kind={tracker!r}", "randomize.enabled=true",
            "recording.enabled=false", *DRAWS.get(scene, []), *extra]
    cfg = load_config(Path("scenes") / f"{scene}.toml", sets)
    col = Collector()
    run_closed_loop(cfg, None, observers=(col,), seed=seed)
    return col.arrays()


def load_or_simulate(cache: Path | None, scene, tracker, seed, seconds, extra) -> dict:
    tag = f"{scene}_{tracker}_s{seed}_{seconds:g}s" + ("_" + "_".join(extra) if extra else "")
    tag = tag.replace("/", "_").replace("=", "-").replace('"', "").replace("'", "")
    path = cache / f"{tag}.npz" if cache else None
    if path is not None and path.exists():
        z = np.load(path, allow_pickle=False)
        return {k: (None if z[k].shape == () and k == "depth" else z[k]) for k in z.files}
    t0 = time.perf_counter()
    data = simulate(scene, tracker, seed, seconds, extra)
    print(f"  simulated {tag} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        d = dict(data)
        if d["depth"] is None:
            d["depth"] = np.array(0.0)
        np.savez(path, **d)
    return data


def evaluate(data: dict, name: str, section: EstimatorConfig) -> dict:
    """Per-run mean over frames of the RMS 3-D errors (mm) and the per-frame cost (ms)."""
    cam = PinholeCamera(int(data["cam"][0]), int(data["cam"][1]), float(data["cam"][2]))
    rest = RestSurface(data["V"], data["faces"], data["roi"])
    est = make_estimator(name, section)
    est.reset(rest, cam)
    ids, roi = data["ids"], data["roi"]
    untracked_roi = roi.copy()
    untracked_roi[ids] = False
    errs, cost = {"all": [], "roi": [], "roi_untracked": [], "roi_unfollowed": []}, []
    depth = data.get("depth")
    for k in range(len(data["t"])):
        inp = EstimatorInput(float(data["t"][k]), data["T"][k], cam, ids, data["uv"][k],
                             data["valid"][k], None if depth is None else depth[k])
        t0 = time.perf_counter()
        out = est.update(inp)
        cost.append(time.perf_counter() - t0)
        e2 = np.sum((out.V_world_m - data["truth"][k]) ** 2, axis=1)
        unfollowed = roi.copy()  # the ROI vertices without a valid track this frame
        unfollowed[ids[data["valid"][k]]] = False
        for key, mask in (("all", slice(None)), ("roi", roi), ("roi_untracked", untracked_roi),
                          ("roi_unfollowed", unfollowed)):
            errs[key].append(float(np.sqrt(np.mean(e2[mask]))) * 1e3 if np.any(mask) else np.nan)
    res = {f"{k}_mm": float(np.nanmean(v)) for k, v in errs.items()}
    res["roi_untracked_p95_frame_mm"] = float(np.nanpercentile(errs["roi_untracked"], 95))
    res["ms_per_frame_median"] = float(np.median(cost) * 1e3)
    res["n_roi"], res["n_roi_untracked"] = int(roi.sum()), int(untracked_roi.sum())
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["retraction", "combined"])
    ap.add_argument("--trackers", nargs="+", default=["truth", "klt"])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--estimators", nargs="+", default=list(ESTIMATORS))
    ap.add_argument("--set", dest="sets", action="append", default=[],
                    help="estimator keys, e.g. deform.n_modes=20 (the [estimator] section)")
    ap.add_argument("--sim-set", dest="sim_sets", action="append", default=[],
                    help="scene overrides for the simulation, e.g. tracker.pixel_noise_px=3")
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    section = _section(args.sets)
    rows = []
    for scene in args.scenes:
        for tracker in args.trackers:
            for seed in args.seeds:
                data = load_or_simulate(args.cache, scene, tracker, seed, args.seconds, args.sim_sets)
                for name in args.estimators:
                    r = evaluate(data, name, section)
                    rows.append(dict(scene=scene, tracker=tracker, seed=seed, estimator=name, **r))
                    print(f"{scene:11s} {tracker:5s} {seed:3d} {name:13s} all {r['all_mm']:6.2f}  "
                          f"roi {r['roi_mm']:6.2f}  roi untracked {r['roi_untracked_mm']:6.2f} mm  "
                          f"({r['ms_per_frame_median']:.2f} ms)", flush=True)
    summary = _summary(rows, args)
    print(_table(summary))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"args": {k: str(v) if isinstance(v, Path) else v
                                                 for k, v in vars(args).items()},
                                        "summary": summary, "runs": rows}, indent=1))
    return 0


def _section(sets: list[str]) -> EstimatorConfig:
    from lapservo.config import apply_overrides

    table = apply_overrides({}, sets)
    return from_dict(EstimatorConfig, table, src="--set", prefix="estimator")


def _summary(rows: list[dict], args) -> list[dict]:
    out = []
    keys = ("all_mm", "roi_mm", "roi_untracked_mm", "roi_unfollowed_mm", "ms_per_frame_median")
    for tracker in args.trackers:
        for name in args.estimators:
            sel = [r for r in rows if r["tracker"] == tracker and r["estimator"] == name]
            row = {"tracker": tracker, "estimator": name, "runs": len(sel)}
            for scene in args.scenes:
                s = [r for r in sel if r["scene"] == scene]
                row[f"{scene}_roi_untracked_mm"] = float(np.mean([r["roi_untracked_mm"] for r in s]))
            for k in keys:
                row[k] = float(np.mean([r[k] for r in sel]))
            out.append(row)
    return out


def _table(summary: list[dict]) -> str:
    scenes = [k[: -len("_roi_untracked_mm")] for k in summary[0] if k.endswith("_roi_untracked_mm")
              and k != "roi_untracked_mm"]
    head = ("| tracker | estimator | all (mm) | ROI (mm) | ROI untracked (mm) | "
            + " | ".join(f"{s} untracked" for s in scenes) + " | ms/frame |")
    lines = [head, "|" + "---|" * (6 + len(scenes))]
    for r in summary:
        lines.append(f"| {r['tracker']} | {r['estimator']} | {r['all_mm']:.2f} | {r['roi_mm']:.2f} | "
                     f"{r['roi_untracked_mm']:.2f} | "
                     + " | ".join(f"{r[s + '_roi_untracked_mm']:.2f}" for s in scenes)
                     + f" | {r['ms_per_frame_median']:.2f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
