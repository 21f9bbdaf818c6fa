"""The compiled scene: MuJoCo model and state, the liver's handles, the drivers, the arm.

:class:`Scene` is what :func:`lapservo.scene.compose.build_scene` returns (and
``lapservo.scene.Scene`` re-exports): its physics step (one call or ``step_many``'s GIL-free
rollout), the liver surface in the world, liver and base frames, the camera pose and a renderer
on the scope camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from lapservo.camera import T_world_cam_from_mujoco
from lapservo.config import SceneConfig
from lapservo.render import SceneRenderer
from lapservo.scene import deform, liver_flex
from lapservo.scene.liver import LiverMesh, vertex_normals


@dataclass
class Scene:
    """A compiled scene and its handles. See :func:`build_scene`.

    Attributes:
        model, data: MuJoCo model and state.
        camera_name, cam_site_name: full names of the scope camera and its site.
        liver: rest surface mesh in the world frame (vertex order = flex surface order).
        liver_local: the same mesh in the liver frame.
        T_world_liver: (4, 4) rest pose of the liver frame (liver_base at t = 0).
        liver_surface_offset_m: the rendered surface sits this far in front of the vertices.
        trocar_world: (3,) trocar point (m).
        home_pose: dict from ``home_scope_pose`` (T_world_cam, tip_world, shaft_axis_world, ...).
        drivers: deformation drivers applied each step, in order.
        arm: ``lapservo.scene.arm.ArmHandles`` or None for the free camera.
        surface: for a decoupled liver (``[liver] physics_vertices``), how the rendered surface
            (the ``liver_surface`` skin) follows the soft body's nodes; None when the rendered
            surface is the soft body's own flex.
        physics_liver: the surface the soft body is built on, liver frame (``liver_local``
            unless decoupled).
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    cfg: SceneConfig
    camera_name: str
    cam_site_name: str
    liver: LiverMesh
    liver_local: LiverMesh
    T_world_liver: np.ndarray
    liver_surface_offset_m: float
    trocar_world: np.ndarray
    home_pose: dict
    handles: deform.LiverHandles
    flex_id: int
    vert_offset: int
    drivers: list = field(default_factory=list)
    arm: object | None = None
    home_q: np.ndarray | None = None
    probe_mocap: int = -1
    surface: liver_flex.SurfaceField | None = None
    physics_liver: LiverMesh | None = None
    #: step_many's scratch inputs and rollout runner (made on first use)
    _inputs: tuple | None = field(default=None, repr=False, compare=False)

    @property
    def surface_object(self) -> tuple[int, str]:
        """(MuJoCo object type, name) of the rendered liver: the flex, or a decoupled liver's
        skin."""
        if self.surface is not None:
            return int(mujoco.mjtObj.mjOBJ_SKIN), liver_flex.SURFACE_SKIN_NAME
        return int(mujoco.mjtObj.mjOBJ_FLEX), liver_flex.FLEX_NAME

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def n_liver_vertices(self) -> int:
        return self.liver.n_vertices

    def liver_surface_vertices_world(self) -> np.ndarray:
        """(N, 3) current liver surface vertex positions, world frame, order of ``liver``."""
        if self.surface is not None:
            return self.surface.vertices_world(self.data, self.handles.base_body)
        o = self.vert_offset
        return self.data.flexvert_xpos[o : o + self.liver.n_vertices].copy()

    def liver_surface_vertices_liver(self) -> np.ndarray:
        """(N, 3) current surface vertices in the *rest* liver frame (breathing included)."""
        T = self.T_world_liver
        return (self.liver_surface_vertices_world() - T[:3, 3]) @ T[:3, :3]

    def liver_surface_vertices_base(self) -> np.ndarray:
        """(N, 3) current surface vertices in the moving liver_base frame (breathing removed):
        the deformation alone; equals ``liver_local.vertices`` at rest."""
        p = self.data.mocap_pos[self.handles.base_mocap]
        return (self.liver_surface_vertices_world() - p) @ self.T_world_liver[:3, :3]

    def liver_vertex_normals_world(self) -> np.ndarray:
        """(N, 3) current outward vertex normals, world frame."""
        return vertex_normals(self.liver_surface_vertices_world(), self.liver.faces)

    def T_world_cam(self) -> np.ndarray:
        """(4, 4) current camera pose, OpenCV axes."""
        cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera_name)
        return T_world_cam_from_mujoco(self.data.cam_xpos[cid], self.data.cam_xmat[cid])

    def step(self, q_target=None, qd_target=None) -> None:
        """One physics step: arm command (if given), deformation drivers at the current time."""
        self._apply_inputs(self.data, float(self.data.time), q_target, qd_target)
        mujoco.mj_step(self.model, self.data)

    def _apply_inputs(self, data: mujoco.MjData, t: float, q_target, qd_target) -> None:
        """The inputs of a step at time ``t`` written into ``data``: arm command, drivers."""
        if q_target is not None:
            if self.arm is None:
                raise ValueError("this scene has no arm (arm.kind = 'free'); q_target not allowed")
            self.arm.set_command(data, q_target, qd_target)
        data.xfrc_applied[self.handles.node_body_ids] = 0.0
        for d in self.drivers:
            d.apply(self.model, data, t)

    def step_many(self, q_targets=None, qd_target=None, n: int | None = None) -> None:
        """``n`` physics steps in one MuJoCo call that releases the GIL (``mujoco.rollout``):
        the same numbers as ``step(q_targets[j], qd_target)`` for j = 0..n-1, bit for bit
        (tests/scene/test_step_many.py), while other Python threads run (the loop's
        observers). The drivers are functions of time, so every step's inputs (controls, mocap,
        applied forces) are written first, then the steps run.

        Args:
            q_targets: (n, n_joints) arm position targets per step (rad), or None (no command).
            qd_target: (n_joints,) velocity feed-forward for every step (rad/s), or None.
            n: number of steps (with ``q_targets``: its length).
        """
        m, d = self.model, self.data
        n = len(q_targets) if q_targets is not None else int(n or 0)
        if n <= 0:
            return
        if self._inputs is None:  # allocated once: scratch data for the inputs, state buffers
            spec = int(mujoco.mjtState.mjSTATE_USER)
            self._inputs = (mujoco.MjData(m), spec, mujoco.mj_stateSize(m, spec),
                            mj_rollout.Rollout(nthread=0))
        scratch, spec, nin, roller = self._inputs
        full = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
        controls = np.empty((1, n, nin))
        mujoco.mj_getState(m, d, controls[0, 0], spec)
        mujoco.mj_setState(m, scratch, controls[0, 0], spec)
        t, dt = float(d.time), m.opt.timestep
        for j in range(n):  # the same float time as mj_step's d->time += timestep
            self._apply_inputs(scratch, t, None if q_targets is None else q_targets[j], qd_target)
            mujoco.mj_getState(m, scratch, controls[0, j], spec)
            t += dt
        state0 = np.empty((1, mujoco.mj_stateSize(m, full)))
        mujoco.mj_getState(m, d, state0[0], full)
        number0, info0 = d.warning.number.copy(), d.warning.lastinfo.copy()
        t0 = float(d.time)
        roller.rollout([m], [d], state0, controls, control_spec=spec, skip_checks=True, nstep=n,
                       initial_warmstart=d.qacc_warmstart[None].copy())
        # the rollout zeroes the warning counters and stops at a step that raised one: the
        # counts are added back and the remaining steps run here, as step() would run them
        done = int(round((float(d.time) - t0) / dt))
        if number0.any():
            keep = (number0 > 0) & (d.warning.number == 0)
            d.warning.lastinfo[keep] = info0[keep]
            d.warning.number[:] += number0
        for j in range(done, n):
            mujoco.mj_setState(m, d, controls[0, j], spec)
            mujoco.mj_step(m, d)

    def reset(self) -> None:
        """Back to t = 0: liver at rest, arm at home."""
        mujoco.mj_resetData(self.model, self.data)
        if self.arm is not None and self.home_q is not None:
            self.arm.set_q(self.data, self.home_q)
        for d in self.drivers:
            d.apply(self.model, self.data, 0.0)
        mujoco.mj_forward(self.model, self.data)

    def renderer(self, width: int | None = None, height: int | None = None, **kw):
        """A :class:`lapservo.render.SceneRenderer` on the scope camera (default config size)."""
        kw.setdefault("cull", self.cfg.render.cull_outside_view)
        return SceneRenderer(
            self.model,
            width or self.cfg.render.width,
            height or self.cfg.render.height,
            self.camera_name,
            liver_object=self.surface_object,
            **kw,
        )

    def region(self, name: str) -> np.ndarray:
        if name not in self.liver.regions:
            raise KeyError(f"no liver region {name!r}; regions: {sorted(self.liver.regions)}")
        return self.liver.regions[name]
