"""Concave organs that are not star-shaped (a liver with a deep hilum notch, a kidney-like bean):
every vertex kept, rendered with the texture, projected exactly, simulated and tracked."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest
import trimesh

from lapservo.config import ArmSection, LiverSection, PhysicsSection, SceneConfig, config_from_dict
from lapservo.scene import build_scene, liver_flex
from lapservo.scene import volume as vol
from lapservo.scene.ground_truth import project_vertices
from lapservo.scene.liver import LiverMesh
from lapservo.scene.organ_shapes import kidney_bean_mesh, notched_liver_mesh

SHAPES = {"notched_liver": notched_liver_mesh, "kidney_bean": kidney_bean_mesh}


@pytest.fixture(scope="module")
def organ_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("organs")
    V, F = notched_liver_mesh()
    trimesh.Trimesh(V * 1000.0, F, process=False).export(str(d / "notched_liver_mm.ply"))
    V, F = kidney_bean_mesh()
    trimesh.Trimesh(V, F, process=False).export(str(d / "kidney_bean.stl"))
    return {"notched_liver": d / "notched_liver_mm.ply", "kidney_bean": d / "kidney_bean.stl"}


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_shapes_are_closed_embedded_concave_and_not_star_shaped(name):
    V, F = SHAPES[name]()
    tm = trimesh.Trimesh(V, F, process=False)
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    assert len(vol.self_intersections(V, F)) == 0
    assert tm.volume < 0.97 * tm.convex_hull.volume  # concave
    for p in (V.mean(axis=0), vol.interior_origin(V)):
        assert not vol.is_star_shaped_from(V, F, p)
        hidden = vol.hidden_vertices(V, F, p)
        assert len(hidden) > 0.2 * len(V), (name, len(hidden))
    # The former build (one interior origin, flexcomp dim 3) loses the hidden vertices.
    obj = liver_flex.mesh_to_obj_bytes(LiverMesh(V, F, np.zeros((len(V), 2))))
    o = vol.interior_origin(V)
    xml = f"""<mujoco><worldbody><body name="b" mocap="true">
      <flexcomp name="f" type="mesh" file="o.obj" dim="3" dof="trilinear" radius="0.001"
                origin="{o[0]} {o[1]} {o[2]}"><pin id="0"/></flexcomp>
    </body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml, {"o.obj": obj})
    assert m.nflexvert - 1 < len(V)


def test_notched_liver_keeps_every_vertex_renders_and_projects_exactly(organ_files):
    cfg = replace(SceneConfig(), arm=ArmSection(kind="free"),
                  liver=LiverSection(source=str(organ_files["notched_liver"])))
    sc = build_scene(cfg)
    m = sc.model
    V, _ = notched_liver_mesh()
    assert sc.liver.n_vertices == len(V)  # every vertex is a flex vertex, in order
    fid = sc.flex_id
    assert m.flex_dim[fid] == 2 and m.flex_vertnum[fid] == len(V) and sc.vert_offset == 0
    np.testing.assert_allclose(sc.liver_surface_vertices_world(), sc.liver.vertices, atol=1e-6)
    cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_FLEX, liver_flex.COLLISION_FLEX_NAME)
    assert cid >= 0 and m.flex_dim[cid] == 3 and m.flex_group[cid] == 3
    assert m.flex_contype[fid] == 0 and m.flex_contype[cid] == 1
    # MuJoCo's empty cells are the ones volume.occupied_cells predicts
    occ = vol.occupied_cells(sc.liver_local.vertices, sc.liver_local.faces, cfg.liver.cellcount)
    np.testing.assert_array_equal(~occ.ravel(), m.flex_cellempty[m.flex_celladr[fid]:][:occ.size])
    with sc.renderer(320, 240) as r:
        f = r.render(sc.data)
    assert f.seg_liver.mean() > 0.3
    assert f.rgb[f.seg_liver].std(axis=0).min() > 10  # textured, not a flat colour
    # Ground truth: every vertex the camera sees projects onto liver pixels at its depth.
    uv, visible = project_vertices(
        sc.liver_surface_vertices_world(), f.T_world_cam, f.camera, depth_m=f.depth_m,
        surface_offset_m=sc.liver_surface_offset_m,
        normals_world=sc.liver_vertex_normals_world(),
    )
    assert visible.sum() > 100
    px = np.round(uv[visible]).astype(int).clip([0, 0], [319, 239])
    assert f.seg_liver[px[:, 1], px[:, 0]].mean() > 0.97


def test_a_thin_organ_at_a_coarse_step_is_refused_with_what_works(organ_files):
    src = str(organ_files["kidney_bean"])
    cfg = replace(SceneConfig(), arm=ArmSection(kind="free"),
                  liver=LiverSection(source=src, mesh_unit_m=1.0),
                  physics=PhysicsSection(timestep_s=0.002))
    with pytest.raises(liver_flex.SoftBodyError, match=r"physics.timestep_s <= .*liver.cellcount"):
        build_scene(cfg)
    ok = replace(cfg, liver=replace(cfg.liver, cellcount=(2, 2, 1)),
                 physics=PhysicsSection(timestep_s=0.001))
    sc = build_scene(ok)
    S, _ = liver_flex.stability_number(sc.model, sc.flex_id, (2, 2, 1), 0.001, ok.liver.damping)
    assert S < liver_flex.STABILITY_LIMIT
    for _ in range(500):
        sc.step()
    assert np.isfinite(sc.liver_surface_vertices_world()).all()
    assert sc.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0
    assert np.abs(sc.data.qvel).max() < 1e-3  # at rest: an unstable mode would be at m/s


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SHAPES))
def test_closed_loop_tracks_a_concave_organ(name, organ_files):
    from lapservo.loop import run_closed_loop

    liver = {"source": str(organ_files[name])}
    physics = {"timestep_s": 0.002}
    retraction = {"enabled": True, "start_s": 0.2, "ramp_s": 0.4, "hold_s": 0.2,
                  "release_s": 0.2, "depth_m": 0.01}
    if name == "kidney_bean":  # 11 x 6 x 3.5 cm, in metres: 2 x 2 x 1 cells at 1 ms are stable
        liver.update(cellcount=[2, 2, 1], mesh_unit_m=1.0)
        physics = {"timestep_s": 0.001}
        retraction = {"enabled": False}
    cfg = config_from_dict({
        "name": f"t_{name}", "liver": liver, "physics": physics,
        "breathing": {"enabled": True}, "retraction": retraction,
        "plan": {"kind": "hold", "duration_s": 5.0}, "recording": {"enabled": False},
        "run": {"seconds": 1.0},
    }, "<test>", ".")
    res = run_closed_loop(cfg)
    m = res.metrics
    assert res.completed and m["frames"] >= 25
    assert np.mean(res.series["tracker_valid_fraction"]) > 0.5  # vertices really tracked
    roi = m["roi_view_error_px"]
    assert roi["n"] >= 25 and np.isfinite(roi["mean"]) and roi["max"] < 60.0
    assert m["tracker_error_px"]["p95"] < 3.0
    assert m["rcm_error_mm"]["max"] < 1.0
