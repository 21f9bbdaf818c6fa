"""The composed scene: compiles, stable names, home pose in limits, shaft through the trocar,
liver in view at the working distance, ground truth agrees with the segmentation."""

import cv2
import mujoco
import numpy as np
import pytest

from lapservo.scene.ground_truth import project_vertices


def test_compiles_with_stable_names(breathing_scene):
    sc = breathing_scene
    m = sc.model
    assert sc.camera_name == "jaco_arm/laparoscope/camera"
    assert sc.cam_site_name == "jaco_arm/laparoscope/camera_site"
    for kind, name in [
        (mujoco.mjtObj.mjOBJ_FLEX, "liver"),
        (mujoco.mjtObj.mjOBJ_BODY, "liver_base"),
        (mujoco.mjtObj.mjOBJ_BODY, "probe"),
        (mujoco.mjtObj.mjOBJ_BODY, "abdominal_wall"),
        (mujoco.mjtObj.mjOBJ_SITE, "trocar"),
        (mujoco.mjtObj.mjOBJ_CAMERA, sc.camera_name),
        (mujoco.mjtObj.mjOBJ_SITE, sc.cam_site_name),
    ]:
        assert mujoco.mj_name2id(m, kind, name) >= 0, name
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    np.testing.assert_allclose(sc.liver_surface_vertices_world(), sc.liver.vertices, atol=1e-6)


def test_home_pose_in_limits_and_shaft_through_trocar(breathing_scene):
    sc = breathing_scene
    m, d = sc.model, sc.data
    q = sc.arm.q(d)
    for k, j in enumerate(sc.arm.joint_ids):
        if m.jnt_limited[j]:
            lo, hi = m.jnt_range[j]
            assert lo < q[k] < hi, (k, q[k], lo, hi)
    a = d.site_xpos[sc.arm.shaft_base_site_id]
    b = d.site_xpos[sc.arm.tip_site_id]
    c = d.site_xpos[m.site("trocar").id]
    np.testing.assert_allclose(c, sc.trocar_world, atol=1e-9)
    u = (b - a) / np.linalg.norm(b - a)
    dist = np.linalg.norm((c - a) - ((c - a) @ u) * u)
    assert dist < 1e-3
    # the trocar is between the shaft base and the tip, and the tip is inside (below the wall)
    s = (c - a) @ u
    assert 0 < s < np.linalg.norm(b - a)
    assert b[2] < c[2]


def test_liver_in_view_at_working_distance(breathing_scene):
    sc = breathing_scene
    with sc.renderer(320, 240) as r:
        f = r.render(sc.data)
    assert f.seg_liver.mean() > 0.3
    # the centre of the view is liver, 80-120 mm away (docs/method.md parameters)
    assert f.seg_liver[120, 160]
    assert 0.08 <= f.depth_m[118:122, 158:162].mean() <= 0.12
    np.testing.assert_allclose(f.T_world_cam, sc.T_world_cam(), atol=1e-9)
    # lit by the tip light: the liver is neither black nor saturated
    lum = f.rgb[f.seg_liver].mean()
    assert 30 < lum < 230


def test_ground_truth_agrees_with_segmentation_outline(breathing_scene):
    sc = breathing_scene
    with sc.renderer(320, 240) as r:
        f = r.render(sc.data)
    P = sc.liver_surface_vertices_world()
    uv, vis = project_vertices(P, f.T_world_cam, f.camera, depth_m=f.depth_m,
                               surface_offset_m=sc.liver_surface_offset_m,
                               normals_world=sc.liver_vertex_normals_world())
    assert vis.sum() > 50
    # every visible vertex lands on liver pixels (OpenCV convention: pixel centres at integers)
    iu = np.clip(np.rint(uv[vis, 0]).astype(int), 0, 319)
    iv = np.clip(np.rint(uv[vis, 1]).astype(int), 0, 239)
    seg_grown = cv2.dilate(f.seg_liver.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert seg_grown[iv, iu].mean() > 0.99
    # the projected mesh silhouette matches the segmentation outline (flex radius ~ 3 px)
    Pc = (P - f.T_world_cam[:3, 3]) @ f.T_world_cam[:3, :3]
    front = Pc[:, 2] > 0.01
    uv_all = np.where(front[:, None], f.camera.project(np.where(front[:, None], Pc, 1.0)), 0)
    sil = np.zeros((240, 320), np.uint8)
    tris = sc.liver.faces[front[sc.liver.faces].all(axis=1)]
    pts = np.round(uv_all[tris] * 16).astype(np.int32)
    for tri in pts:  # one call per triangle: fillPoly on many polygons is even-odd
        cv2.fillConvexPoly(sil, tri, 1, lineType=cv2.LINE_8, shift=4)
    sil = sil > 0
    seg = f.seg_liver
    k = np.ones((9, 9), np.uint8)
    assert (seg & ~(cv2.dilate(sil.astype(np.uint8), k) > 0)).sum() / seg.sum() < 0.005
    assert (sil & ~(cv2.dilate(seg.astype(np.uint8), k) > 0)).sum() / sil.sum() < 0.005
    iou = (seg & sil).sum() / (seg | sil).sum()
    assert iou > 0.95


def test_vertex_node_weights_reproduce_motion(breathing_scene):
    """The trilinear weights (a finite-difference Jacobian) predict vertex motion for an
    independent random move of all nodes."""
    sc = breathing_scene
    m, d = sc.model, sc.data
    qpos0 = d.qpos.copy()
    rng = np.random.default_rng(0)
    P0 = sc.liver_surface_vertices_world()
    dq = np.zeros(m.nq)
    node_disp = np.zeros((len(sc.handles.node_body_ids), 3))
    for k, b in enumerate(sc.handles.node_body_ids):
        for a in range(3):
            j = m.body_jntadr[b] + a
            step = rng.normal(0, 0.002)
            dq[m.jnt_qposadr[j]] = step
            node_disp[k] += step * d.xaxis[j]
    d.qpos[:] = qpos0 + dq
    mujoco.mj_kinematics(m, d)
    mujoco.mj_flex(m, d)
    P1 = sc.liver_surface_vertices_world()
    d.qpos[:] = qpos0
    mujoco.mj_forward(m, d)
    pred = sc.handles.vertex_node_weights @ node_disp
    assert np.abs((P1 - P0) - pred).max() < 1e-7
    W = sc.handles.vertex_node_weights
    assert (W >= -1e-9).all() and (W.sum(axis=1) <= 1 + 1e-9).all()


@pytest.mark.parametrize("scope", ["0deg", "30deg"])
def test_free_and_zero_degree_scopes_build(scope, tmp_path):
    from dataclasses import replace

    from lapservo.config import ArmSection, SceneConfig
    from lapservo.scene import build_scene

    cfg = replace(SceneConfig(), arm=ArmSection(kind="jaco" if scope == "0deg" else "free",
                                                scope_type=scope))
    sc = build_scene(cfg)
    with sc.renderer(160, 120) as r:
        f = r.render(sc.data)
    assert f.seg_liver[60, 80]
    assert 0.08 <= f.depth_m[60, 80] <= 0.12


def test_arm_holds_home_through_the_trocar_while_the_liver_breathes(breathing_scene):
    sc = breathing_scene
    sc.reset()
    d = sc.data
    c = sc.trocar_world
    worst = 0.0
    while sc.time_s < 1.0:
        sc.step(sc.home_q, np.zeros(6))
        a = d.site_xpos[sc.arm.shaft_base_site_id]
        b = d.site_xpos[sc.arm.tip_site_id]
        u = (b - a) / np.linalg.norm(b - a)
        worst = max(worst, float(np.linalg.norm((c - a) - ((c - a) @ u) * u)))
    assert worst < 1e-3
    assert np.abs(sc.arm.q(d) - sc.home_q).max() < 1e-3
