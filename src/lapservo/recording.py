"""Rerun recording of a closed-loop run: static data once, per-frame data on two timelines.

Entity layout (all 3-D data in world coordinates, metres):
    world/liver              Mesh3D, the deforming liver surface: topology, texture coordinates and
                             texture static; vertex positions and normals every ``mesh_every``-th
                             frame (``[recording] mesh_every``)
    world/arm/<body>         Transform3D per frame: each body of the arm (links, scope) that
                             carries geometry, with its meshes as static children
                             ``world/arm/<body>/<geom>`` (MuJoCo mesh geoms, primitives tessellated)
    world/trocar             Points3D, the remote centre of motion
    world/reference_path     LineStrips3D, planned camera positions gamma(t) (static)
    world/camera_path        LineStrips3D, actual camera positions so far
    world/scope              LineStrips3D, the laparoscope shaft (10 mm thick)
    world/reference_camera   Points3D, the reference camera position gamma(t)
    world/camera             Transform3D (OpenCV axes) + Pinhole: the scope camera and its frustum
    world/camera/image       the rendered image (JPEG), with child point sets:
        .../tracked          tracked vertices (green valid, red invalid)
        .../reference        reference projections IM0(t)
        .../truth            ground-truth projections of the tracked vertices
        .../triangles        triangle outlines coloured by controller weight (blue low, yellow high)
    plots/...                Scalars: view error, pose deviation, twist, RCM error, joints, timings
Timelines: ``frame`` (sequence) and ``sim_time`` (seconds).

Size and durability: the images (JPEG, encoded with OpenCV) and the liver meshes are logged as
they come through a ``ChunkBatcherConfig.LOW_LATENCY()`` stream, so that every finished frame's
image is on disk even if the process is killed (docs/method.md pitfalls). Everything else (the
transforms, point sets, outlines and scalar series) is buffered in memory and written with
``rr.send_columns`` as one chunk per entity every ``flush_every_s`` of simulated time and at
:meth:`RunRecorder.close` (which the loop calls on a normal end, an error, Ctrl-C and SIGTERM):
a SIGKILL loses at most that last stretch of them. Per-frame one-row chunks cost about 1.4 kB
each in the file, which is what made the recordings large. ``rerun rrd merge`` adds a missing
footer if needed. This module is a side channel: no math module imports it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb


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


def _weight_colors(w: np.ndarray) -> np.ndarray:
    """(T,) weights -> (T, 3) uint8 colours, blue (low) to yellow (high), by rank-free scaling."""
    w = np.asarray(w, dtype=float)
    k = int(0.95 * (w.size - 1))
    top = float(np.partition(w, k)[k]) if w.size and w.max() > 0 else 1.0  # ~95th percentile
    u = np.clip(w / max(top, 1e-12), 0.0, 1.0)
    return np.stack([255 * u, 200 * u + 40, 255 * (1 - u)], axis=1).astype(np.uint8)


def _vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(N, 3) float32 unit area-weighted vertex normals (:func:`lapservo.scene.liver.vertex_normals`)."""
    from lapservo.scene.liver import vertex_normals

    return vertex_normals(np.asarray(V, np.float64), F).astype(np.float32)


def encode_jpeg(rgb: np.ndarray, quality: int) -> bytes:
    """(H, W, 3) uint8 RGB -> JPEG bytes (OpenCV's libjpeg-turbo, about 10x faster than
    ``rr.Image(...).compress``; optimised Huffman tables would save 9 % of the bytes at twice
    the encoding time)."""
    import cv2

    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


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
    import mujoco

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


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (4,) unit quaternion x, y, z, w (Rerun's order)."""
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return q[[1, 2, 3, 0]]


def _pose(body_poses: tuple[np.ndarray, np.ndarray], b: int) -> rr.Transform3D:
    xpos, xquat = body_poses
    q = xquat[b]
    return rr.Transform3D(translation=xpos[b], quaternion=rr.Quaternion(xyzw=[q[1], q[2], q[3], q[0]]))


# ----------------------------------------------------------------------------- buffering

_GREEN, _RED = np.array([[40, 220, 40]], np.uint8), np.array([[230, 40, 40]], np.uint8)


@dataclass
class _Rows:
    """Rows of one entity waiting for :meth:`RunRecorder.flush`: (frame, sim time, payload)."""

    frames: list[int] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    rows: list = field(default_factory=list)

    def add(self, index: int, t_s: float, row) -> None:
        self.frames.append(index)
        self.times.append(t_s)
        self.rows.append(row)


def _columns(kind: str, rows: list):
    """The archetype columns of a buffered entity's rows."""
    if kind == "scalar":
        return rr.Scalars.columns(scalars=np.asarray(rows, dtype=float))
    if kind == "pose":  # (position, quaternion xyzw)
        return rr.Transform3D.columns(translation=np.array([r[0] for r in rows], np.float32),
                                      quaternion=np.array([r[1] for r in rows], np.float32))
    if kind == "points2d":  # (uv, colors or None)
        lens = [len(r[0]) for r in rows]
        pos = np.concatenate([r[0] for r in rows]).astype(np.float32)
        if rows[0][1] is None:
            return rr.Points2D.columns(positions=pos).partition(lens)
        cols = np.concatenate([r[1] for r in rows])
        return rr.Points2D.columns(positions=pos, colors=cols).partition(lens)
    if kind == "strips2d":  # (strips (S, k, 2), colors (S, 3)); one array: rerun's fast path
        lens = [len(r[0]) for r in rows]
        strips = np.concatenate([r[0] for r in rows]).astype(np.float32)
        cols = np.concatenate([r[1] for r in rows])
        return rr.LineStrips2D.columns(strips=strips, colors=cols).partition(lens)
    if kind == "strip3d":  # one strip per row
        return rr.LineStrips3D.columns(strips=[np.asarray(r, np.float32) for r in rows])
    if kind == "point3d":  # one point per row
        return rr.Points3D.columns(positions=np.array(rows, np.float32))
    raise ValueError(kind)


class RunRecorder:
    """Writes one run to ``path`` (``.rrd``).

    Args:
        path: output file.
        recording_id: stable id (e.g. scene name + seed) so reruns are comparable.
        jpeg_quality: image compression (1-100).
        flush_every_s: the buffered per-frame entities (everything but the images and the liver
            mesh) are written every this much simulated time (0: every frame), and at
            :meth:`close`.
        mesh_every: the liver mesh every this many frames, its rigid motion in between.
    """

    def __init__(
        self,
        path: Path,
        recording_id: str,
        jpeg_quality: int = 60,
        flush_every_s: float = 1.0,
        mesh_every: int = 1,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(
            "lapservo",
            recording_id=recording_id,
            batcher_config=rr.ChunkBatcherConfig.LOW_LATENCY(),
        )
        self.rec.set_log_time_enabled(False)  # wall-clock stamps: 8 B a row and a column a chunk
        self.rec.save(str(self.path))  # the layout comes with log_static (blueprint())
        self.jpeg_quality = int(jpeg_quality)
        self.flush_every_s = float(flush_every_s)
        self.mesh_every = max(1, int(mesh_every))
        self._mesh: tuple[np.ndarray, np.ndarray] | None = None
        self._mesh_index, self._fit_step = 0, 1
        self._cam_path = np.empty((0, 3), np.float32)
        self._n_path = 0
        self._buf: dict[str, tuple[str, _Rows]] = {}
        self._next_flush: float | None = None
        self._liver_faces: np.ndarray | None = None
        self._arm: list[ArmPart] = []

    # ------------------------------------------------------------------ static

    def log_static(
        self,
        liver_faces: np.ndarray,
        trocar_world: np.ndarray,
        reference_positions: np.ndarray,
        width: int,
        height: int,
        f_px: float,
        liver_texcoords: np.ndarray | None = None,
        liver_texture: np.ndarray | None = None,
        liver_center: np.ndarray | None = None,
    ) -> None:
        """Topology (with texture coordinates and an (h, w, 3) uint8 texture when given), the
        trocar, the planned camera path and the intrinsics (once). ``liver_center``: the 3-D
        view then opens on the trocar and the liver, from the side, the arm in view."""
        r = self.rec
        eye = None
        if liver_center is not None:
            target = (np.asarray(trocar_world, float) + np.asarray(liver_center, float)) / 2
            eye = (target + [0.8, -0.95, 0.45], target + [-0.1, 0.0, 0.18])
        r.send_blueprint(blueprint(eye))
        self._liver_faces = np.asarray(liver_faces, dtype=np.uint32)
        textured = liver_texcoords is not None and liver_texture is not None
        r.log(
            "world/liver",
            rr.Mesh3D.from_fields(
                triangle_indices=self._liver_faces,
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

    def log_arm(
        self, parts: list[ArmPart], body_poses: tuple[np.ndarray, np.ndarray] | None = None
    ) -> None:
        """The arm's link meshes (static, body frame, :func:`arm_parts`). The poses of the
        bodies welded to the world are logged here once (from ``body_poses``, (xpos, xquat
        w-first) of the model's bodies), the others per frame through
        ``log_frame(body_poses=...)``."""
        self._arm = [p for p in parts if not (p.fixed and body_poses is not None)]
        for p in parts:
            if p.fixed and body_poses is not None:
                self.rec.log(f"world/arm/{p.name}", _pose(body_poses, p.body_id), static=True)
            for gname, V, F, rgba in p.meshes:
                self.rec.log(
                    f"world/arm/{p.name}/{gname}",
                    rr.Mesh3D(vertex_positions=V, triangle_indices=F,
                              vertex_normals=_vertex_normals(V, F), albedo_factor=rgba),
                    static=True,
                )

    # ------------------------------------------------------------------ per frame

    def _add(self, entity: str, kind: str, index: int, t_s: float, row) -> None:
        entry = self._buf.get(entity)
        if entry is None:
            entry = self._buf[entity] = (kind, _Rows())
        entry[1].add(index, t_s, row)

    def _log_liver(self, index: int, t_s: float, V: np.ndarray) -> None:
        """Every ``mesh_every``-th frame the mesh itself (world positions and normals, with an
        identity transform, one chunk, as it comes); in between only the rigid motion that best
        maps that mesh onto the current vertices (least squares, Kabsch, on about 300 of them:
        as close as on all), buffered: the breathing moves the organ at every frame, its shape
        updates at the mesh rate (demo: 0.6 mm rms between meshes 30 frames apart, 2.7 mm
        with the mesh held still)."""
        if self._mesh is None or index - self._mesh_index >= self.mesh_every:
            V32 = np.asarray(V, dtype=np.float32)
            N = _vertex_normals(V32, self._liver_faces) if self._liver_faces is not None else None
            self.rec.log(
                "world/liver",
                rr.Mesh3D.from_fields(vertex_positions=V32, vertex_normals=N),
                rr.Transform3D(translation=np.zeros(3, np.float32), mat3x3=np.eye(3, dtype=np.float32)),
            )
            self._fit_step = max(1, len(V) // 300)
            P = np.asarray(V[:: self._fit_step], dtype=np.float64)
            c = P.mean(axis=0)
            self._mesh, self._mesh_index = (P - c, c), index
            return
        P, cp = self._mesh
        W = np.asarray(V[:: self._fit_step], dtype=np.float64)
        cv = W.mean(axis=0)
        U, _, Wt = np.linalg.svd(P.T @ (W - cv))
        D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Wt.T @ U.T))])
        R = Wt.T @ D @ U.T
        self._add("world/liver", "pose", index, t_s, (cv - R @ cp, _quat_xyzw(R)))

    def log_frame(
        self,
        index: int,
        t_s: float,
        liver_vertices_world: np.ndarray | None,
        T_world_cam: np.ndarray,
        rgb: np.ndarray | None,
        uv_tracked: np.ndarray | None,
        valid: np.ndarray | None,
        uv_reference: np.ndarray | None,
        uv_truth: np.ndarray | None,
        tri_uv: np.ndarray | None,
        tri_weights: np.ndarray | None,
        scalars: dict[str, float],
        shaft_world: np.ndarray | None = None,
        T_world_ref: np.ndarray | None = None,
        body_poses: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """One camera frame. ``liver_vertices_world``: the liver's current vertices (the mesh is
        logged every ``mesh_every``-th frame, its rigid motion in between; None: neither).
        ``rgb`` None: no image; ``uv_tracked`` (and the other 2-D overlays) None: no overlays
        this frame (the viewer keeps showing the last ones). ``scalars`` maps 'group/name' ->
        value, or a group name -> list of values (one entity, several series), under plots/;
        ``shaft_world`` (2, 3) is the scope shaft (tip, back end); ``T_world_ref`` the reference
        camera pose gamma(t); ``body_poses`` (xpos (B, 3), xquat (B, 4) w-first) of the model's
        bodies at this frame, for the arm parts of :meth:`log_arm`."""
        r = self.rec
        index, t_s = int(index), float(t_s)
        r.set_time("frame", sequence=index)
        r.set_time("sim_time", duration=t_s)
        if liver_vertices_world is not None:
            self._log_liver(index, t_s, liver_vertices_world)
        if rgb is not None:  # the media type is static (log_static)
            r.log("world/camera/image",
                  rr.EncodedImage.from_fields(blob=encode_jpeg(rgb, self.jpeg_quality)))
        T = np.asarray(T_world_cam)
        self._add("world/camera", "pose", index, t_s, (T[:3, 3].copy(), _quat_xyzw(T[:3, :3])))
        if self._n_path == len(self._cam_path):  # grown by doubling; each row is a copy
            self._cam_path = np.resize(self._cam_path, (max(64, 2 * self._n_path), 3))
        self._cam_path[self._n_path] = T[:3, 3]
        self._n_path += 1
        if self._n_path > 1:
            self._add("world/camera_path", "strip3d", index, t_s,
                      self._cam_path[: self._n_path].copy())
        if shaft_world is not None:
            self._add("world/scope", "strip3d", index, t_s, np.asarray(shaft_world))
        if T_world_ref is not None:
            self._add("world/reference_camera", "point3d", index, t_s, T_world_ref[:3, 3])
        if body_poses is not None:
            xpos, xquat = body_poses
            for p in self._arm:
                q = xquat[p.body_id]
                self._add(f"world/arm/{p.name}", "pose", index, t_s,
                          (xpos[p.body_id].copy(), (q[1], q[2], q[3], q[0])))
        if uv_tracked is not None:
            valid = np.asarray(valid, dtype=bool)
            colors = np.where(valid[:, None], _GREEN, _RED).astype(np.uint8)
            self._add("world/camera/image/tracked", "points2d", index, t_s,
                      (np.asarray(uv_tracked, np.float32), colors))
        if uv_reference is not None:
            self._add("world/camera/image/reference", "points2d", index, t_s,
                      (np.asarray(uv_reference, np.float32), None))
        if uv_truth is not None:
            self._add("world/camera/image/truth", "points2d", index, t_s,
                      (np.asarray(uv_truth, np.float32), None))
        if tri_uv is not None and len(tri_uv):
            strips = np.concatenate([tri_uv, tri_uv[:, :1]], axis=1).astype(np.float32)
            self._add("world/camera/image/triangles", "strips2d", index, t_s,
                      (strips, _weight_colors(tri_weights)))
        for name, value in scalars.items():
            if np.ndim(value):  # a group of series on one entity (names set by log_series_names)
                self._add(f"plots/{name}", "scalar", index, t_s, np.asarray(value, dtype=float))
            elif value is not None and np.isfinite(value):
                self._add(f"plots/{name}", "scalar", index, t_s, float(value))
        if self._next_flush is None:
            self._next_flush = t_s + self.flush_every_s
        if t_s >= self._next_flush - 1e-9:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows: one chunk per entity (``rr.send_columns``)."""
        buf, self._buf = self._buf, {}
        indexes: dict[tuple, list] = {}  # most entities share the same frames: one time column
        for entity, (kind, rows) in buf.items():
            key = tuple(rows.frames)
            if key not in indexes:
                indexes[key] = [
                    rr.TimeColumn("frame", sequence=np.array(rows.frames, np.int64)),
                    rr.TimeColumn("sim_time", duration=np.array(rows.times, np.float64)),
                ]
            self.rec.send_columns(entity, indexes=indexes[key], columns=_columns(kind, rows.rows))
        if self._next_flush is not None:
            self._next_flush += self.flush_every_s

    def log_text(self, entity: str, text: str, markdown: bool = False) -> None:
        """A static text document (e.g. the resolved configuration, the versions) at ``entity``."""
        media = rr.MediaType.MARKDOWN if markdown else rr.MediaType.TEXT
        self.rec.log(entity, rr.TextDocument(text, media_type=media), static=True)

    def log_series_names(self, groups: dict[str, list[str]]) -> None:
        """Static legend names of grouped scalar series (``scalars`` entries that are lists)."""
        for name, labels in groups.items():
            self.rec.log(f"plots/{name}", rr.SeriesLines(names=list(labels)), static=True)

    def close(self) -> None:
        """Write the buffered rows, flush and finish the file (writes the footer)."""
        try:
            self.flush()
        finally:
            self.rec.flush()
            self.rec.disconnect()


def read_entities(path: Path) -> dict[str, int]:
    """Entity path -> number of chunks in a recording (a reader for tests and checks)."""
    from rerun.chunk import RrdReader

    counts: dict[str, int] = {}
    for ch in RrdReader(Path(path)).stream():
        counts[ch.entity_path] = counts.get(ch.entity_path, 0) + 1
    return counts


def read_rows(path: Path) -> dict[str, int]:
    """Entity path -> number of temporal rows in a recording (frames logged, whatever the
    chunking)."""
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for ch in RrdReader(Path(path)).stream():
        if not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    return rows


def liver_texture(model, vert_offset: int, n_vertices: int, px: int, flex_name: str = "liver",
                  skin_name: str | None = None):
    """(texcoords (N, 2), texture (px, px, 3) uint8) of the liver flex from the compiled model
    (``flex_texcoord``, the RGB texture of its material), the texture resized to ``px``;
    (None, None) when ``px`` is 0 or the flex has no texture. MuJoCo's texture coordinates
    already have Rerun's convention (origin at the top-left, first texture row at v = 0).
    ``skin_name``: read a decoupled liver's skin (``skin_texcoord``) instead of the flex."""
    import cv2
    import mujoco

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
