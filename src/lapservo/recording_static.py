"""The static part of a run's Rerun recording: the blueprint, the liver's topology and texture,
the arm's link meshes, the trocar, the planned path and the intrinsics, logged once
(:class:`lapservo.recording.RunRecorder` writes the per-frame data)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np
import rerun as rr

from lapservo.recording_blueprint import blueprint_of_layout
from lapservo.recording_instruments import log_trocar
from lapservo.recording_style import (
    ERROR_ARROW,
    ESTIMATE_ROI,
    REFERENCE,
    TRUTH,
    annotation_context,
)
from lapservo.scene.liver import vertex_normals


def _vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(N, 3) float32 unit area-weighted vertex normals (:func:`lapservo.scene.liver.vertex_normals`)."""
    return vertex_normals(np.asarray(V, np.float64), F).astype(np.float32)


def view_eyes(trocar: np.ndarray, tip: np.ndarray | None, liver_center: np.ndarray | None
              ) -> tuple[tuple | None, tuple | None]:
    """(position, look target) of the overview (about 0.45 m from the midpoint of the scope's
    tip and the liver, from the side and above) and of the close view (just inside the wall,
    5 cm beside the shaft, looking past the tip at the liver); None where the tip or the liver
    is not known (world, m)."""
    if tip is None or liver_center is None:
        return None, None
    liver = np.asarray(liver_center, float)
    target = (tip + liver) / 2
    side = np.array([0.62, -0.70, 0.36])
    eye = (target + 0.45 * side / np.linalg.norm(side), target)
    back = (trocar - tip) / max(float(np.linalg.norm(trocar - tip)), 1e-9)
    side = np.cross(back, [0.0, 0.0, 1.0])
    side = side / max(float(np.linalg.norm(side)), 1e-9)
    # inside the wall, beside the shaft: the scope's tip, its frustum and the ROI ahead
    close = (trocar - 0.3 * (trocar - tip) + 0.05 * side + np.array([0.0, 0.0, 0.01]),
             (tip + liver) / 2)
    return eye, close


def send_layout(rec: rr.RecordingStream, layout: dict, with_blueprint: bool = True) -> None:
    """The layout's inputs (eyes, image size, estimate panel, plot ranges) as the static
    document ``run/layout``, and (``with_blueprint``) the viewer's layout made of them
    (:func:`lapservo.recording_blueprint.blueprint_of_layout`). A blueprint costs about 200 kB
    in the file (74 chunks): a run sends it once, when it closes (:meth:`RunRecorder.close`,
    with the plots' ranges); a recording cut by SIGKILL opens in the viewer's own layout,
    and scripts/screenshot_recording.py rebuilds it from the document."""
    if with_blueprint:
        rec.send_blueprint(blueprint_of_layout(layout))
    rec.log("run/layout", rr.TextDocument(json.dumps(layout, default=np.ndarray.tolist)),
            static=True)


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
    with_estimate: bool = False,
    image_plane_m: float = 0.02,
) -> tuple[np.ndarray, dict]:
    """The static entities of :meth:`lapservo.recording.RunRecorder.log_static` on ``rec``;
    returns the liver's faces (uint32) for the per-frame normals and the layout's inputs
    (:func:`send_layout`)."""
    r = rec
    trocar = np.asarray(trocar_world, float)
    tip = np.asarray(reference_positions[0], float) if len(reference_positions) else None
    eyes = view_eyes(trocar, tip, liver_center)
    layout = {"eye": eyes[0], "eye_close": eyes[1], "image_size": [int(width), int(height)],
              "with_estimate": bool(with_estimate)}
    send_layout(r, layout, with_blueprint=False)  # the blueprint: when the recording closes
    r.log("world", annotation_context(), static=True)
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
    log_trocar(r, trocar, None if tip is None else trocar - tip)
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
            image_plane_distance=float(image_plane_m),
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
    # the scope image's marks: their classes (the legend), sizes and drawing order; the truth
    # under the tracked points and larger, so that both show
    img = "world/camera/image"
    r.log(f"{img}/tracked", rr.Points2D.from_fields(radii=1.5, draw_order=40.0), static=True)
    r.log(f"{img}/reference", rr.Points2D.from_fields(class_ids=[REFERENCE], radii=1.2,
                                                      draw_order=35.0), static=True)
    r.log(f"{img}/truth", rr.Points2D.from_fields(class_ids=[TRUTH], radii=2.6, draw_order=30.0),
          static=True)
    r.log(f"{img}/triangles", rr.LineStrips2D.from_fields(radii=0.5, draw_order=20.0), static=True)
    r.log(f"{img}/roi", rr.LineStrips2D.from_fields(radii=1.0, draw_order=25.0, show_labels=False),
          static=True)
    r.log(f"{img}/roi_error", rr.Arrows2D.from_fields(class_ids=[ERROR_ARROW], radii=0.6,
                                                      draw_order=45.0), static=True)
    if with_estimate:
        r.log("world/estimate", rr.Points3D.from_fields(radii=0.0011), static=True)
        r.log(f"{img}/estimate_roi", rr.Points2D.from_fields(class_ids=[ESTIMATE_ROI], radii=1.0,
                                                             draw_order=38.0), static=True)
    r.log("world/liver/points", rr.Points3D.from_fields(radii=0.0013), static=True)
    return faces, layout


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
    laparoscope included), from the compiled model (:func:`body_parts`)."""

    def name_of(bname: str) -> str | None:
        if not bname.startswith(prefix):
            return None
        return bname[len(prefix):].strip("/").replace("/", "_") or "mount"

    return body_parts(model, name_of, len(prefix))


def _sphere(n: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """A unit UV sphere: (V, F)."""
    th, ph = np.meshgrid(np.linspace(0, np.pi, n + 1), np.linspace(0, 2 * np.pi, 2 * n,
                                                                    endpoint=False), indexing="ij")
    V = np.c_[(np.sin(th) * np.cos(ph)).ravel(), (np.sin(th) * np.sin(ph)).ravel(),
              np.cos(th).ravel()]
    m = 2 * n
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    a, b = i * m + j, i * m + (j + 1) % m
    c, d = a + m, b + m
    F = np.r_[np.c_[a.ravel(), c.ravel(), b.ravel()], np.c_[b.ravel(), c.ravel(), d.ravel()]]
    return V, F


def _geom_mesh(model, g: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(V, F) of geom ``g`` in its own frame: mesh geoms (``mesh_vert``, ``mesh_face`` through
    ``geom_dataid``), cylinders, capsules (as cylinders), boxes and ellipsoids; None: other."""
    import mujoco  # MuJoCo: only when the static scene is logged

    T = mujoco.mjtGeom
    typ, size = int(model.geom_type[g]), model.geom_size[g]
    if typ == T.mjGEOM_MESH:
        mid = int(model.geom_dataid[g])
        va, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        fa, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        return model.mesh_vert[va : va + nv].astype(float), model.mesh_face[fa : fa + nf]
    if typ in (T.mjGEOM_CYLINDER, T.mjGEOM_CAPSULE):
        return _cylinder(size[0], size[1] + (size[0] if typ == T.mjGEOM_CAPSULE else 0.0))
    if typ == T.mjGEOM_BOX:
        return _box(size[:3])
    if typ == T.mjGEOM_ELLIPSOID:
        V, F = _sphere()
        return V * size[:3], F
    return None


def body_parts(model, name_of, geom_prefix_len: int = 0) -> list[ArmPart]:
    """Geometry of the bodies ``name_of(body name)`` names (None: skipped), each geom baked
    into its body's frame with the geom's pose; colours from the geom's material (else its
    rgba); invisible geoms (alpha 0) left out. ``geom_prefix_len``: characters cut from the
    geoms' names (an attach prefix)."""
    import mujoco  # MuJoCo: only when the static scene is logged

    parts: dict[int, ArmPart] = {}
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        name = name_of(model.body(b).name)
        mesh = None if name is None else _geom_mesh(model, g)
        if mesh is None:
            continue
        V, F = mesh
        rgba = model.mat_rgba[model.geom_matid[g]] if model.geom_matid[g] >= 0 else model.geom_rgba[g]
        if rgba[3] <= 0:
            continue
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, model.geom_quat[g])
        Vb = (V @ R.reshape(3, 3).T + model.geom_pos[g]).astype(np.float32)
        part = parts.setdefault(b, ArmPart(name, b, [], fixed=int(model.body_weldid[b]) == 0))
        gname = model.geom(g).name[geom_prefix_len:].replace("/", "_") or f"geom{g}"
        part.meshes.append((gname, Vb, np.asarray(F, np.uint32),
                            np.round(np.asarray(rgba) * 255).astype(np.uint8)))
        part.geom_ids.append(g)
    return list(parts.values())


def instrument_parts(model) -> list:
    """The instruments' :class:`lapservo.recording_static.ArmPart` list (the paddle ``probe``,
    the ``occluder_<i>`` shafts), named by their body."""

    def name_of(bname: str) -> str | None:
        return bname if bname == "probe" or bname.startswith("occluder_") else None

    return body_parts(model, name_of)


def _pose(body_poses: tuple[np.ndarray, np.ndarray], b: int) -> rr.Transform3D:
    xpos, xquat = body_poses
    q = xquat[b]
    return rr.Transform3D(translation=xpos[b], quaternion=rr.Quaternion(xyzw=[q[1], q[2], q[3], q[0]]))



def log_arm_meshes(rec: rr.RecordingStream, parts: list[ArmPart],
                   body_poses: tuple[np.ndarray, np.ndarray] | None = None,
                   root: str = "world/arm") -> None:
    """The arm's link meshes (static, body frame) and the poses of the bodies welded to the
    world (once, from ``body_poses``) on ``rec`` (:meth:`lapservo.recording.RunRecorder.log_arm`)."""
    for p in parts:
        if p.fixed and body_poses is not None:
            rec.log(f"{root}/{p.name}", _pose(body_poses, p.body_id), static=True)
        for gname, V, F, rgba in p.meshes:
            rec.log(
                f"{root}/{p.name}/{gname}",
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
