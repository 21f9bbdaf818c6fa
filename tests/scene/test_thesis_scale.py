"""The thesis-scale liver with a decoupled soft body (``[liver] physics_vertices``,
scenes/thesis_liver.toml): the rendered and tracked 12,226-vertex surface follows the same
trilinear field as the 1500-vertex physics surface, exactly; the deformation is the one of the
soft body built on the full surface; the rendered image is the same."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from lapservo.config import ConfigError, load_config
from lapservo.resources import scene_path
from lapservo.scene import build_scene, volume
from lapservo.scene.liver_flex import SURFACE_SKIN_NAME


@pytest.fixture(scope="module")
def scenes():
    """(full: the soft body on all 12,226 vertices, decoupled: on 1500), both thesis-scale."""
    full = build_scene(load_config(scene_path("thesis_liver"), ["liver.physics_vertices=0"]))
    dec = build_scene(load_config(scene_path("thesis_liver")))
    return full, dec


def _displace_nodes(sc, seed=1):
    """Move every free trilinear node by a few mm (the same for both scenes)."""
    for b in sc.handles.node_body_ids:
        j = sc.model.body_jntadr[b]
        for k in range(sc.model.body_jntnum[b]):
            sc.data.qpos[sc.model.jnt_qposadr[j + k]] = 0.003 * np.sin(7.0 * b + k + seed)
    mujoco.mj_forward(sc.model, sc.data)


@pytest.mark.slow
def test_thesis_scene_sizes(scenes):
    full, dec = scenes
    assert dec.liver.n_vertices == full.liver.n_vertices == 12226
    assert dec.liver.n_faces >= 24_000
    assert dec.physics_liver.n_vertices == 1500 and full.physics_liver is full.liver_local
    sid = mujoco.mj_name2id(dec.model, mujoco.mjtObj.mjOBJ_SKIN, SURFACE_SKIN_NAME)
    assert dec.model.skin_vertnum[sid] == 12226 and dec.model.skin_facenum[sid] == dec.liver.n_faces
    assert dec.model.nflexvert == 1501  # the physics flex: origin + 1500 surface vertices
    assert dec.model.nq == full.model.nq  # the same nodes, the same state layout


def test_trilinear_weights_reproduce_points_and_sum_to_one():
    rng = np.random.default_rng(0)
    lo, hi = np.array([-1.0, -2.0, 0.0]), np.array([1.0, 1.0, 0.5])
    P = lo + rng.uniform(-0.1, 1.1, (500, 3)) * (hi - lo)  # some outside: extrapolated
    ids, w = volume.trilinear_weights(P, lo, hi, (3, 3, 2))
    cc = np.array([3, 3, 2])
    g = np.stack(np.meshgrid(*[np.arange(c + 1) for c in cc], indexing="ij"), -1).reshape(-1, 3)
    nodes = lo + g / cc * (hi - lo)  # linear ids: z fastest, then y, x
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ijk->ik", w, nodes[ids]), P, atol=1e-12)


@pytest.mark.slow
def test_surface_follows_the_same_field_as_the_full_flex(scenes):
    """Same node positions -> the same 12,226 vertices as MuJoCo's own flex interpolation."""
    full, dec = scenes
    for sc in (full, dec):
        _displace_nodes(sc)
    X_full = full.liver_surface_vertices_world()
    X_dec = dec.liver_surface_vertices_world()
    assert np.abs(X_full - full.liver.vertices).max() > 2e-3  # it did move
    assert np.abs(X_full - X_dec).max() < 1e-8
    # the drivers' vertex-node weights: the same as the flex's (finite differences there)
    np.testing.assert_array_equal(full.handles.node_body_ids, dec.handles.node_body_ids)
    np.testing.assert_allclose(full.handles.vertex_node_weights, dec.handles.vertex_node_weights,
                               atol=1e-6)
    # the rendered skin shows the same surface: same pixels, same depth, same liver mask
    fr, dr = full.renderer(), dec.renderer()
    try:
        a, b = fr.render(full.data), dr.render(dec.data)
    finally:
        fr.close()
        dr.close()
    assert np.abs(a.rgb.astype(int) - b.rgb).mean() < 0.5
    assert abs(int(a.seg_liver.sum()) - int(b.seg_liver.sum())) <= 0.002 * a.seg_liver.sum()
    both = a.seg_liver & b.seg_liver
    assert np.median(np.abs(a.depth_m[both] - b.depth_m[both])) < 1e-5
    for sc in (full, dec):
        sc.reset()


@pytest.mark.slow
def test_deformation_is_the_full_soft_bodys(scenes):
    """Breathing, then the retraction of the superior medial region (scenes/thesis_liver.toml,
    arm at home): the decoupled soft body moves the ROI like the one built on all vertices."""
    full, dec = scenes
    roi = full.region("superior_medial")
    disp = {}
    for name, sc in (("full", full), ("dec", dec)):
        sc.reset()
        out = []
        for i in range(int(round(2.3 / sc.model.opt.timestep))):
            sc.step(sc.home_q)
            if i + 1 in (400, 1150):  # t = 0.8 s (breathing only), 2.3 s (retraction held)
                out.append(sc.liver_surface_vertices_world() - sc.liver.vertices)
        disp[name] = out
        sc.reset()
    (b_full, r_full), (b_dec, r_dec) = disp["full"], disp["dec"]
    # breathing: no contact, the same elastic model -> the same motion
    assert np.linalg.norm(b_full[roi], axis=1).mean() > 3e-3
    assert np.abs(b_full - b_dec).max() < 1e-5
    # retraction: contacts on the 1500-vertex surface instead of 12,226
    depth_full = np.linalg.norm(r_full[roi], axis=1).max()
    depth_dec = np.linalg.norm(r_dec[roi], axis=1).max()
    assert depth_full > 0.02
    assert abs(depth_dec - depth_full) < 0.05 * depth_full
    rms = np.sqrt(np.mean(np.sum((r_full[roi] - r_dec[roi]) ** 2, axis=1)))
    assert rms < 0.05 * np.linalg.norm(r_full[roi], axis=1).mean()


def test_physics_vertices_is_checked(tmp_path):
    with pytest.raises(ConfigError, match=r"liver.physics_vertices.*= 1500.*target_vertices = 600"):
        load_config(scene_path("combined"), ["liver.physics_vertices=1500",
                                              "liver.target_vertices=600"])
    with pytest.raises(ConfigError, match=r"liver.physics_vertices.*= 50"):
        load_config(scene_path("thesis_liver"), ["liver.physics_vertices=50"])
    mesh = tmp_path / "organ.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    with pytest.raises(ConfigError, match=r"physics_vertices.*generated liver only"):
        load_config(scene_path("thesis_liver"), [f"liver.source={str(mesh)!r}".replace("'", '"')])


@pytest.mark.slow
def test_closed_loop_on_the_thesis_liver_with_recording(tmp_path):
    """KLT on the rendered 12,226-vertex surface, the thesis controller, mink IK through the
    trocar, the Rerun recording with the full mesh, its texture and normals."""
    from lapservo.loop import run_closed_loop
    from lapservo.recording import read_entities
    from lapservo.scene.liver import generate_liver_mesh

    cfg = load_config(scene_path("thesis_liver"), ["run.seconds=1.2", "recording.enabled=true"])
    res = run_closed_loop(cfg, tmp_path)
    m = res.metrics
    assert res.completed and m["status"] == "ok", m["warnings"]
    assert m["n_triangles"] > 0 and m["tracker_error_px"]["p95"] < 1.0
    assert m["tracker_valid_fraction"]["mean"] > 0.9
    assert m["rcm_error_mm"]["max"] < 1.0
    assert 0.0 < m["roi_view_error_px"]["mean"] < 20.0
    assert "/world/liver" in read_entities(tmp_path / "recording.rrd")
    batches = {}
    from rerun.chunk import RrdReader

    for ch in RrdReader(tmp_path / "recording.rrd").stream():
        if ch.entity_path == "/world/liver":
            rb = ch.to_record_batch()
            for name in rb.schema.names:
                batches.setdefault(name, []).extend(rb.column(name).to_pylist())
    pos = next(v for k, v in batches.items() if "vertex_positions" in k.lower() and v[0])
    tri = next(v for k, v in batches.items() if "triangle_indices" in k.lower() and v[0])
    uv = next(v for k, v in batches.items() if "texcoord" in k.lower() and v[0])
    assert len(pos[0]) == 12226 and len(uv[0]) == 12226
    assert len(tri[0]) == generate_liver_mesh(12226).n_faces >= 24_000

