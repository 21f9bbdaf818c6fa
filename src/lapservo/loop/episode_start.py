"""The start of an episode after its initializers: the tracked vertices and the run's info."""

from __future__ import annotations

from typing import Any

import numpy as np

from lapservo.camera import world_to_camera
from lapservo.errors import PlanError
from lapservo.loop.subset import select_tracked, subset_triangles
from lapservo.plugins import plugin_name
from lapservo.tracking.noise import NoisyTracker


def liver_starts_off_rest(drivers: list) -> bool:
    """True when a driver starts the liver off its rest pose (a breathing phase at t = 0)."""
    from lapservo.scene.deform import Breathing  # MuJoCo: the scene's layer

    return any(isinstance(d, Breathing) and d.starts_off_rest for d in drivers)


def choose_vertices(scene: Any, cfg: Any, truth: Any, camera: Any, frame0: Any,
                    moved: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ids (N,), uv0 (N, 2) px, triangles (T, 3) over the N) of the vertices tracked this
    episode, chosen in frame 0 (``moved``: the liver does not start at rest); PlanError when
    fewer than 6 are trackable."""
    V_sel, V_surf = scene.liver.vertices, truth.V_rest
    if moved:  # the liver base starts off its rest pose (breathing phase)
        V_sel = scene.liver_surface_vertices_world()
        V_surf = truth.surface_now(V_sel)[0]
    tc = cfg.tracker
    ids = select_tracked(V_sel, scene.liver.faces, frame0, scene.region(cfg.plan.roi_region),
                         tc.n_vertices, tc.roi_fraction, scene.liver_surface_offset_m)
    if len(ids) < 6:
        raise PlanError(f"only {len(ids)} liver vertices are trackable in the home view (need >= 6)")
    uv0 = camera.project(world_to_camera(frame0.T_world_cam, V_surf[ids]))
    return ids, uv0, subset_triangles(ids, uv0, truth.V_rest)


def describe_episode(loop: Any, ids: np.ndarray, faces: np.ndarray, seed: int) -> dict:
    """The run's description for metrics.json (scene, plug-ins, seed, timing, sizes)."""
    cfg, t = loop.cfg, loop.tracker
    return {
        "scene": cfg.name,
        "controller": plugin_name(loop.controller),
        "tracker": plugin_name(t.inner if isinstance(t, NoisyTracker) else t),
        "seed": seed,
        "plan": cfg.plan.kind,
        "seconds": cfg.run.seconds,
        "fps_hz": 1.0 / loop.dt_frame,
        "physics_dt_s": loop.scene.model.opt.timestep,
        "resolution": [loop.camera.width, loop.camera.height],
        "n_tracked": int(len(ids)),
        "n_triangles": int(len(faces)),
        "roi_region": cfg.plan.roi_region,
    }
