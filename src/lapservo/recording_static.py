"""The static part of a run's Rerun recording: the blueprint, the liver's topology and texture,
the arm's link meshes, the trocar, the planned path and the intrinsics, logged once
(:class:`lapservo.recording.RunRecorder` writes the per-frame data)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from lapservo.scene.liver import vertex_normals


def blueprint(eye: tuple[np.ndarray, np.ndarray] | None = None) -> rrb.Blueprint:
    """Default layout: 3-D scene | camera image | time series. ``eye``: (position, look
    target) of the 3-D view's camera (world, metres); None: the viewer's default."""
    controls = None
    if eye is not None:
        controls = rrb.EyeControls3D(position=np.asarray(eye[0], float),
                                     look_target=np.asarray(eye[1], float), eye_up=[0, 0, 1])
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="scene", origin="world", eye_controls=controls),
            rrb.Vertical(
                rrb.Spatial2DView(name="scope image", origin="world/camera/image"),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="view error [px]", origin="plots/view_error_px"),
                    rrb.TimeSeriesView(name="pose deviation", origin="plots/pose_deviation"),
                ),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="RCM error [mm]", origin="plots/rcm_error_mm"),
                    rrb.TimeSeriesView(name="twist", origin="plots/twist"),
                ),
                rrb.Horizontal(
                    rrb.TimeSeriesView(name="joints [rad]", origin="plots/joints"),
                    rrb.TimeSeriesView(name="stage time [ms]", origin="plots/timing_ms"),
                ),
                row_shares=[3, 1, 1, 1],
            ),
            column_shares=[1, 1],
        ),
        collapse_panels=True,
    )


def _vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(N, 3) float32 unit area-weighted vertex normals (:func:`lapservo.scene.liver.vertex_normals`)."""
    return vertex_normals(np.asarray(V, np.float64), F).astype(np.float32)


def log_static_scene(
    rec: rr.RecordingStream,
    liver_faces: np.ndarray,
    trocar_world: np.ndarray,
    reference_positions: np.ndarray,
    width: int,
    height: int,
    f_px: float,
    liver_texcoords: np.ndarray | None = None,
    liver_texture: np.ndarray | None = None,
    liver_center: np.ndarray | None = None,
) -> np.ndarray:
    """The static entities of :meth:`lapservo.recording.RunRecorder.log_static` on ``rec``;
    returns the liver's faces (uint32) for the per-frame normals."""
    r = rec
    eye = None
    if liver_center is not None:
        target = (np.asarray(trocar_world, float) + np.asarray(liver_center, float)) / 2
        eye = (target + [0.8, -0.95, 0.45], target + [-0.1, 0.0, 0.18])
    r.send_blueprint(blueprint(eye))
    faces = np.asarray(liver_faces, dtype=np.uint32)
    textured = liver_texcoords is not None and liver_texture is not None
    r.log(
        "world/liver",
        rr.Mesh3D.from_fields(
            triangle_indices=faces,
            albedo_factor=[255, 255, 255] if textured else [200, 110, 100],
            vertex_texcoords=(np.asarray(liver_texcoords, np.float32) if textured else None),
        ),
        static=True,
    )
    if textured:
        tex = np.ascontiguousarray(liver_texture, dtype=np.uint8)
        r.log(
            "world/liver",
            rr.Mesh3D.from_fields(
                albedo_texture_buffer=tex.tobytes(),
                albedo_texture_format=rr.components.ImageFormat(
                    width=tex.shape[1], height=tex.shape[0], color_model="RGB",
                    channel_datatype="U8",
                ),
            ),
            static=True,
        )
    r.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    r.log("world/camera/image", rr.EncodedImage.from_fields(media_type="image/jpeg"), static=True)
    r.log(
        "world/trocar",
        rr.Points3D([trocar_world], radii=0.003, colors=[[255, 120, 0]], labels=["trocar"]),
        static=True,
    )
    r.log(
        "world/reference_path",
        rr.LineStrips3D(
            [np.asarray(reference_positions)], colors=[[0, 200, 255]], radii=0.0008
        ),
        static=True,
    )
    r.log(
        "world/camera",
        rr.Pinhole(
            focal_length=float(f_px),  # a numpy scalar would be dropped (docs/method.md pitfalls)
            width=int(width),
            height=int(height),
            camera_xyz=rr.ViewCoordinates.RDF,  # OpenCV axes
            image_plane_distance=0.02,
        ),
        static=True,
    )
    # per-frame entities: the constant parts once, the rows carry only what changes
    r.log("world/scope", rr.LineStrips3D.from_fields(colors=[[170, 170, 180]], radii=0.005),
          static=True)
    r.log("world/reference_camera",
          rr.Points3D.from_fields(colors=[[0, 200, 255]], radii=0.002), static=True)
    r.log("world/camera_path",
          rr.LineStrips3D.from_fields(colors=[[255, 60, 60]], radii=0.0008), static=True)
    r.log("world/camera/image/tracked", rr.Points2D.from_fields(radii=1.5), static=True)
    r.log("world/camera/image/reference",
          rr.Points2D.from_fields(colors=[[0, 200, 255]], radii=1.0), static=True)
    r.log("world/camera/image/truth",
          rr.Points2D.from_fields(colors=[[255, 255, 255]], radii=0.7), static=True)
    r.log("world/camera/image/triangles", rr.LineStrips2D.from_fields(radii=0.5), static=True)
    return faces


# ----------------------------------------------------------------------------- the arm


@dataclass
class ArmPart:
    """The static geometry of one arm body, in the body frame."""

    name: str  # entity name under world/arm
    body_id: int
    meshes: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]  # (geom, V, F, rgba uint8)
    fixed: bool = False  # welded to the world: its pose is logged once
    geom_ids: list[int] = field(default_factory=list)  # the model's geom of each mesh


def _cylinder(radius: float, half: float, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder along z, centred at the origin: (V, F)."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.c_[radius * np.cos(a), radius * np.sin(a)]
    V = np.r_[np.c_[ring, np.full(n, -half)], np.c_[ring, np.full(n, half)], [[0, 0, -half]],
              [[0, 0, half]]]
    i, j = np.arange(n), (np.arange(n) + 1) % n
    F = np.r_[np.c_[i, j, n + j], np.c_[i, n + j, n + i], np.c_[np.full(n, 2 * n), j, i],
              np.c_[np.full(n, 2 * n + 1), n + i, n + j]]
    return V, F


def _box(half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return s * half, F


def arm_parts(model, prefix: str) -> list[ArmPart]:
    """Geometry of the bodies whose name starts with ``prefix`` (the arm's attach prefix, its
    laparoscope included), from the compiled model: mesh geoms (``mesh_vert``, ``mesh_face``
    through ``geom_dataid``), cylinders, capsules (as cylinders) and boxes, each baked into its
    body's frame with the geom's pose; colours from the geom's material (else its rgba)."""
    import mujoco  # MuJoCo: only when the static scene is logged

    T = mujoco.mjtGeom
    parts: dict[int, ArmPart] = {}
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        bname = model.body(b).name
        if not bname.startswith(prefix):
            continue
        typ = int(model.geom_type[g])
        size = model.geom_size[g]
        if typ == T.mjGEOM_MESH:
            mid = int(model.geom_dataid[g])
            va, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            fa, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
            V, F = model.mesh_vert[va : va + nv].astype(float), model.mesh_face[fa : fa + nf]
        elif typ in (T.mjGEOM_CYLINDER, T.mjGEOM_CAPSULE):
            half = size[1] + (size[0] if typ == T.mjGEOM_CAPSULE else 0.0)
            V, F = _cylinder(size[0], half)
        elif typ == T.mjGEOM_BOX:
            V, F = _box(size[:3])
        else:
            continue
        rgba = model.mat_rgba[model.geom_matid[g]] if model.geom_matid[g] >= 0 else model.geom_rgba[g]
        if rgba[3] <= 0:
            continue
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, model.geom_quat[g])
        Vb = (V @ R.reshape(3, 3).T + model.geom_pos[g]).astype(np.float32)
        name = bname[len(prefix):].strip("/").replace("/", "_") or "mount"
        part = parts.setdefault(b, ArmPart(name, b, [], fixed=int(model.body_weldid[b]) == 0))
        gname = model.geom(g).name[len(prefix):].replace("/", "_") or f"geom{g}"
        part.meshes.append((gname, Vb, np.asarray(F, np.uint32),
                            np.round(np.asarray(rgba) * 255).astype(np.uint8)))
        part.geom_ids.append(g)
    return list(parts.values())


def _pose(body_poses: tuple[np.ndarray, np.ndarray], b: int) -> rr.Transform3D:
    xpos, xquat = body_poses
    q = xquat[b]
    return rr.Transform3D(translation=xpos[b], quaternion=rr.Quaternion(xyzw=[q[1], q[2], q[3], q[0]]))



def log_arm_meshes(rec: rr.RecordingStream, parts: list[ArmPart],
                   body_poses: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """The arm's link meshes (static, body frame) and the poses of the bodies welded to the
    world (once, from ``body_poses``) on ``rec`` (:meth:`lapservo.recording.RunRecorder.log_arm`)."""
    for p in parts:
        if p.fixed and body_poses is not None:
            rec.log(f"world/arm/{p.name}", _pose(body_poses, p.body_id), static=True)
        for gname, V, F, rgba in p.meshes:
            rec.log(
                f"world/arm/{p.name}/{gname}",
                rr.Mesh3D(vertex_positions=V, triangle_indices=F,
                          vertex_normals=_vertex_normals(V, F), albedo_factor=rgba),
                static=True,
            )


def liver_texture(model, vert_offset: int, n_vertices: int, px: int, flex_name: str = "liver",
                  skin_name: str | None = None):
    """(texcoords (N, 2), texture (px, px, 3) uint8) of the liver flex from the compiled model
    (``flex_texcoord``, the RGB texture of its material), the texture resized to ``px``;
    (None, None) when ``px`` is 0 or the flex has no texture. MuJoCo's texture coordinates
    already have Rerun's convention (origin at the top-left, first texture row at v = 0).
    ``skin_name``: read a decoupled liver's skin (``skin_texcoord``) instead of the flex."""
    import cv2  # OpenCV: the texture's image
    import mujoco  # MuJoCo: only when the static scene is logged

    if skin_name is not None:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SKIN, skin_name)
        if px <= 0 or sid < 0 or model.skin_texcoordadr[sid] < 0 or model.skin_matid[sid] < 0:
            return None, None
        matid = int(model.skin_matid[sid])
        a = int(model.skin_texcoordadr[sid])
        uv = model.skin_texcoord[a : a + int(n_vertices)]
    else:
        fid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_FLEX, flex_name)
        if px <= 0 or fid < 0 or model.flex_texcoordadr[fid] < 0 or model.flex_matid[fid] < 0:
            return None, None
        matid = int(model.flex_matid[fid])
        a = int(model.flex_texcoordadr[fid]) + int(vert_offset) - int(model.flex_vertadr[fid])
        uv = model.flex_texcoord[a : a + int(n_vertices)]
    tid = int(model.mat_texid[matid, int(mujoco.mjtTextureRole.mjTEXROLE_RGB)])
    if tid < 0 or model.tex_nchannel[tid] < 3:
        return None, None
    w, h, c = int(model.tex_width[tid]), int(model.tex_height[tid]), int(model.tex_nchannel[tid])
    tex = model.tex_data[model.tex_adr[tid] : model.tex_adr[tid] + w * h * c].reshape(h, w, c)
    tex = cv2.resize(np.ascontiguousarray(tex[..., :3]), (int(px), int(px)),
                     interpolation=cv2.INTER_AREA if px < w else cv2.INTER_LINEAR)
    return uv.astype(np.float32), tex
