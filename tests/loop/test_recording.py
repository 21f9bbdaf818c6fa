"""The lean recording: batched per-frame entities (one chunk per entity and flush), images and
meshes as they come, what a SIGKILL loses, the liver's rigid motion between meshes, the arm's
link meshes from the compiled model, and a run's recording as the viewer gets it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from lapservo.recording import PATH_EVERY, RunRecorder, read_entities, read_rows  # noqa: E402

RERUN = Path(sys.executable).with_name("rerun")
DT = 1 / 30


def _batches(path: Path) -> dict[str, list]:
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for ch in RrdReader(Path(path)).stream():
        out.setdefault(ch.entity_path, []).append((ch.is_static, ch.to_record_batch()))
    return out


def _column(batches, name: str) -> list:
    """Rows of one component over an entity's temporal chunks, in frame order."""
    rows = []
    for static, rb in batches:
        if not static and name in rb.schema.names:
            frames = rb.column("frame").to_pylist()
            rows += list(zip(frames, rb.column(name).to_pylist(), strict=True))
    return [v for _, v in sorted(rows, key=lambda r: r[0])]


def _mesh(n: int = 6):
    """A small closed mesh (octahedron) and its faces."""
    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float) * 0.05
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5],
                  [0, 3, 5]], np.uint32)
    return V[:n], F


def _frame_args(k: int, V: np.ndarray, rng, image: bool = True):
    uv = rng.uniform(0, 300, (20, 2))
    T = np.eye(4)
    T[:3, 3] = [0.01 * k, 0.0, 0.3]
    return dict(
        index=k, t_s=k * DT, liver_vertices_world=V, T_world_cam=T,
        rgb=rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) if image else None,
        uv_tracked=uv, valid=np.arange(20) % 5 > 0, uv_reference=uv + 1, uv_truth=uv + 0.1,
        tri_uv=uv[np.array([[0, 1, 2], [2, 3, 4]])], tri_weights=np.array([1.0, 2.0]),
        scalars={"a/x": float(k), "b": float("nan"), "g": [k, 2 * k]},
        shaft_world=np.array([[0, 0, 0.3], [0, 0, 0.6]]), T_world_ref=T,
    )


def test_batched_entities_one_chunk_per_flush_and_verify_clean(tmp_path):
    path = tmp_path / "r.rrd"
    V, F = _mesh()
    rec = RunRecorder(path, "t", jpeg_quality=50, flush_every_s=0.5, mesh_every=10)
    rec.log_static(F, np.zeros(3), np.zeros((3, 3)), 64, 48, 50.0)
    rng = np.random.default_rng(0)
    n = 40
    for k in range(n):
        rec.log_frame(**_frame_args(k, V, rng))
    rec.close()
    rows, chunks, path_ = read_rows(path), read_entities(path), path
    assert rows["/world/camera/image"] == n
    # 40 frames at 1/30 s, flushed every 0.5 s (15 frames) and at close: 3 chunks each
    for e in ("/plots/a/x", "/plots/g", "/world/camera", "/world/camera/image/tracked",
              "/world/camera/image/triangles", "/world/scope"):
        assert chunks[e] <= 4, (e, chunks[e])
        assert rows[e] == n, (e, rows[e])
    # the camera path (each row the whole path so far) every PATH_EVERY-th frame and at the end
    assert rows["/world/camera_path"] == len(range(PATH_EVERY, n, PATH_EVERY)) + 1
    strips = _column(_batches(path_)["/world/camera_path"], "LineStrips3D:strips")
    assert len(strips[-1][0]) == n  # the last row: every camera position
    assert "/plots/b" not in rows  # a non-finite value is not logged
    assert rows["/world/liver"] == n  # 4 meshes (with an identity pose) + 36 rigid poses
    b = _batches(path)["/world/liver"]
    assert len(_column(b, "Mesh3D:vertex_positions")) == 4
    assert len(_column(b, "Mesh3D:vertex_normals")) == 4
    v = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True,
                       timeout=120)
    assert v.returncode == 0, v.stdout + v.stderr


def test_liver_rigid_motion_between_meshes(tmp_path):
    """Between two meshes the liver entity gets the rigid motion that maps the last mesh onto
    the current vertices: exact for a rigid motion."""
    from scipy.spatial.transform import Rotation

    path = tmp_path / "r.rrd"
    rng = np.random.default_rng(1)
    V0 = rng.normal(size=(50, 3)) * 0.05
    F = np.array([[0, 1, 2]], np.uint32)
    rec = RunRecorder(path, "t", flush_every_s=1.0, mesh_every=100)
    rec.log_static(F, np.zeros(3), np.zeros((3, 3)), 64, 48, 50.0)
    motions = []
    for k in range(8):
        R = Rotation.from_rotvec([0.02 * k, -0.01 * k, 0.03 * k])
        t = np.array([0.001 * k, 0.002, -0.003 * k])
        motions.append((R, t))
        rec.log_frame(**_frame_args(k, R.apply(V0) + t, rng, image=False))
    rec.close()
    b = _batches(path)["/world/liver"]
    trans = _column(b, "Transform3D:translation")
    quats = _column(b, "Transform3D:quaternion")
    # frame 0: the mesh with an identity pose (translation, mat3x3); then 7 rigid poses
    assert len(trans) == 8 and len(quats) == 7 and np.allclose(np.ravel(trans[0]), 0)
    t0 = motions[0][1]  # the mesh is the world vertices of frame 0 (V0 + t0)
    for (R, t), tr, q in zip(motions[1:], trans[1:], quats, strict=True):
        np.testing.assert_allclose(np.ravel(tr), t - R.apply(t0), atol=1e-6)
        d = Rotation.from_quat(np.ravel(q)) * R.inv()
        assert d.magnitude() < 1e-5


_KILL = r"""
import sys, time
import numpy as np
sys.path.insert(0, sys.argv[2])
from tests.loop.test_recording import _frame_args, _mesh
from lapservo.recording import RunRecorder
V, F = _mesh()
rec = RunRecorder(sys.argv[1], "k", flush_every_s=0.5, mesh_every=10)
rec.log_static(F, np.zeros(3), np.zeros((3, 3)), 64, 48, 50.0)
rng = np.random.default_rng(0)
for k in range(100000):
    rec.log_frame(**_frame_args(k, V, rng))
    time.sleep(0.02)
    print(k, flush=True)
"""


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_a_sigkill_loses_only_the_unflushed_stretch(tmp_path):
    path = tmp_path / "k.rrd"
    root = str(Path(__file__).resolve().parents[2])
    p = subprocess.Popen([sys.executable, "-c", _KILL, str(path), root], stdout=subprocess.PIPE,
                         text=True)
    last = -1
    try:
        deadline = time.time() + 120
        while last < 40 and time.time() < deadline:
            line = p.stdout.readline()
            assert line, "the writer ended before it could be killed"
            last = int(line)
        time.sleep(0.05)  # the file sink's thread writes what was sent
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    assert last >= 40
    rows = read_rows(path)
    assert rows["/world/camera/image"] >= last + 1  # images go out as they come
    # the buffered entities lose at most the frames since the last flush (0.5 s = 15 frames)
    assert last + 1 - 16 <= rows["/plots/a/x"] <= last + 1


@pytest.mark.slow
def test_arm_parts_are_the_model_geoms_in_their_bodies():
    import mujoco

    from lapservo.config import config_from_dict
    from lapservo.recording import arm_parts, liver_texture
    from lapservo.scene import build_scene

    sc = build_scene(config_from_dict({"name": "t", "liver": {"target_vertices": 600}},
                                      "<test>", ".", []))
    sc.reset()
    m, d = sc.model, sc.data
    parts = arm_parts(m, sc.arm.prefix)
    names = {p.name for p in parts}
    assert {"b_1", "b_2", "b_3", "b_4", "b_5", "laparoscope_scope"} <= names
    assert {p.name for p in parts if p.fixed} == {"mount", "b_base"}
    n_mesh = 0
    for p in parts:
        R, t = d.xmat[p.body_id].reshape(3, 3), d.xpos[p.body_id]
        for (_gname, Vb, F, rgba), g in zip(p.meshes, p.geom_ids, strict=True):
            assert m.geom_bodyid[g] == p.body_id and F.max() < len(Vb) and rgba.shape == (4,)
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                n_mesh += 1
                mid = m.geom_dataid[g]
                Vm = m.mesh_vert[m.mesh_vertadr[mid] : m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
                want = Vm @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g]
                np.testing.assert_allclose(Vb @ R.T + t, want, atol=1e-6)
    assert n_mesh >= 6
    uv, tex = liver_texture(m, sc.vert_offset, sc.liver.n_vertices, 128)
    assert tex.shape == (128, 128, 3) and tex.dtype == np.uint8
    # MuJoCo's texture coordinates: the liver's own (u, 1 - v), Rerun's top-left origin
    np.testing.assert_allclose(uv, np.c_[sc.liver.uv[:, 0], 1 - sc.liver.uv[:, 1]], atol=1e-5)
    assert liver_texture(m, sc.vert_offset, sc.liver.n_vertices, 0) == (None, None)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from lapservo.loop import run_closed_loop
    from tests.loop.conftest import make_cfg

    out = tmp_path_factory.mktemp("rec")
    cfg = make_cfg(1.5, "recording.enabled=true", "recording.mesh_every=10",
                   "recording.overlay_every=2")
    res = run_closed_loop(cfg, out)
    assert res.completed
    return out, res.frames


def test_a_runs_recording_has_the_arm_the_textured_shaded_liver_and_every_entity(run_dir):
    out, n = run_dir
    path = out / "recording.rrd"
    v = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True,
                       timeout=120)
    assert v.returncode == 0, v.stdout + v.stderr
    rows, chunks, b = read_rows(path), read_entities(path), _batches(path)
    assert "/world/scope" not in rows  # the arm's laparoscope mesh draws the shaft
    for e in ("/world/camera", "/world/reference_camera",
              "/world/arm/b_1", "/world/arm/laparoscope_scope", "/plots/rcm_error_mm",
              "/plots/twist_mm_s", "/world/camera/image", "/plots/scenario_mm"):
        assert rows[e] == n, (e, rows.get(e))
    assert rows["/plots/timing_ms"] == rows["/plots/joints_rad"] == (n + 2) // 3  # diagnostics
    for e in ("/world/camera/image/tracked", "/world/camera/image/reference",
              "/world/camera/image/truth", "/world/camera/image/triangles"):
        assert rows[e] == (n + 1) // 2, (e, rows.get(e))
    assert chunks["/plots/rcm_error_mm"] <= 3  # 1.5 s flushed every second and at the end
    assert "/world/arm/mount" not in rows  # welded to the world: static
    # the arm's meshes, static with normals
    for e in ("/world/arm/b_2/link_2", "/world/arm/laparoscope_scope/laparoscope_shaft"):
        static = [rb for s, rb in b[e] if s]
        assert static and "Mesh3D:vertex_normals" in static[0].schema.names
    # the liver: static topology, texture coordinates and texture; meshes with normals
    names = {nm for s, rb in b["/world/liver"] if s for nm in rb.schema.names}
    assert {"Mesh3D:triangle_indices", "Mesh3D:vertex_texcoords",
            "Mesh3D:albedo_texture_buffer"} <= names
    assert len(_column(b["/world/liver"], "Mesh3D:vertex_normals")) == (n + 9) // 10
    assert rows["/world/liver"] == n
