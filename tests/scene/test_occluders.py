"""[[occluders]]: an instrument shaft that crosses the view hides the liver in the RGB, depth and
segmentation images, and the trackers lose the points under it (issue 20, item 5)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from scipy.ndimage import binary_dilation, binary_erosion

from lapservo.config import ConfigError, config_from_dict
from lapservo.occluder_config import OccluderItem
from lapservo.scene import build_scene
from lapservo.scene.ground_truth import project_vertices
from lapservo.scene.liver import vertex_normals
from lapservo.scene.occluder import PARK_WORLD, Occluder
from lapservo.tracking.klt import KLTTracker
from lapservo.tracking.oracle import OracleTracker, surface_points

FPS = 30.0


def _cfg(**occ):
    item = {"start_s": 0.1, "end_s": 2.0, "path_u": [1.6, 0.0, 0.0, 0.0],
            "path_v": [0.1, 0.1, 0.1, 0.1], "axis_cam": [0.75, -0.35, -0.55], **occ}
    return config_from_dict({"name": "t_occl", "liver": {"target_vertices": 1500},
                             "physics": {"timestep_s": 0.002}, "occluders": [item]}, "<test>")


def test_the_config_checks_name_the_key_and_the_path_is_piecewise_linear():
    with pytest.raises(ConfigError, match=r"occluders\[0\]\.end_s"):
        _cfg(start_s=2.0, end_s=1.0)
    with pytest.raises(ConfigError, match=r"occluders\[0\]\.path_u.*same length"):
        _cfg(path_u=[0.0, 1.0, 2.0])
    with pytest.raises(ConfigError, match=r"occluders\[0\]\.axis_cam"):
        _cfg(axis_cam=[0.0, 0.0, 0.0])
    it = OccluderItem(start_s=1.0, end_s=4.0, path_u=(0.0, 1.0, 1.0, -1.0),
                      path_v=(0.0, 0.5, 0.5, 0.5))
    assert it.tip_uv(0.99) is None and it.tip_uv(4.01) is None
    assert it.tip_uv(1.0) == (0.0, 0.0) and it.tip_uv(1.5) == pytest.approx((0.5, 0.25))
    assert it.tip_uv(2.5) == pytest.approx((1.0, 0.5)) and it.tip_uv(4.0) == pytest.approx((-1.0, 0.5))


@pytest.fixture(scope="module")
def scene():
    sc = build_scene(_cfg())
    yield sc


def _set_time(sc, t):
    for d in sc.drivers:
        d.apply(sc.model, sc.data, t)
    mujoco.mj_forward(sc.model, sc.data)


def _occluder_mask(sc, frame):
    ids = {sc.model.geom("occluder_0_shaft").id, sc.model.geom("occluder_0_jaw").id}
    seg = frame.seg
    return (seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & np.isin(seg[..., 0], list(ids))


def test_the_tip_is_where_its_path_says_and_it_is_parked_outside_its_schedule(scene):
    sc = scene
    occ = next(d for d in sc.drivers if isinstance(d, Occluder))
    with sc.renderer(segmentation=True) as r:
        _set_time(sc, 0.0)
        f0 = r.render(sc.data)
        assert not _occluder_mask(sc, f0).any()  # parked: nowhere in the view
        np.testing.assert_array_equal(sc.data.mocap_pos[occ.mocap_id], PARK_WORLD)
        _set_time(sc, 1.0)
        f1 = r.render(sc.data)
        mask = _occluder_mask(sc, f1)
        assert 0.03 < mask.mean() < 0.5
        # the tip (normalised (0, 0.1) of the home view) projects there, on the jaw's end
        uv = f1.camera.project((np.linalg.inv(f1.T_world_cam) @ [*occ.tip_world(1.0), 1.0])[None, :3])
        expect = np.array([(f1.camera.width - 1) / 2, (f1.camera.height - 1) / 2 * 1.1])
        assert np.abs(uv[0] - expect).max() < 2.0
        # and it shows in the RGB too: the steel shaft is grey where the mask is
        rgb = f1.rgb.astype(float)
        grey = np.abs(rgb[..., 0] - rgb[..., 2]) < 30
        assert grey[binary_erosion(mask, iterations=2)].mean() > 0.9


def test_the_trackers_flag_the_points_under_the_shaft_invalid(scene):
    """KLT (from the images only) and the ground-truth tracker (depth test) both report the
    vertices whose true projection lies 3 px or more inside the shaft invalid, and keep most of
    those 10 px or more outside it."""
    sc = scene
    V, F = sc.liver.vertices, sc.liver.faces
    off = sc.liver_surface_offset_m
    P = surface_points(V, vertex_normals(V, F), off)
    with sc.renderer(segmentation=True) as r:
        _set_time(sc, 0.0)
        f0 = r.render(sc.data, index=0)
        uv0, vis0 = project_vertices(P, f0.T_world_cam, f0.camera, depth_m=f0.depth_m,
                                     surface_offset_m=off, normals_world=vertex_normals(V, F))
        inner = (uv0[:, 0] > 20) & (uv0[:, 0] < 300) & (uv0[:, 1] > 20) & (uv0[:, 1] < 220)
        ids = np.flatnonzero(vis0 & inner)
        klt = KLTTracker()
        klt.register(f0, ids, uv0[ids], mesh_faces=F)
        truth = OracleTracker(sc.liver_surface_vertices_world, off)
        truth.register(f0, ids, uv0[ids], mesh_faces=F)
        n_under = 0
        for k in range(1, int(1.2 * FPS)):
            _set_time(sc, k / FPS)
            f = r.render(sc.data, index=k)
            res, res_t = klt.update(f), truth.update(f)
            if k < int(0.6 * FPS):
                continue  # the shaft is still coming in
            mask = _occluder_mask(sc, f)
            px = np.clip(np.round(uv0[ids]).astype(int), 0, [319, 239])
            under = binary_erosion(mask, iterations=3)[px[:, 1], px[:, 0]]
            clear = ~binary_dilation(mask, iterations=10)[px[:, 1], px[:, 0]]
            assert not (res.valid & under).any(), f"KLT reports a hidden vertex valid, frame {k}"
            assert not (res_t.valid & under).any()
            assert res.valid[clear].mean() > 0.9 and res_t.valid[clear].mean() > 0.95
            n_under += int(under.sum())
        assert n_under / (int(1.2 * FPS) - int(0.6 * FPS)) > 10  # more than 10 hidden a frame
