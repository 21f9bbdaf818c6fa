"""Scene benchmark: physics steps/s and real-time factor, render time per frame.

Physics: the breathing + retraction scene with the Jaco arm (held at home) for the default
(600-vertex) and the thesis-scale (12,226-vertex) liver; render: RGB, depth and segmentation
passes at 320x240 and 640x480 from the scope camera.

    MUJOCO_GL=egl .venv/bin/python scripts/bench_scene.py [--out docs/bench_scene.json]
    MUJOCO_GL=egl .venv/bin/python scripts/bench_scene.py --renders docs/img   # example images

Prints a markdown table and writes JSON (machine, versions, numbers). ``--renders`` instead
writes the example images of docs/scene.md (home view, breathing extremes, retraction, an
outside overview) and measures what they show.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from lapservo.config import BreathingSection, LiverSection, RetractionSection, SceneConfig  # noqa: E402
from lapservo.scene import build_scene  # noqa: E402


def bench_physics(n_vertices: int, sim_s: float, retraction: bool) -> dict:
    """Breathing (+ the probe in contact for the middle of the run when ``retraction``)."""
    cfg = SceneConfig(
        name=f"bench_{n_vertices}",
        liver=LiverSection(target_vertices=n_vertices),
        breathing=BreathingSection(enabled=True),
        retraction=RetractionSection(enabled=retraction, start_s=0.05, ramp_s=0.3,
                                     hold_s=max(sim_s - 0.8, 0.1), release_s=0.3),
    )
    t0 = time.perf_counter()
    sc = build_scene(cfg)
    build_s = time.perf_counter() - t0
    n = int(round(sim_s / sc.model.opt.timestep))
    for _ in range(50):  # warm-up
        sc.step(sc.home_q)
    t0 = time.perf_counter()
    for _ in range(n):
        sc.step(sc.home_q)
    wall = time.perf_counter() - t0
    ok = bool(np.isfinite(sc.data.qpos).all())
    return {
        "liver_vertices": n_vertices,
        "drivers": "breathing + probe contact" if retraction else "breathing",
        "nv": int(sc.model.nv),
        "build_s": build_s,
        "steps": n,
        "step_ms": 1e3 * wall / n,
        "steps_per_s": n / wall,
        "real_time_factor": n * sc.model.opt.timestep / wall,
        "finite": ok,
    }


def bench_render(sc, width: int, height: int, n: int) -> dict:
    out = {"width": width, "height": height}
    for mode in ("rgb", "depth", "seg"):
        r = mujoco.Renderer(sc.model, height, width)
        if mode == "depth":
            r.enable_depth_rendering()
        elif mode == "seg":
            r.enable_segmentation_rendering()
        cam = sc.camera_name
        for _ in range(5):
            r.update_scene(sc.data, camera=cam)
            r.render()
        t0 = time.perf_counter()
        for _ in range(n):
            r.update_scene(sc.data, camera=cam)
            r.render()
        out[f"{mode}_ms"] = 1e3 * (time.perf_counter() - t0) / n
        r.close()
    with sc.renderer(width, height) as rr:
        for _ in range(3):
            rr.render(sc.data)
        t0 = time.perf_counter()
        for _ in range(n):
            rr.render(sc.data)
        out["frame_all_ms"] = 1e3 * (time.perf_counter() - t0) / n
    return out


def save_renders(out_dir: Path) -> None:
    """Example images at 640x480 (4x MSAA): scope views and an outside overview."""
    import cv2

    from lapservo.scene.deform import Probe

    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = SceneConfig(
        name="renders",
        liver=LiverSection(target_vertices=3000),
        render=dataclasses.replace(SceneConfig().render, width=640, height=480, msaa_samples=4),
        breathing=BreathingSection(enabled=True),
        retraction=RetractionSection(enabled=True, start_s=5.0, ramp_s=1.0, hold_s=1.0,
                                     release_s=1.0),
    )
    sc = build_scene(cfg)
    probe = next(d for d in sc.drivers if isinstance(d, Probe))
    rest = sc.liver_surface_vertices_liver()
    shots = {0.0: "scene_home.png", 2.5: "scene_breathing_inhale.png",
             5.0: "scene_breathing_exhale.png", 6.5: "scene_retraction.png"}
    r = sc.renderer()
    ov = mujoco.Renderer(sc.model, 480, 640)
    opt = mujoco.MjvOption()
    opt.geomgroup[1] = 0  # hide the abdominal wall in the overview
    cam = mujoco.MjvCamera()
    cam.lookat[:] = sc.trocar_world + np.array([-0.15, 0.0, -0.12])
    cam.distance, cam.azimuth, cam.elevation = 1.3, 135.0, -25.0
    for t_s, name in sorted(shots.items()):
        while sc.time_s < t_s - 1e-9:
            sc.step(sc.home_q)
        f = r.render(sc.data)
        cv2.imwrite(str(out_dir / name), cv2.cvtColor(f.rgb, cv2.COLOR_RGB2BGR))
        c = sc.liver_surface_vertices_liver().mean(axis=0) - sc.liver_local.vertices.mean(axis=0)
        push = (sc.liver_surface_vertices_base()[probe.target_vertex] -
                rest[probe.target_vertex]) @ probe.dir_liver
        print(f"t = {t_s:4.1f} s  {name:28s} liver centroid shift (rest liver frame) "
              f"{np.round(c * 1e3, 1)} mm, push at the target (base frame) {push * 1e3:.1f} mm")
        if name == "scene_retraction.png":
            ov.update_scene(sc.data, camera=cam, scene_option=opt)
            cv2.imwrite(str(out_dir / "scene_overview.png"),
                        cv2.cvtColor(ov.render(), cv2.COLOR_RGB2BGR))
    r.close()
    ov.close()
    print(f"wrote {sorted(shots.values()) + ['scene_overview.png']} to {out_dir}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/bench_scene.json"))
    ap.add_argument("--sim-s", type=float, default=3.0, help="simulated seconds per physics run")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--renders", type=Path, help="write the example images here and exit")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    if args.renders is not None:
        save_renders(args.renders)
        return

    phys = [bench_physics(n, args.sim_s, ret) for n in (600, 3000, 12226) for ret in (False, True)]
    sc = build_scene(dataclasses.replace(SceneConfig(), liver=LiverSection(target_vertices=600)))
    rend = [bench_render(sc, w, h, args.frames) for w, h in ((320, 240), (640, 480))]
    info = {
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "mujoco_gl": os.environ.get("MUJOCO_GL"),
        "timestep_s": float(sc.model.opt.timestep),
        "load_average_at_start": load0,
    }
    print(f"# scene benchmark ({info['cpus']} CPUs, load {info['load_average_at_start']:.1f}, "
          f"MuJoCo {info['mujoco']}, MUJOCO_GL={info['mujoco_gl']}, "
          f"dt = {info['timestep_s'] * 1e3:.1f} ms)\n")
    print("| liver vertices | drivers | dofs | build (s) | step (ms) | steps/s | real-time factor |")
    print("|---:|---|---:|---:|---:|---:|---:|")
    for p in phys:
        print(f"| {p['liver_vertices']} | {p['drivers']} | {p['nv']} | {p['build_s']:.2f} | "
              f"{p['step_ms']:.3f} | {p['steps_per_s']:.0f} | {p['real_time_factor']:.2f} |")
    print("\n| resolution | RGB (ms) | depth (ms) | segmentation (ms) | Frame, all three (ms) |")
    print("|---|---:|---:|---:|---:|")
    for r in rend:
        print(f"| {r['width']}x{r['height']} | {r['rgb_ms']:.2f} | {r['depth_ms']:.2f} | "
              f"{r['seg_ms']:.2f} | {r['frame_all_ms']:.2f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"info": info, "physics": phys, "render": rend}, indent=2))
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
