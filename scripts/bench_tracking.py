"""Benchmark of the KLT vertex tracker against ground truth on the liver scenes (issue 4).

For each scene (breathing, retraction, combined) and resolution (320x240, 640x480) the free
laparoscope camera follows a reference path (a 10 mm-radius circle of the tip about the trocar,
one turn in the run) while the liver deforms; every frame (30 Hz) is rendered, tracked by
:class:`lapservo.tracking.KLTTracker` and compared with :class:`lapservo.tracking.OracleTracker`
(projection of the simulated surface points, depth-tested visibility).

Measured:
- pixel error over points reported valid (median, p95, max);
- fraction of truly visible vertices reported valid; fraction of valid points wrong by > 3 px;
- occlusion by the instrument (the retraction probe): vertex-frames hidden by it, the share
  flagged invalid, and the delay until a vertex is valid again once uncovered;
- time per ``update`` for 100, 300 and 1000 vertices at 320x240 on one OpenCV thread;
- time per ``update`` for 300 vertices at 320x240 against 640x480 in one run, frame by frame
  alternating between the sizes (medians of wall-clock and of the thread's CPU time, the
  ratio 640/320).

Prints a table, writes JSON (``--json``) and a Markdown table (``--md``).

    MUJOCO_GL=egl .venv/bin/python scripts/bench_tracking.py            # full: 20 s runs
    MUJOCO_GL=egl .venv/bin/python scripts/bench_tracking.py --quick    # 3 s, 320x240 only
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import cv2
import mujoco
import numpy as np

from lapservo.camera import R_world_mj_from_cv
from lapservo.config import SceneConfig, from_dict
from lapservo.scene import build_scene
from lapservo.scene.laparoscope import mat_to_quat_wxyz
from lapservo.tracking import KLTConfig, KLTTracker, OracleTracker, select_vertices
from lapservo.trajectory import RCMFrame, RCMPose, Trajectory

#: Scene variants (SceneConfig sections). Breathing: docs/method.md parameters defaults (10 mm, 0.2 Hz).
#: Retraction: the thesis's non-linear deformation, 22 mm on the superior medial region, by a
#: probe that also occludes the view while it pushes.
SCENES = {
    "breathing": {"breathing": {"enabled": True}},
    "retraction": {
        "retraction": {
            "enabled": True,
            "start_s": 2.0,
            "ramp_s": 2.0,
            "hold_s": 2.0,
            "release_s": 2.0,
        },
    },
    "combined": {
        "breathing": {"enabled": True},
        "retraction": {
            "enabled": True,
            "start_s": 2.0,
            "ramp_s": 2.0,
            "hold_s": 2.0,
            "release_s": 2.0,
        },
    },
}


class FreeCameraRun:
    """A scene with the mocap-held scope following a circle about the trocar."""

    def __init__(
        self,
        scene_name: str,
        width: int,
        height: int,
        liver_vertices: int,
        duration_s: float,
        radius_m: float = 0.01,
    ) -> None:
        cfg_d = {
            "name": scene_name,
            "arm": {"kind": "free"},
            "liver": {"target_vertices": liver_vertices},
            "render": {"width": width, "height": height},
        }
        cfg_d.update(SCENES[scene_name])
        self.scene = build_scene(from_dict(SceneConfig, cfg_d))
        sc = self.scene
        self.mocap = int(sc.model.body_mocapid[sc.model.body("scope").id])
        home = sc.home_pose
        frame = RCMFrame.from_home(home["T_world_cam"], np.eye(3), sc.trocar_world)
        self.traj = Trajectory(
            frame,
            "circle",
            max(duration_s, 1.0),
            RCMPose(0.0, 0.0, 0.0, home["insertion_depth_m"]),
            amplitude_m=radius_m,
        )
        self.renderer = sc.renderer(width, height)
        self.steps_per_frame = max(1, int(round((1.0 / 30.0) / sc.model.opt.timestep)))
        sc.reset()
        self._set_camera(0.0)
        mujoco.mj_forward(sc.model, sc.data)
        self.index = 0

    def _set_camera(self, t_s: float) -> None:
        T = self.traj.T_world_cam(t_s)
        self.scene.data.mocap_pos[self.mocap] = T[:3, 3]
        self.scene.data.mocap_quat[self.mocap] = mat_to_quat_wxyz(R_world_mj_from_cv(T[:3, :3]))

    def render(self):
        return self.renderer.render(self.scene.data, self.index)

    def advance(self):
        """Simulate 1/30 s and render the next frame."""
        sc = self.scene
        for _ in range(self.steps_per_frame):
            self._set_camera(sc.time_s)
            sc.step()
        self.index += 1
        return self.render()


def run_accuracy(
    scene_name: str,
    width: int,
    height: int,
    count: int,
    duration_s: float,
    liver_vertices: int,
    cfg: KLTConfig,
) -> dict:
    run = FreeCameraRun(scene_name, width, height, liver_vertices, duration_s)
    sc = run.scene
    f0 = run.render()
    ids, uv0 = select_vertices(
        sc.liver_surface_vertices_world(), sc.liver.faces, f0, count, sc.liver_surface_offset_m
    )
    klt = KLTTracker(cfg)
    klt.register(f0, ids, uv0, sc.liver.faces)
    oracle = OracleTracker(sc.liver_surface_vertices_world, sc.liver_surface_offset_m)
    oracle.register(f0, ids, uv0, sc.liver.faces)
    # Same projection without the depth test: "hidden" = in view and facing, but occluded.
    no_depth = OracleTracker(
        sc.liver_surface_vertices_world, sc.liver_surface_offset_m, use_depth=False
    )
    no_depth.register(f0, ids, uv0, sc.liver.faces)

    n_frames = int(round(duration_s * 30.0))
    errs, n_vis, n_vis_valid, n_valid, ms = [], 0, 0, 0, []
    hidden_frames = hidden_flagged = 0
    hidden_prev = np.zeros(len(ids), bool)
    uncovered_at = np.full(len(ids), -1)
    recover_delays: list[int] = []
    never_recovered = 0
    per_frame = []
    for k in range(1, n_frames + 1):
        f = run.advance()
        t0 = time.perf_counter()
        res = klt.update(f)
        ms.append(1e3 * (time.perf_counter() - t0))
        gt = oracle.update(f)
        gt_nd = no_depth.update(f)
        e = np.linalg.norm(res.uv_px - gt.uv_px, axis=1)
        e = np.where(np.isfinite(e), e, np.inf)
        errs.append(e[res.valid])
        n_valid += int(res.valid.sum())
        n_vis += int(gt.valid.sum())
        n_vis_valid += int((gt.valid & res.valid).sum())
        hidden = gt_nd.valid & ~gt.valid
        hidden_frames += int(hidden.sum())
        hidden_flagged += int((hidden & ~res.valid).sum())
        # Recovery: frames from the end of a hidden spell to the first valid report.
        ended = hidden_prev & ~hidden
        uncovered_at[ended] = k
        back = (uncovered_at >= 0) & res.valid
        recover_delays += (k - uncovered_at[back]).tolist()
        uncovered_at[back] = -1
        hidden_prev = hidden
        ev = e[res.valid]
        per_frame.append(
            {
                "t_s": round(f.t_s, 4),
                "median_px": float(np.median(ev)) if ev.size else None,
                "max_px": float(ev.max()) if ev.size else None,
                "valid_of_visible": float((gt.valid & res.valid).sum() / max(gt.valid.sum(), 1)),
                "hidden": int(hidden.sum()),
                "hidden_valid": int((hidden & res.valid).sum()),
            }
        )
    never_recovered = int(((uncovered_at >= 0) & gt.valid).sum())
    e_all = np.concatenate(errs) if errs else np.zeros(0)
    return {
        "scene": scene_name,
        "width": width,
        "height": height,
        "frames": n_frames,
        "tracked": int(len(ids)),
        "liver_vertices": sc.liver.n_vertices,
        "median_px": float(np.median(e_all)),
        "p95_px": float(np.percentile(e_all, 95)),
        "max_px": float(e_all.max()),
        "valid_of_visible": n_vis_valid / max(n_vis, 1),
        "wrong_gt3px_of_valid": float((e_all > 3.0).sum() / max(n_valid, 1)),
        "hidden_vertex_frames": hidden_frames,
        "hidden_flagged_fraction": hidden_flagged / hidden_frames if hidden_frames else None,
        "recovery_frames_median": float(np.median(recover_delays)) if recover_delays else None,
        "recovery_frames_max": int(max(recover_delays)) if recover_delays else None,
        "recoveries": len(recover_delays),
        "not_recovered_at_end": never_recovered,
        "update_ms_median": float(np.median(ms)),
        "per_frame": per_frame,
    }


def run_timing(
    counts: list[int],
    n_frames: int,
    liver_vertices: int,
    cfg: KLTConfig,
    passes: int = 3,
    path_s: float = 20.0,
) -> list:
    """ms per update at 320x240, one OpenCV thread, on pre-rendered breathing frames.

    The camera is on the accuracy runs' path (one circle in ``path_s``); the first
    ``n_frames`` frames are tracked ``passes`` times from registration. Reported: the median
    and p90 over all frames of all passes, the best pass's median (this machine's timings
    drift by tens of per cent over minutes), and the mean number of valid vertices.
    """
    run = FreeCameraRun("breathing", 320, 240, liver_vertices, max(path_s, n_frames / 30.0))
    sc = run.scene
    f0 = run.render()
    V0 = sc.liver_surface_vertices_world()
    frames = [run.advance() for _ in range(n_frames)]
    out = []
    for count in counts:
        ids, uv0 = select_vertices(
            V0,
            sc.liver.faces,
            f0,
            count,
            sc.liver_surface_offset_m,
            silhouette_margin_px=4,
            min_texture_quantile=0.0,
        )
        per_pass, n_valid = [], []
        for _ in range(passes):
            tr = KLTTracker(cfg)
            tr.register(f0, ids, uv0, sc.liver.faces)
            ms = []
            for f in frames:
                t0 = time.perf_counter()
                res = tr.update(f)
                ms.append(1e3 * (time.perf_counter() - t0))
                n_valid.append(int(res.valid.sum()))
            per_pass.append(np.asarray(ms[3:]))
        ms = np.concatenate(per_pass)
        out.append(
            {
                "requested": count,
                "tracked": int(len(ids)),
                "valid_mean": float(np.mean(n_valid)),
                "passes": passes,
                "ms_median": float(np.median(ms)),
                "ms_p90": float(np.percentile(ms, 90)),
                "ms_best_pass_median": float(min(np.median(m) for m in per_pass)),
                "ms_min": float(ms.min()),
            }
        )
    return out


def run_size_timing(
    sizes: list[str],
    count: int,
    n_frames: int,
    liver_vertices: int,
    cfg: KLTConfig,
    passes: int = 5,
    path_s: float = 20.0,
) -> dict:
    """ms per update for ``count`` vertices at each of ``sizes`` ("WxH"), in one run.

    Breathing frames on the accuracy runs' camera path are pre-rendered at every size; each
    pass registers one tracker per size and then updates them frame by frame, alternating
    the order, so that the machine's drift and load hit every size alike. Reported per size:
    the median and p90 wall-clock time and the median CPU time of the calling thread
    (``time.thread_time``: less sensitive to other processes on a shared machine) over all
    frames of all passes (the first 3 of each pass left out), and the mean number of valid
    vertices; and the ratios of the medians to the first size's.
    """
    runs = {}
    for size in sizes:
        w, h = (int(v) for v in size.lower().split("x"))
        run = FreeCameraRun("breathing", w, h, liver_vertices, max(path_s, n_frames / 30.0))
        sc = run.scene
        f0 = run.render()
        ids, uv0 = select_vertices(
            sc.liver_surface_vertices_world(), sc.liver.faces, f0, count, sc.liver_surface_offset_m
        )
        frames = [run.advance() for _ in range(n_frames)]
        runs[size] = (f0, ids, uv0, sc.liver.faces, frames)
    wall = {s: [] for s in sizes}
    cpu = {s: [] for s in sizes}
    n_valid = {s: [] for s in sizes}
    load_before = os.getloadavg()
    for _ in range(passes):
        trackers = {}
        for size, (f0, ids, uv0, faces, _) in runs.items():
            trackers[size] = KLTTracker(cfg)
            trackers[size].register(f0, ids, uv0, faces)
        for k in range(n_frames):
            for size in sizes if k % 2 == 0 else sizes[::-1]:
                frame = runs[size][4][k]
                c0 = time.thread_time()
                t0 = time.perf_counter()
                res = trackers[size].update(frame)
                dt = time.perf_counter() - t0
                dc = time.thread_time() - c0
                if k >= 3:
                    wall[size].append(1e3 * dt)
                    cpu[size].append(1e3 * dc)
                    n_valid[size].append(int(res.valid.sum()))
    out = {
        "vertices": count,
        "frames": n_frames,
        "passes": passes,
        "load_average_1min": [load_before[0], os.getloadavg()[0]],
        "sizes": [],
    }
    for size in sizes:
        out["sizes"].append(
            {
                "size": size,
                "tracked": int(len(runs[size][1])),
                "valid_mean": float(np.mean(n_valid[size])),
                "ms_median": float(np.median(wall[size])),
                "ms_p90": float(np.percentile(wall[size], 90)),
                "cpu_ms_median": float(np.median(cpu[size])),
            }
        )
    base = out["sizes"][0]
    for r in out["sizes"]:
        r["ratio"] = r["ms_median"] / base["ms_median"]
        r["cpu_ratio"] = r["cpu_ms_median"] / base["cpu_ms_median"]
    return out


def _pct(x):
    return "-" if x is None else f"{100 * x:.1f}%"


def _fmt(x, nd=3):
    return "-" if x is None else (f"{x:.{nd}f}" if isinstance(x, float) else str(x))


def markdown(results: list, timing: list, meta: dict, size_timing: dict | None = None) -> str:
    lines = [
        "# Tracking benchmark (scripts/bench_tracking.py)",
        "",
        f"{meta['date']} on {meta['machine']}; OpenCV {meta['opencv']}, one OpenCV thread; "
        f"{meta['duration_s']:.0f} s per run at 30 Hz; camera on a 10 mm circle about the "
        "trocar; errors against the projection of the simulated rendered-surface points."
        + (
            f" Accuracy runs from {meta['accuracy_date']}; the timing table rerun then."
            if meta.get("accuracy_date")
            else ""
        ),
        "",
        "| scene | size | tracked | median px | p95 px | max px | valid of visible | "
        "valid >3 px | hidden v-frames | hidden flagged | recovery frames (med/max) | ms/frame |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['scene']} | {r['width']}x{r['height']} | {r['tracked']} | "
            f"{_fmt(r['median_px'])} | {_fmt(r['p95_px'])} | {_fmt(r['max_px'], 2)} | "
            f"{100 * r['valid_of_visible']:.1f}% | {100 * r['wrong_gt3px_of_valid']:.2f}% | "
            f"{r['hidden_vertex_frames']} | "
            f"{_pct(r['hidden_flagged_fraction'])} | "
            f"{_fmt(r['recovery_frames_median'], 0)}/{_fmt(r['recovery_frames_max'])} | "
            f"{r['update_ms_median']:.2f} |"
        )
    if timing:
        lines += [
            "",
            "| vertices tracked | valid (mean) | ms/frame median | p90 | best pass median |",
            "|---|---|---|---|---|",
        ]
        for t in timing:
            lines.append(
                f"| {t['tracked']} | {t['valid_mean']:.0f} | {t['ms_median']:.2f} | "
                f"{t['ms_p90']:.2f} | {t['ms_best_pass_median']:.2f} |"
            )
    if size_timing:
        st = size_timing
        la = st["load_average_1min"]
        lines += [
            "",
            f"{st['vertices']} vertices, {st['frames']} breathing frames x {st['passes']} "
            "passes, the sizes alternating frame by frame (one run; load average "
            f"{la[0]:.1f} -> {la[1]:.1f} on {os.cpu_count()} cores):",
            "",
            "| size | tracked | valid (mean) | ms/frame median | p90 | CPU ms median | "
            "ratio (wall) | ratio (CPU) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in st["sizes"]:
            lines.append(
                f"| {r['size']} | {r['tracked']} | {r['valid_mean']:.0f} | "
                f"{r['ms_median']:.2f} | {r['ms_p90']:.2f} | {r['cpu_ms_median']:.2f} | "
                f"{r['ratio']:.3f} | {r['cpu_ratio']:.3f} |"
            )
    lines += [
        "",
        "Goals (320x240): median < 0.5 px, p95 < 2 px, >= 95% of visible valid, "
        "< 1% of valid wrong by > 3 px, < 5 ms/frame for 300 vertices on one core. "
        "(640x480): >= 97% of visible valid, median < 0.1 px, at most 1.3x the 320x240 "
        "time per frame for 300 vertices.",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 s runs, 320x240, no 640x480")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds per run (>= 20 full)")
    ap.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    ap.add_argument("--sizes", nargs="+", default=["320x240", "640x480"])
    ap.add_argument("--count", type=int, default=300, help="tracked vertices in accuracy runs")
    ap.add_argument(
        "--liver-vertices",
        type=int,
        default=20000,
        help="surface vertices of the generated liver in the accuracy runs",
    )
    ap.add_argument(
        "--timing-liver-vertices",
        type=int,
        default=30000,
        help="liver of the timing runs (30000: 1000 vertices qualify for tracking)",
    )
    ap.add_argument("--timing-counts", nargs="*", type=int, default=[100, 300, 1000])
    ap.add_argument("--timing-frames", type=int, default=90)
    ap.add_argument(
        "--size-timing",
        nargs="*",
        default=["320x240", "640x480"],
        help="sizes of the same-run time comparison (300 vertices; ratios to the first); "
        "none: skip it",
    )
    ap.add_argument("--size-timing-passes", type=int, default=5)
    ap.add_argument(
        "--timing-only",
        action="store_true",
        help="only the ms/frame tables (the accuracy results already in --json are kept)",
    )
    ap.add_argument("--json", default="docs/bench_tracking.json")
    ap.add_argument("--md", default="docs/bench_tracking.md")
    args = ap.parse_args(argv)
    if args.quick:
        args.duration, args.sizes, args.timing_frames = 3.0, ["320x240"], 30
        args.size_timing_passes = 2
    cv2.setNumThreads(1)
    cfg = KLTConfig()
    results = []
    previous_meta = None
    if args.timing_only and args.json and Path(args.json).exists():
        old = json.loads(Path(args.json).read_text())
        results, previous_meta = old.get("accuracy", []), old.get("meta")
    for size in [] if args.timing_only else args.sizes:
        w, h = (int(v) for v in size.lower().split("x"))
        for name in args.scenes:
            t0 = time.time()
            r = run_accuracy(name, w, h, args.count, args.duration, args.liver_vertices, cfg)
            r["wall_s"] = time.time() - t0
            results.append(r)
            print(
                f"{name:10s} {w}x{h}: median {r['median_px']:.3f} px, p95 {r['p95_px']:.3f}, "
                f"max {r['max_px']:.2f}, valid {100 * r['valid_of_visible']:.1f}%, "
                f">3px {100 * r['wrong_gt3px_of_valid']:.2f}%, hidden {r['hidden_vertex_frames']}"
                f" (flagged {_fmt(r['hidden_flagged_fraction'])}), "
                f"{r['update_ms_median']:.2f} ms  [{r['wall_s']:.0f} s]",
                flush=True,
            )
    timing = run_timing(args.timing_counts, args.timing_frames, args.timing_liver_vertices, cfg)
    for t in timing:
        print(
            f"timing {t['tracked']:5d} vertices ({t['valid_mean']:.0f} valid): "
            f"{t['ms_median']:.2f} ms median, "
            f"{t['ms_p90']:.2f} p90",
            flush=True,
        )
    size_timing = None
    if args.size_timing:
        size_timing = run_size_timing(
            args.size_timing,
            300,
            args.timing_frames,
            args.liver_vertices,
            cfg,
            passes=args.size_timing_passes,
        )
        for r in size_timing["sizes"]:
            print(
                f"size timing {r['size']:>8s}: {r['ms_median']:.2f} ms median "
                f"({r['cpu_ms_median']:.2f} CPU), ratio {r['ratio']:.3f} "
                f"(CPU {r['cpu_ratio']:.3f})",
                flush=True,
            )
    meta = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.machine()} {platform.processor() or ''} "
        f"({os.cpu_count()} cores)".strip(),
        "opencv": cv2.__version__,
        "duration_s": args.duration,
        "config": KLTConfig().__dict__,
        "timing_liver_vertices": args.timing_liver_vertices,
    }
    if previous_meta is not None:
        meta["accuracy_date"] = previous_meta.get("accuracy_date", previous_meta.get("date"))
    md = markdown(results, timing, meta, size_timing)
    print(md)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(
            json.dumps(
                {
                    "meta": meta,
                    "accuracy": results,
                    "timing": timing,
                    "size_timing": size_timing,
                },
                indent=1,
            )
        )
    if args.md:
        Path(args.md).parent.mkdir(parents=True, exist_ok=True)
        Path(args.md).write_text(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
