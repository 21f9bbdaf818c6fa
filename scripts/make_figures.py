"""Figures for the README and docs: the scope's view without and with servoing.

    MUJOCO_GL=egl python scripts/make_figures.py --out docs/img [--seconds 7] [--at 4.5]

Runs the embedded demo (breathing + retraction) with ``open_loop`` and with ``thesis``, grabs the
scope image at ``--at`` seconds with tracked (green: valid, red: invalid), reference (cyan) and
ground-truth (white) points and the controller's triangles, and plots the ROI view error over time.
Writes ``readme.png``. With ``--occlusion``: the scope at 3 and 4.5 s in scenes/occlusion.toml
and scenes/occlusion_two.toml (stacked, seed 0, KLT points green where valid, red where lost) and
the share of the ROI visible, with and without the instruments; writes ``occlusion_scenes.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from lapservo.cli import DEMO
from lapservo.config import config_from_dict, load_config
from lapservo.loop import run_closed_loop
from lapservo.resources import scene_path


def overlay(rec, faces: np.ndarray, scale: int = 2) -> np.ndarray:
    """Scope image (RGB) of a FrameRecord upscaled with the points and triangles drawn on it."""
    img = cv2.resize(rec.frame.rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
    img = np.ascontiguousarray(img)
    out = rec.control
    uv = rec.uv_tracked_px * scale
    if out.used.any():
        w = out.weights[out.used]
        top = max(float(np.percentile(w, 95)), 1e-9)
        for f, wi in zip(faces[out.used], w, strict=True):
            u = np.clip(wi / top, 0, 1)
            col = (int(255 * u), int(200 * u + 40), int(255 * (1 - u)))
            cv2.polylines(img, [np.round(uv[f]).astype(np.int32)], True, col, 1, cv2.LINE_AA)
    for p, q in zip(rec.uv_ref_px * scale, uv, strict=True):
        cv2.line(
            img,
            tuple(np.round(p).astype(int)),
            tuple(np.round(q).astype(int)),
            (0, 200, 255),
            1,
            cv2.LINE_AA,
        )
    for p in rec.uv_ref_px * scale:
        cv2.circle(img, tuple(np.round(p).astype(int)), 3, (0, 200, 255), 1, cv2.LINE_AA)
    for p, ok in zip(uv, rec.valid, strict=True):
        cv2.circle(
            img,
            tuple(np.round(p).astype(int)),
            3,
            (40, 220, 40) if ok else (230, 40, 40),
            -1,
            cv2.LINE_AA,
        )
    return img


def points(rec) -> np.ndarray:
    """Scope image (RGB) of a FrameRecord with its tracked points: green valid, red lost."""
    img = np.ascontiguousarray(rec.frame.rgb)
    for (u, v), ok in zip(rec.uv_tracked_px, rec.valid, strict=True):
        if np.isfinite(u) and np.isfinite(v):
            cv2.circle(img, (int(u), int(v)), 2, (0, 220, 0) if ok else (230, 0, 0), -1)
    return img


def occlusion_figure(out: Path, times=(3.0, 4.5), seconds: float = 6.5) -> Path:
    """The occlusion scenes at ``times`` and the visible ROI share over time (module doc)."""
    import matplotlib.pyplot as plt

    scenes = ("occlusion", "occlusion_two")
    shots, vis = {}, {}
    for scene in scenes + ("no instruments",):
        path = scene_path("occlusion" if scene == "no instruments" else scene)
        sets = [f"run.seconds={seconds}", "controller.name='stacked'", "run.seed=0"]
        if scene == "no instruments":
            sets.append("occluders=[]")
        cfg = load_config(path, sets)

        def grab(rec, scene=scene):  # a callable is an observer (loop.observers.Callback)
            for t in times:
                if (scene, t) not in shots and rec.t_s >= t:
                    shots[(scene, t)] = points(rec)

        res = run_closed_loop(cfg, None, observers=[grab])
        vis[scene] = (np.array(res.series["t_s"]), np.array(res.series["roi_visible_fraction"]))
    fig = plt.figure(figsize=(8.4, 7.2), constrained_layout=True)
    gs = fig.add_gridspec(3, 2, height_ratios=[2.2, 2.2, 1.4])
    for i, scene in enumerate(scenes):
        for j, t in enumerate(times):
            ax = fig.add_subplot(gs[i, j])
            ax.imshow(shots[(scene, t)])
            ax.set_title(f"{scene}: t = {t:.1f} s", fontsize=10)
            ax.axis("off")
    ax = fig.add_subplot(gs[2, :])
    for scene, (t, v) in vis.items():
        ax.plot(t, v, label=scene)
    ax.set(xlabel="t [s]", ylabel="ROI visible (share)", ylim=(0, 1))
    ax.legend(loc="lower left", fontsize=9)
    fig.suptitle("instruments over the region of interest (stacked, seed 0); green: KLT points "
                 "tracked, red: lost")
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "occlusion_scenes.png", dpi=72)
    return out / "occlusion_scenes.png"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    ap.add_argument("--seconds", type=float, default=7.0)
    ap.add_argument("--at", type=float, default=4.5, help="snapshot time (s)")
    ap.add_argument("--occlusion", action="store_true",
                    help="the occlusion scenes' figure (occlusion_scenes.png) instead")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if args.occlusion:
        print(f"wrote {occlusion_figure(args.out)}")
        return 0

    shots, series = {}, {}
    for name in ("open_loop", "thesis"):
        cfg = config_from_dict(DEMO, "<demo>", ".", [f"run.seconds={args.seconds}",
                                                      f"controller.name='{name}'"])

        class Grab:
            def on_start(self, loop, name=name):
                self.loop, self.name = loop, name

            def on_frame(self, loop, rec):
                if self.name not in shots and rec.t_s >= args.at:
                    shots[self.name] = overlay(rec, loop.episode.faces)

            def on_end(self, loop, error):
                pass

        res = run_closed_loop(cfg, None, observers=[Grab()])
        series[name] = (np.array(res.series["t_s"]), np.array(res.series["roi_view_error_px"]))
    fig = plt.figure(figsize=(12, 6.6), constrained_layout=True)
    gs = fig.add_gridspec(2, 2, height_ratios=[3, 1.4])
    for j, name in enumerate(("open_loop", "thesis")):
        ax = fig.add_subplot(gs[0, j])
        ax.imshow(shots[name])
        ax.set_title(f"{name}: scope view at t = {args.at:.1f} s (retractor pushing)")
        ax.axis("off")
    ax = fig.add_subplot(gs[1, :])
    for name, (t, e) in series.items():
        ax.plot(t, e, label=name)
    ax.axvspan(2.0, 7.0, color="0.9", zorder=-1, label="retraction")
    ax.set(xlabel="t [s]", ylabel="ROI view error [px]")
    ax.legend(loc="upper left")
    fig.suptitle(
        "breathing liver + 22 mm retraction; green/red: KLT-tracked vertices, "
        "cyan: reference view, triangles coloured by weight"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "readme.png", dpi=72)
    print(f"wrote {args.out / 'readme.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
