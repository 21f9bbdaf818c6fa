"""Compose the surgical scene: arena + patient + trocar + soft liver + the robot's arm and scope.

``build_scene(cfg) -> Scene``. Placement follows the scope's home pose (from
``lapservo.scene.arm.home_scope_pose``, the arm base at the world origin):

- the trocar is the home trocar point on the shaft (``arm.home_insertion_depth_m`` before the
  tip; docs/method.md parameters 10-150 mm) and the abdominal wall slab is centred on it, horizontal;
- the liver lies supine (liver +z anterior = world +z), its cranial axis (+y) along the image's
  up direction projected on the horizontal, and the anterior surface point above the centre of
  ``placement.target_region`` sits on the optical axis at ``placement.working_distance_m``
  (docs/method.md parameters: 80-120 mm);
- the table and the posterior wall go under the liver (visual only).

``arm.kind = "free"`` replaces the robot by a mocap-held camera (body ``scope``, camera
``scope_camera``, site ``scope_camera_site``) at the same kind of home pose: for liver work
without the arm and for kinematic-camera experiments (move ``Scene.data.mocap_pos/quat``).

Stable names: bodies ``liver_base`` (mocap), ``probe`` (mocap), ``abdominal_wall``,
``patient``; flex ``liver``; sites ``trocar``; the arm's names carry its attach prefix
(``jaco_arm/``), see :mod:`lapservo.scene.arm`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from dm_control import mjcf
from mujoco import rollout as mj_rollout

from lapservo.camera import R_world_mj_from_cv
from lapservo.config import SceneConfig, load_scene_config, resolve_liver_source
from lapservo.resources import model_path
from lapservo.scene import deform, liver_flex
from lapservo.scene import drivers as scene_drivers
from lapservo.scene.laparoscope import mat_to_quat_wxyz
from lapservo.scene.liver import LiverMesh, generate_liver_mesh
from lapservo.scene.texture import make_liver_texture, texture_png_bytes

MODELS_DIR = model_path()  # packaged models/ (lapservo.resources)
ARENA_XML = MODELS_DIR / "arena.xml"
FREE_CAMERA_NAME = "scope_camera"
FREE_CAM_SITE_NAME = "scope_camera_site"


def _rot_z_to(d: np.ndarray) -> np.ndarray:
    """A rotation whose +z column is the unit vector ``d``."""
    z = d / np.linalg.norm(d)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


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
        from lapservo.scene.liver import vertex_normals

        return vertex_normals(self.liver_surface_vertices_world(), self.liver.faces)

    def T_world_cam(self) -> np.ndarray:
        """(4, 4) current camera pose, OpenCV axes."""
        from lapservo.camera import T_world_cam_from_mujoco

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
        from lapservo.render import SceneRenderer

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


def _free_home_pose(cfg: SceneConfig) -> dict:
    """Home pose of the mocap camera: the robot's default trocar and a 30 deg tilt (no arm)."""
    trocar = np.array([0.50, 0.0, 0.30])
    tilt = np.radians(30.0)
    axis = np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
    depth = cfg.arm.home_insertion_depth_m
    tip = trocar + depth * axis
    # OpenCV camera: z along the shaft, image x horizontal (-y world), image top away from robot.
    z = axis
    x = np.array([0.0, -1.0, 0.0])
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = tip
    return {
        "T_world_cam": T,
        "tip_world": tip,
        "shaft_axis_world": axis,
        "trocar_world": trocar,
        "insertion_depth_m": depth,
        "optical_axis_world": z.copy(),
        "qpos": None,
    }


def _arm_config(cfg: SceneConfig):
    """The ``[arm]`` section (the arm builder's own config)."""
    return cfg.arm


def liver_pose_for_view(
    mesh: LiverMesh, T_world_cam: np.ndarray, working_distance_m: float, target_region: str
) -> np.ndarray:
    """(4, 4) T_world_liver putting the region's anterior centre on the optical axis.

    Liver +z = world +z (supine); liver +y = the image's up direction (-y_cv) projected on the
    horizontal plane.
    """
    R_cam = T_world_cam[:3, :3]
    up = -R_cam[:, 1]
    y = np.array([up[0], up[1], 0.0])
    if np.linalg.norm(y) < 1e-6:
        y = np.array([1.0, 0.0, 0.0])
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, 1.0])
    x = np.cross(y, z)
    R = np.column_stack([x, y, z])
    V = mesh.vertices
    c = V[mesh.regions[target_region]].mean(axis=0)
    ant = mesh.regions["anterior"]
    p_l = V[ant[np.argmin(np.linalg.norm(V[ant, :2] - c[:2], axis=1))]]
    p_w = T_world_cam[:3, 3] + working_distance_m * R_cam[:, 2]
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p_w - R @ p_l
    return T


def load_liver_mesh(cfg: SceneConfig, log=None) -> LiverMesh:
    """The liver surface in the liver frame: generated, or the user's organ mesh.

    A user mesh goes through every check the soft-body build needs first
    (:func:`lapservo.scene.organ_mesh.load_organ_mesh`: an :class:`OrganMeshError` names the
    file, the problem and what is allowed); its notes (units guessed, repairs, decimation
    progress, warnings) go to ``log``, by default one ``lapservo: organ mesh ...`` line each on
    stderr.
    """
    src = resolve_liver_source(cfg)
    if src is None:
        return generate_liver_mesh(
            cfg.liver.target_vertices, cfg.liver.seed, size_m=cfg.liver.size_m
        )
    from lapservo.scene.organ_mesh import load_organ_mesh, stderr_log

    return load_organ_mesh(
        src,
        unit_m=cfg.liver.mesh_unit_m or None,
        decimate_to_faces=cfg.liver.decimate_to_faces or None,
        cellcount=tuple(cfg.liver.cellcount),
        log=stderr_log if log is None else log,
    )


def physics_surface(cfg: SceneConfig, mesh_l: LiverMesh) -> LiverMesh:
    """The surface the soft body is built on (liver frame): ``mesh_l`` itself, or with
    ``[liver] physics_vertices`` = N a coarser surface of the same organ: the generated liver at
    N vertices (the same bounding box, ``size_m``, so the same trilinear node grid)."""
    n = int(cfg.liver.physics_vertices)
    if n <= 0 or n >= mesh_l.n_vertices:
        return mesh_l
    if resolve_liver_source(cfg) is not None:  # refused by validate_scene_config
        raise ValueError("liver.physics_vertices: the generated liver only")
    return generate_liver_mesh(n, cfg.liver.seed, size_m=cfg.liver.size_m)


def build_scene(cfg: SceneConfig | str | Path | None = None) -> Scene:
    """Build and compile the scene described by ``cfg`` (a SceneConfig or a TOML path)."""
    if cfg is None:
        cfg = SceneConfig()
    elif isinstance(cfg, (str, Path)):
        cfg = load_scene_config(cfg)

    # --- the organ first: a user mesh that cannot work is refused before anything is built
    mesh_l = load_liver_mesh(cfg)

    # --- home pose of the scope
    arm_root = None
    if cfg.arm.kind == "jaco":
        from lapservo.scene import arm as arm_mod

        acfg = _arm_config(cfg)
        home = arm_mod.home_scope_pose(acfg)
        arm_root = arm_mod.build_arm(acfg, keyframe=False)
    else:
        home = _free_home_pose(cfg)
    T_world_cam = home["T_world_cam"]
    trocar = np.asarray(home["trocar_world"], dtype=float)

    # --- liver placement
    T_wl = liver_pose_for_view(
        mesh_l, T_world_cam, cfg.placement.working_distance_m, cfg.placement.target_region
    )
    mesh_w = mesh_l.transformed(T_wl)

    # --- MJCF
    root = mjcf.from_path(str(ARENA_XML))
    root.option.timestep = cfg.physics.timestep_s
    # the off-screen buffer holds the largest image [render] may ask for
    vis_global = getattr(root.visual, "global")
    vis_global.offwidth = max(int(vis_global.offwidth), cfg.render.width)
    vis_global.offheight = max(int(vis_global.offheight), cfg.render.height)
    if not cfg.physics.gravity:
        root.option.gravity = [0.0, 0.0, 0.0]
    zmin = mesh_w.vertices[:, 2].min()
    centre = mesh_w.vertices.mean(axis=0)
    patient = root.find("body", "patient")
    patient.pos = [centre[0], centre[1], 0.0]
    patient.quat = mat_to_quat_wxyz(np.column_stack([T_wl[:3, 0], T_wl[:3, 1], [0, 0, 1]]))
    top = max(zmin - 0.005, 0.05)  # posterior wall top just under the liver
    root.find("geom", "posterior_wall").pos = [0.0, 0.0, top - 0.02]
    root.find("geom", "table").pos = [0.0, 0.0, max(top - 0.06, 0.02)]
    wall = root.find("body", "abdominal_wall")
    wall.pos = trocar.tolist()
    root.find("geom", "trocar").quat = mat_to_quat_wxyz(
        _rot_z_to(np.asarray(home["shaft_axis_world"]))
    )
    if mesh_w.vertices[:, 2].max() > trocar[2] - 0.01:
        raise ValueError(
            f"liver top ({mesh_w.vertices[:, 2].max():.3f} m) is not below the abdominal wall at "
            f"the trocar ({trocar[2]:.3f} m): check placement.working_distance_m / arm tilt"
        )

    tex = make_liver_texture(cfg.liver.texture_size, cfg.liver.texture_seed)
    root.asset.add(
        "texture", name="liver_texture", type="2d", file=mjcf.Asset(texture_png_bytes(tex), ".png")
    )
    root.asset.add(
        "material",
        name="liver_material",
        texture="liver_texture",
        specular=0.5,
        shininess=0.6,
        reflectance=0.0,
    )
    base = root.worldbody.add(
        "body",
        name=liver_flex.BASE_BODY,
        mocap=True,
        pos=T_wl[:3, 3].tolist(),
        quat=mat_to_quat_wxyz(T_wl[:3, :3]),
    )
    params = liver_flex.FlexParams(
        young_pa=cfg.liver.young_pa,
        poisson=cfg.liver.poisson,
        density_kg_m3=cfg.liver.density_kg_m3,
        damping=cfg.liver.damping,
        cellcount=tuple(cfg.liver.cellcount),
        radius_m=cfg.liver.radius_m,
    )
    import trimesh

    volume = float(trimesh.Trimesh(mesh_l.vertices, mesh_l.faces, process=False).volume)
    mass = params.density_kg_m3 * abs(volume)
    mesh_p = physics_surface(cfg, mesh_l)  # the soft body's own surface (mesh_l unless decoupled)
    liver_flex.add_liver_flex(
        base,
        mesh_p,
        params,
        "liver_material",
        mjcf.Asset(liver_flex.mesh_to_obj_bytes(mesh_p), ".obj"),
        mass,
    )

    root.find("geom", "probe_tip").size = [
        cfg.retraction.paddle_radius_m,
        cfg.retraction.paddle_thickness_m / 2,
    ]
    if cfg.arm.kind == "jaco":
        root.attach(arm_root)
    else:
        R_mj = R_world_mj_from_cv(T_world_cam[:3, :3])
        scope = root.worldbody.add(
            "body",
            name="scope",
            mocap=True,
            pos=T_world_cam[:3, 3].tolist(),
            quat=mat_to_quat_wxyz(R_mj),
        )
        scope.add("camera", name=FREE_CAMERA_NAME, fovy=45.0)
        scope.add("site", name=FREE_CAM_SITE_NAME, size=[0.003], group=3)
        scope.add(
            "light",
            name="tip_light",
            pos=[0, 0, 0],
            dir=[0, 0, -1],
            mode="fixed",
            directional=False,
            diffuse=[0.9, 0.85, 0.8],
            specular=[0.3, 0.3, 0.3],
            attenuation=[1.0, 0.0, 0.0],
            cutoff=60,
            exponent=2,
            castshadow=False,
        )
        scope.add(
            "geom",
            name="shaft",
            type="cylinder",
            fromto=[0, 0, 0.0, 0, 0, 0.33],
            size=[0.005],
            rgba=[0.2, 0.2, 0.22, 1],
            contype=0,
            conaffinity=0,
        )

    xml = root.to_xml_string()
    assets = root.get_assets()
    spec = mujoco.MjSpec.from_string(xml, assets)
    spec.assets = dict(assets)
    prefix = liver_flex.FLEX_NAME + "_"
    for b in spec.bodies:
        if b.name.startswith(prefix) and b.name != liver_flex.BASE_BODY:
            b.gravcomp = 1.0  # the liver is carried by the viscera (docs/method.md parameters: no sag)
    liver_flex.add_collision_flex(spec, mesh_p, params)  # contacts, on the same nodes
    skin = None
    if mesh_p is not mesh_l:  # the rendered surface: a skin on the same nodes
        skin = liver_flex.add_surface_skin(spec, mesh_l, T_wl, params, "liver_material")
    with warnings.catch_warnings():
        # the contact flex has no elasticity of its own, by design (the liver flex's cells)
        warnings.filterwarnings("ignore", message=".*liver_collision.* is not rigid")
        model = spec.compile()
    model.vis.quality.offsamples = int(cfg.render.msaa_samples)
    data = mujoco.MjData(model)

    arm_h = None
    home_q = None
    if cfg.arm.kind == "jaco":
        from lapservo.scene import arm as arm_mod

        arm_h = arm_mod.arm_handles(model)
        home_q = np.asarray(home["qpos"], dtype=float)
        arm_h.set_q(data, home_q)
        camera_name, cam_site_name = arm_h.camera_name, arm_h.cam_site_name
    else:
        camera_name, cam_site_name = FREE_CAMERA_NAME, FREE_CAM_SITE_NAME
    mujoco.mj_forward(model, data)

    flex_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_FLEX, liver_flex.FLEX_NAME)
    organ = str(resolve_liver_source(cfg) or "the generated liver")
    liver_flex.check_stability(model, flex_id, params, cfg.physics.timestep_s, organ)
    base_body = int(model.body(liver_flex.BASE_BODY).id)
    surface = None
    if skin is None:
        off = liver_flex.surface_vertex_offset(data.flexvert_xpos, mesh_w.vertices)
        node_ids, W = deform.vertex_node_weights(model, data, flex_id, off, mesh_w.n_vertices)
    else:
        off = -1
        node_names, node_local, ids, weights = skin
        surface = liver_flex.SurfaceField(
            node_ids=ids,
            weights=weights,
            node_body=np.array([model.body(n).id for n in node_names]),
            node_local=node_local,
        )
        err = np.abs(surface.vertices_world(data, base_body) - mesh_w.vertices).max()
        if err > 1e-9:
            raise RuntimeError(f"the liver's rendered surface is {err:.2g} m off its mesh at rest")
        node_ids = deform.free_node_bodies(model, surface.node_body)
        W = surface.free_node_weights(node_ids)
    handles = deform.LiverHandles(
        base_mocap=int(model.body_mocapid[base_body]),
        base_body=base_body,
        R_world_liver=T_wl[:3, :3].copy(),
        p_world_liver=T_wl[:3, 3].copy(),
        node_body_ids=node_ids,
        vertex_node_weights=W,
        rest_vertices_liver=mesh_l.vertices.copy(),
        flex_radius_m=params.radius_m,
    )
    probe_mocap = int(model.body_mocapid[model.body("probe").id])
    drivers = make_drivers(
        cfg, handles, mesh_l, probe_mocap, park_world=model.body_pos[model.body("probe").id].copy()
    )
    # Orient the probe so its paddle faces the push direction, the shaft pointing back.
    probe = (
        next(d for d in drivers if isinstance(d, deform.Probe))
        if any(isinstance(d, deform.Probe) for d in drivers)
        else None
    )
    if probe is not None:
        d_w = T_wl[:3, :3] @ probe.dir_liver
        probe.quat_world = mat_to_quat_wxyz(_rot_z_to(-d_w))
    scene = Scene(
        model=model,
        data=data,
        cfg=cfg,
        camera_name=camera_name,
        cam_site_name=cam_site_name,
        liver=mesh_w,
        liver_local=mesh_l,
        T_world_liver=T_wl,
        liver_surface_offset_m=params.radius_m,
        trocar_world=trocar,
        home_pose=home,
        handles=handles,
        flex_id=flex_id,
        vert_offset=off,
        drivers=drivers,
        arm=arm_h,
        home_q=home_q,
        probe_mocap=probe_mocap,
        surface=surface,
        physics_liver=mesh_p,
    )
    for d in drivers:
        d.apply(model, data, 0.0)
    mujoco.mj_forward(model, data)
    return scene


def make_drivers(
    cfg: SceneConfig,
    h: deform.LiverHandles,
    mesh_l: LiverMesh,
    probe_mocap: int,
    park_world=(0.0, 0.0, -1.0),
) -> list:
    """Drivers from the config, in order: breathing, retraction probe, region forces
    (:func:`lapservo.scene.drivers.make_drivers`; a loop's reset configures them again with
    :func:`lapservo.scene.drivers.configure_drivers`)."""
    return scene_drivers.make_drivers(cfg, h, mesh_l, probe_mocap, park_world)
