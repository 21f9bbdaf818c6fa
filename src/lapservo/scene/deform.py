"""Composable deformation drivers for the liver soft body.

Each driver has ``apply(model, data, t_s)`` and is called by ``Scene.step`` before every physics
step, in order; drivers only write their own mocap bodies or add to ``data.xfrc_applied`` of the
liver node bodies (the Scene zeroes those first).

- :class:`Breathing`: the mocap ``liver_base`` (which carries the pinned posterior nodes and the
  node frames) follows ``A * (1 - cos^4(pi f t)) * d`` (Lujan's cos^{2n} model, n = 2; rest at
  end-exhale, t = 0), with ``d`` mostly cranio-caudal (docs/method.md parameters: 10 mm peak-to-peak,
  0.2 Hz, lateral 0.5x, antero-posterior 0.4x).
- :class:`Probe`: an instrument tip (mocap sphere) that approaches a region, pushes its central
  vertex by ``depth_m`` along a direction, holds and releases (thesis preset: 22 mm on the
  superior medial region). It rides with the liver base, so it composes with breathing.
- :class:`RegionForce`: a constant force spread over a region's vertices, mapped to the
  trilinear nodes by the interpolation weights (a vertex force f adds w_k f on node k).

Every driver has ``configure(...)``: new parameters for the next episode without rebuilding the
model (a seeded scenario, :mod:`lapservo.scenario`). A parameter left out keeps its value; the
drivers built with the same values as the configured ones behave identically. Each builds and
configures itself from its config section (``from_section`` / ``configure_from``); a scene's set
of drivers is made and set again by :mod:`lapservo.scene.drivers`, so a scene build and an
episode reset read a section the same way.

The liver's stiffness per episode: :mod:`lapservo.scene.stiffness`; the trilinear weights of the
vertices on the nodes: :mod:`lapservo.scene.node_weights` (both importable here too).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from lapservo.scene.laparoscope import mat_to_quat_wxyz
from lapservo.scene.node_weights import free_node_bodies, vertex_node_weights  # noqa: F401
from lapservo.scene.stiffness import (  # noqa: F401
    compiled_stiffness,
    set_stiffness_scale,
    stiffness_slice,
)


def smooth_ramp(x: np.ndarray | float) -> np.ndarray | float:
    """C1 smoothstep on [0, 1]: 0 below, 1 above."""
    t = np.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


@dataclass
class LiverHandles:
    """Resolved MuJoCo handles of the liver, shared by the drivers.

    base_mocap: mocap index of ``liver_base``.
    R_world_liver, p_world_liver: rest pose of the liver frame (= liver_base at t = 0).
    node_body_ids: (K,) body ids of the free trilinear nodes.
    vertex_node_weights: (N, K) interpolation weights of the surface vertices on those nodes.
    rest_vertices_liver: (N, 3) rest surface vertices, liver frame.
    flex_radius_m: flex radius.
    base_body: body id of ``liver_base`` (-1: unknown).
    """

    base_mocap: int
    R_world_liver: np.ndarray
    p_world_liver: np.ndarray
    node_body_ids: np.ndarray
    vertex_node_weights: np.ndarray
    rest_vertices_liver: np.ndarray
    flex_radius_m: float
    base_body: int = -1


class Breathing:
    """cos^4 breathing motion of the liver base (mocap).

    Args:
        amplitude_m: cranio-caudal peak-to-peak (m).
        rate_hz: breaths per second.
        lateral_ratio, ap_ratio: left-right and antero-posterior amplitude ratios.
        start_s: time the motion starts (rest before).
        phase: fraction of a breath already done when the motion starts (0 = end-exhale,
            0.5 = full inhale; the liver base starts there and stays there before ``start_s``).
    Inhalation moves the liver caudally (-y), to the patient's right (-x) and anteriorly (+z).
    """

    def __init__(
        self,
        handles: LiverHandles,
        amplitude_m=0.010,
        rate_hz=0.2,
        lateral_ratio=0.5,
        ap_ratio=0.4,
        start_s=0.0,
        phase=0.0,
    ) -> None:
        self.h = handles
        self.amplitude_m = float(amplitude_m)
        self.rate_hz = float(rate_hz)
        self.start_s = float(start_s)
        self.phase0 = float(phase)
        self.dir_liver = np.array([-lateral_ratio, -1.0, ap_ratio], dtype=float)

    def configure(
        self,
        amplitude_m=None,
        rate_hz=None,
        lateral_ratio=None,
        ap_ratio=None,
        start_s=None,
        phase=None,
    ) -> None:
        """New parameters (None: keep); see the class docstring."""
        if amplitude_m is not None:
            self.amplitude_m = float(amplitude_m)
        if rate_hz is not None:
            self.rate_hz = float(rate_hz)
        if start_s is not None:
            self.start_s = float(start_s)
        if phase is not None:
            self.phase0 = float(phase)
        if lateral_ratio is not None:
            self.dir_liver[0] = -float(lateral_ratio)
        if ap_ratio is not None:
            self.dir_liver[2] = float(ap_ratio)

    def configure_from(self, section: Any, phase: float | None = None) -> None:
        """Set from a ``[breathing]`` section (disabled: kept as it is, at rest unless an earlier
        call set it) and the breathing ``phase`` at t = 0 (None: keep)."""
        if section.enabled:
            self.configure(section.amplitude_m, section.rate_hz, section.lateral_ratio,
                           section.ap_ratio, section.start_s, phase=phase)

    @property
    def starts_off_rest(self) -> bool:
        """True when the liver base does not start at rest (a breathing phase at t = 0)."""
        return self.phase0 != 0.0

    def phase(self, t_s: float) -> float:
        """Inhalation fraction in [0, 1]: 1 - cos^4(pi (f (t - start) + phase))."""
        tt = max(t_s - self.start_s, 0.0)
        if self.phase0 == 0.0:  # the same float operations as before the phase existed
            return float(1.0 - np.cos(np.pi * self.rate_hz * tt) ** 4)
        return float(1.0 - np.cos(np.pi * (self.rate_hz * tt + self.phase0)) ** 4)

    def offset_liver(self, t_s: float) -> np.ndarray:
        """(3,) displacement of the liver base at t, liver frame (m)."""
        return self.amplitude_m * self.phase(t_s) * self.dir_liver

    def offset_world(self, t_s: float) -> np.ndarray:
        return self.h.R_world_liver @ self.offset_liver(t_s)

    def apply(self, model, data, t_s: float) -> None:
        data.mocap_pos[self.h.base_mocap] = self.h.p_world_liver + self.offset_world(t_s)


class Probe:
    """Instrument mocap probe: approach, push a region by ``depth_m``, hold, release.

    The target is the region vertex closest to the region's centroid across the push
    direction (the region's centre); the flat paddle face (normal to the push direction) starts
    ``standoff_m`` off the target and reaches ``depth_m`` beyond its rest position at full push. The
    probe moves in the liver base frame, so breathing carries it along.
    """

    def __init__(
        self,
        handles: LiverHandles,
        probe_mocap: int,
        region_ids: np.ndarray,
        depth_m=0.022,
        direction_liver=(0.0, 0.0, -1.0),
        start_s=0.5,
        ramp_s=1.0,
        hold_s=1.0,
        release_s=1.0,
        standoff_m=0.005,
        tip_half_thickness_m=0.003,
        paddle_radius_m=0.015,
        park_world=(0.0, 0.0, -1.0),
    ) -> None:
        self.h = handles
        self.park_world = np.asarray(park_world, dtype=float)
        #: world orientation of the probe body (paddle normal = -z body = push direction)
        self.quat_world: np.ndarray | None = None
        self.probe_mocap = int(probe_mocap)
        self.depth_m = float(depth_m)
        self.start_s, self.ramp_s = float(start_s), float(ramp_s)
        self.hold_s, self.release_s = float(hold_s), float(release_s)
        self.standoff_m, self.tip_half_thickness_m = float(standoff_m), float(tip_half_thickness_m)
        self.paddle_radius_m = float(paddle_radius_m)
        self._aim(region_ids, direction_liver)

    def _aim(self, region_ids, direction_liver) -> None:
        """Target vertex, push axis and start clearance for a region and a push direction."""
        d = np.asarray(direction_liver, dtype=float)
        self.dir_liver = d / np.linalg.norm(d)
        ids = np.asarray(region_ids)
        V_all = self.h.rest_vertices_liver

        def across(P, o):
            r = P - o
            return np.linalg.norm(r - np.outer(r @ self.dir_liver, self.dir_liver), axis=1)

        # The target is the region's central vertex, on the paddle axis; the depth is measured
        # there. The start clears the highest rest vertex under the paddle face (a sloped
        # surface touches the rim first).
        self.target_vertex = region_centre_vertex(V_all, ids)
        centre = V_all[self.target_vertex]
        under = np.flatnonzero(across(V_all, centre) <= self.paddle_radius_m)
        h = (V_all[under] - centre) @ (-self.dir_liver)
        h = h[h > -0.5 * self.paddle_radius_m]  # the surface facing the paddle, not the back
        self.clearance_m = float(max(h.max(initial=0.0), 0.0))
        self.axis_point_liver = centre.copy()
        self.target_rest_liver = centre.copy()
        self.region_ids = ids

    def configure(
        self,
        depth_m=None,
        start_s=None,
        region_ids=None,
        direction_liver=None,
        ramp_s=None,
        hold_s=None,
        release_s=None,
    ) -> None:
        """New parameters (None: keep). A new region or direction re-aims the paddle (target
        vertex, clearance) and turns its body to face the push (when ``quat_world`` is set)."""
        if depth_m is not None:
            self.depth_m = float(depth_m)
        if start_s is not None:
            self.start_s = float(start_s)
        for name, v in (("ramp_s", ramp_s), ("hold_s", hold_s), ("release_s", release_s)):
            if v is not None:
                setattr(self, name, float(v))
        if region_ids is not None or direction_liver is not None:
            self._aim(
                self.region_ids if region_ids is None else region_ids,
                self.dir_liver if direction_liver is None else direction_liver,
            )
            if self.quat_world is not None:
                self.quat_world = paddle_quat_world(self.h.R_world_liver @ self.dir_liver)

    @staticmethod
    def section_values(section: Any, mesh: Any) -> dict:
        """The probe's parameters from a ``[retraction]`` section on ``mesh`` (the liver frame's
        :class:`lapservo.scene.liver.LiverMesh`): the region, the push direction (the region
        centre's inward normal with ``along_normal``), and depth 0 / a start that never comes
        when the retraction is disabled."""
        r = section
        ids = mesh.regions[r.region]
        direction = r.direction_liver
        if r.along_normal:
            direction = -mesh.vertex_normals()[region_centre_vertex(mesh.vertices, ids)]
        return dict(
            region_ids=ids,
            depth_m=r.depth_m if r.enabled else 0.0,
            direction_liver=direction,
            start_s=r.start_s if r.enabled else 1e9,  # never: as a disabled retraction
            ramp_s=r.ramp_s,
            hold_s=r.hold_s,
            release_s=r.release_s,
        )

    @classmethod
    def from_section(cls, handles: LiverHandles, probe_mocap: int, section: Any, mesh: Any,
                     park_world=(0.0, 0.0, -1.0)) -> Probe:
        """The probe of a ``[retraction]`` section (:meth:`section_values`)."""
        v = cls.section_values(section, mesh)
        return cls(
            handles, probe_mocap, v.pop("region_ids"), **v,
            standoff_m=section.standoff_m,
            tip_half_thickness_m=section.paddle_thickness_m / 2,
            paddle_radius_m=section.paddle_radius_m,
            park_world=park_world,
        )

    def configure_from(self, section: Any, mesh: Any) -> None:
        """Set again from a ``[retraction]`` section (every parameter of the episode)."""
        self.configure(**self.section_values(section, mesh))

    @property
    def end_s(self) -> float:
        return self.start_s + self.ramp_s + self.hold_s + self.release_s

    def push_fraction(self, t_s: float) -> float:
        """0 (retracted) .. 1 (full push) profile over time."""
        t = t_s - self.start_s
        if t <= 0:
            return 0.0
        if t < self.ramp_s:
            return float(smooth_ramp(t / self.ramp_s))
        t -= self.ramp_s
        if t < self.hold_s:
            return 1.0
        t -= self.hold_s
        return float(1.0 - smooth_ramp(t / self.release_s))

    def tip_center_liver(self, t_s: float) -> np.ndarray:
        """(3,) centre of the paddle at t, liver (base) frame: on the axis through the region
        centre, its face ``standoff_m`` clear of the surface at rest and ``depth_m`` past the target
        at full push."""
        s = self.push_fraction(t_s)
        start = self.standoff_m + self.clearance_m
        travel = -start + s * (start + self.depth_m)
        back = self.tip_half_thickness_m + self.h.flex_radius_m
        return self.target_rest_liver + self.dir_liver * (travel - back)

    def active(self, t_s: float) -> bool:
        """True from start_s to the end of the release (the probe is in the abdomen)."""
        return self.start_s <= t_s <= self.end_s

    def apply(self, model, data, t_s: float) -> None:
        if not self.active(t_s):
            # parked out of the abdomen (its rest position in the model) so it hides nothing
            data.mocap_pos[self.probe_mocap] = self.park_world
            return
        base = data.mocap_pos[self.h.base_mocap]
        data.mocap_pos[self.probe_mocap] = base + self.h.R_world_liver @ self.tip_center_liver(t_s)
        if self.quat_world is not None:
            data.mocap_quat[self.probe_mocap] = self.quat_world


def paddle_quat_world(push_world: np.ndarray) -> np.ndarray:
    """(4,) wxyz quaternion of the probe body whose -z (the paddle normal) points along the push
    direction ``push_world`` (the construction of :func:`lapservo.scene.compose.build_scene`)."""
    z = -np.asarray(push_world, dtype=float)
    z = z / np.linalg.norm(z)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return mat_to_quat_wxyz(np.column_stack([x, np.cross(z, x), z]))


def region_centre_vertex(vertices: np.ndarray, region_ids: np.ndarray) -> int:
    """Id of the region vertex nearest to the region's centroid (a vertex on the surface)."""
    ids = np.asarray(region_ids)
    V = np.asarray(vertices)[ids]
    return int(ids[np.argmin(np.linalg.norm(V - V.mean(axis=0), axis=1))])


class RegionForce:
    """Constant force (N) on a region between start_s and end_s, split evenly over its vertices.

    ``force`` is in the liver frame (``frame="liver"``) or the world frame.
    """

    def __init__(
        self,
        handles: LiverHandles,
        region_ids: np.ndarray,
        force_n,
        frame="liver",
        start_s=0.0,
        end_s=1.0,
    ) -> None:
        self.h = handles
        self.start_s, self.end_s = float(start_s), float(end_s)
        self.configure(region_ids=region_ids, force_n=force_n, frame=frame)

    def configure(
        self, force_n=None, frame=None, start_s=None, end_s=None, region_ids=None
    ) -> None:
        """New parameters (None: keep); ``force_n`` is read in ``frame`` (default: the last)."""
        if start_s is not None:
            self.start_s = float(start_s)
        if end_s is not None:
            self.end_s = float(end_s)
        if region_ids is not None:
            ids = np.asarray(region_ids)
            self.region_ids = ids
            self.node_weights = self.h.vertex_node_weights[ids].sum(axis=0) / len(ids)
        if frame is not None:
            self.frame = frame
        if force_n is not None:
            self.force_n = np.asarray(force_n, dtype=float)
        f = self.force_n
        self.force_world = self.h.R_world_liver @ f if self.frame == "liver" else f
        self.node_force_world = np.outer(self.node_weights, self.force_world)  # (K, 3)

    @classmethod
    def from_section(cls, handles: LiverHandles, item: Any, mesh: Any) -> RegionForce:
        """The force of one ``[[forces]]`` item on ``mesh`` (liver frame)."""
        return cls(handles, mesh.regions[item.region], item.force_n, item.frame, item.start_s,
                   item.end_s)

    def configure_from(self, item: Any) -> None:
        """Set again from a ``[[forces]]`` item (its force; the region and times are the
        scene's)."""
        self.configure(force_n=item.force_n)

    def apply(self, model, data, t_s: float) -> None:
        if self.start_s <= t_s < self.end_s:
            data.xfrc_applied[self.h.node_body_ids, :3] += self.node_force_world
