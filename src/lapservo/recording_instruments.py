"""Instruments and the trocar in the recording's 3-D view.

- The trocar: a ring larger than the 10 mm shaft, on a translucent patch of the abdominal wall
  (static, :func:`log_trocar`).
- The instruments: the retraction paddle (body ``probe``) and every ``[[occluders]]`` shaft
  (bodies ``occluder_<i>``), their geometry static in the body frame
  (:func:`lapservo.recording_static.instrument_parts`), their pose every frame
  (:class:`InstrumentPoses`): each driver placed in a scratch ``MjData`` at the frame's time,
  shrunk to nothing (:data:`PARKED_SCALE`) while it is parked out of the abdomen.
- The scenario's drivers as numbers: the retraction depth and the breathing displacement (mm),
  and the retraction's schedule (onset, hold, release, end) for the event log.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr

#: The scale of a parked instrument: too small to see (a scale of 0 is no valid transform).
PARKED_SCALE = 1e-4
#: The trocar ring (m): outside the 5 mm shaft radius, and the wall patch around it.
RING_RADIUS_M, RING_TUBE_M, WALL_PATCH_RADIUS_M = 0.009, 0.0022, 0.05


def torus(R: float, r: float, n: int = 32, m: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """A torus around z (major radius ``R``, tube ``r``, m): (V, F)."""
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n, endpoint=False),
                       np.linspace(0, 2 * np.pi, m, endpoint=False), indexing="ij")
    V = np.c_[((R + r * np.cos(v)) * np.cos(u)).ravel(), ((R + r * np.cos(v)) * np.sin(u)).ravel(),
              (r * np.sin(v)).ravel()]
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    a, b = i * m + j, i * m + (j + 1) % m
    c, d = ((i + 1) % n) * m + j, ((i + 1) % n) * m + (j + 1) % m
    F = np.r_[np.c_[a.ravel(), c.ravel(), b.ravel()], np.c_[b.ravel(), c.ravel(), d.ravel()]]
    return V, F


def disc(radius: float, n: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """A flat disc in the z = 0 plane: (V, F), the centre last."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V = np.r_[np.c_[radius * np.cos(a), radius * np.sin(a), np.zeros(n)], [[0.0, 0.0, 0.0]]]
    i = np.arange(n)
    return V, np.c_[np.full(n, n), i, (i + 1) % n]


def frame_z(axis: np.ndarray) -> np.ndarray:
    """(3, 3) a rotation whose third column is the unit vector along ``axis``."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def log_trocar(rec: rr.RecordingStream, trocar_world: np.ndarray,
               shaft_axis_world: np.ndarray | None) -> None:
    """The trocar ring around the shaft's axis at the start (``shaft_axis_world``; None: the
    vertical) and a translucent horizontal patch of the abdominal wall (static)."""
    c = np.asarray(trocar_world, float)
    axis = np.array([0.0, 0.0, 1.0])
    if shaft_axis_world is not None and np.linalg.norm(shaft_axis_world) > 1e-9:
        axis = np.asarray(shaft_axis_world, float)
    V, F = torus(RING_RADIUS_M, RING_TUBE_M)
    V = V @ frame_z(axis).T + c
    rec.log("world/trocar", rr.Mesh3D(vertex_positions=V.astype(np.float32),
                                      triangle_indices=F.astype(np.uint32),
                                      albedo_factor=[255, 120, 0]), static=True)
    Vd, Fd = disc(WALL_PATCH_RADIUS_M)
    rec.log("world/abdominal_wall",
            rr.Mesh3D(vertex_positions=(Vd + c).astype(np.float32),
                      triangle_indices=Fd.astype(np.uint32), albedo_factor=[235, 170, 150, 80]),
            static=True)


class InstrumentPoses:
    """The instruments' world poses at a frame's time, from the scene's drivers.

    Args:
        model: the compiled model; drivers: the scene's drivers (the breathing first: the
            paddle moves with the liver's base); parts: :func:`lapservo.recording_static.instrument_parts`.
    """

    def __init__(self, model: Any, drivers: list, parts: list) -> None:
        import mujoco  # MuJoCo: a scratch MjData for the drivers' mocap targets

        # MuJoCo: the scene's driver classes (lapservo.scene imports it)
        from lapservo.scene.deform import Breathing, Probe
        from lapservo.scene.occluder import Occluder  # MuJoCo, as above

        self.model, self.data = model, mujoco.MjData(model)
        self.breathing = next((d for d in drivers if isinstance(d, Breathing)), None)
        self.probe = next((d for d in drivers if isinstance(d, Probe)), None)
        by_mocap = {d.probe_mocap: d for d in drivers if isinstance(d, Probe)}
        by_mocap.update({d.mocap_id: d for d in drivers if isinstance(d, Occluder)})
        self.items = []  # (part name, driver, mocap id)
        for p in parts:
            mid = int(model.body_mocapid[p.body_id])
            if mid >= 0 and mid in by_mocap:
                self.items.append((p.name, by_mocap[mid], mid))

    @staticmethod
    def _shown(driver: Any, t_s: float) -> bool:
        if hasattr(driver, "active"):
            return bool(driver.active(t_s))
        return driver.tip_world(t_s) is not None

    def poses(self, t_s: float) -> list[tuple[str, np.ndarray, np.ndarray, float]]:
        """(name, position (3,), quaternion xyzw (4,), scale: 1 shown, :data:`PARKED_SCALE`
        parked) each."""
        d = self.data
        if self.breathing is not None:
            self.breathing.apply(self.model, d, t_s)
        out = []
        for name, drv, mid in self.items:
            drv.apply(self.model, d, t_s)
            q = d.mocap_quat[mid]
            out.append((name, d.mocap_pos[mid].copy(), np.array([q[1], q[2], q[3], q[0]]),
                        1.0 if self._shown(drv, t_s) else PARKED_SCALE))
        return out

    def scenario_mm(self, t_s: float) -> list[float]:
        """[retraction depth commanded past the rest surface, breathing displacement of the
        liver's base] at ``t_s`` (mm)."""
        depth = 0.0 if self.probe is None else self.probe.push_fraction(t_s) * self.probe.depth_m
        breath = 0.0 if self.breathing is None else np.linalg.norm(
            self.breathing.offset_liver(t_s))
        return [1e3 * float(depth), 1e3 * float(breath)]

    def schedule(self) -> list[tuple[float, str]]:
        """The retraction's events (time s, text); empty without a retraction."""
        p = self.probe
        if p is None or p.depth_m <= 0 or p.start_s > 1e8:
            return []
        hold = p.start_s + p.ramp_s
        return [
            (p.start_s, f"retraction onset: the paddle pushes {1e3 * p.depth_m:.0f} mm over "
                        f"{p.ramp_s:.1f} s"),
            (hold, f"retraction hold: {1e3 * p.depth_m:.0f} mm for {p.hold_s:.1f} s"),
            (hold + p.hold_s, f"retraction release over {p.release_s:.1f} s"),
            (p.end_s, "retraction end: the paddle leaves"),
        ]
