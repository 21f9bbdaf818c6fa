"""``controller.features = "estimated"``: every controller servoes on the ROI's own mesh at the
surface estimate's pixels; ``controller.depth = "estimate"`` takes the tracked depths from it;
both need an estimator (issue 20, item 3)."""

from __future__ import annotations

import numpy as np
import pytest

from lapservo.camera import world_to_camera
from lapservo.errors import ConfigError
from lapservo.geometry import triangle_areas_2d
from lapservo.loop import ClosedLoop, run_closed_loop
from lapservo.loop.roi_features import roi_features
from tests.loop.conftest import make_cfg

CONTROLLERS = ["open_loop", "stacked", "averaged", "deformation", "thesis"]


def test_the_roi_mesh_is_the_roi_faces_wound_positive_where_they_face_the_camera():
    with ClosedLoop(make_cfg(0.1, "estimator.name='rest'", "controller.features='estimated'")) as lp:
        tv, cam = lp.truth, lp.camera
        T = lp.scene.home_pose["T_world_cam"]
        rf = roi_features(tv.faces, tv.roi_mask, tv.V_rest, T, cam)
        assert tv.roi_mask[rf.vertex_ids].all()
        F_all = rf.vertex_ids[rf.faces]  # back into the mesh: every face is a mesh face
        mesh = {tuple(sorted(f)): f for f in tv.faces.tolist()}  # the mesh's outward winding
        assert all(tuple(sorted(f)) in mesh for f in F_all.tolist())
        F_out = np.array([mesh[tuple(sorted(f))] for f in F_all.tolist()])
        P = world_to_camera(T, tv.V_rest)
        n = np.cross(P[F_out[:, 1]] - P[F_out[:, 0]], P[F_out[:, 2]] - P[F_out[:, 0]])
        facing = np.einsum("ij,ij->i", n, -P[F_out].mean(axis=1)) > 0  # outward, to the eye
        a = triangle_areas_2d(cam.project(P[rf.vertex_ids]), rf.faces)
        assert facing.sum() > 50 and (a[facing] > 0).all() and (a[~facing] <= 0).all()
        np.testing.assert_array_equal(lp.reference.roi.faces, rf.faces)


def _cfg(name):
    return make_cfg(1.0, "tracker.kind='truth'", f"controller.name='{name}'",
                    "estimator.name='rigid'", "controller.features='estimated'",
                    "retraction.enabled=true", "retraction.start_s=0.2")


@pytest.fixture(scope="module")
def open_loop_roi_px():
    return float(np.mean(run_closed_loop(_cfg("open_loop"), None).series["roi_view_error_px"]))


@pytest.mark.slow
@pytest.mark.parametrize("name", CONTROLLERS[1:])
def test_every_controller_servoes_on_the_estimated_roi(name, open_loop_roi_px):
    """The feedback controllers on the estimated ROI (the retraction starts at 0.2 s) use the
    ROI's own triangles every frame and hold the ROI at less than half the open loop's error."""
    cfg = _cfg(name)
    res = run_closed_loop(cfg, None)
    s = res.series
    assert res.completed and len(s["t_s"]) >= 29
    with ClosedLoop(cfg) as lp:
        n_roi_faces = len(lp.reference.roi.faces)
    used = np.asarray(s["triangles_used"])
    assert used.min() > 40 and used.max() <= n_roi_faces  # far more than the tracked ROI's
    assert np.asarray(s["controller_fallback"]).max() == 0
    roi = np.asarray(s["roi_view_error_px"])
    assert np.isfinite(roi).all() and roi.mean() < 0.5 * open_loop_roi_px, (roi.mean(),
                                                                          open_loop_roi_px)
    assert max(s["estimate_roi_error_mm"]) < 15.0


def test_estimated_depths_for_the_tracked_features_and_a_clear_error_without_an_estimator():
    cfg = make_cfg(0.5, "tracker.kind='truth'", "estimator.name='rest'", "controller.depth='estimate'")
    with ClosedLoop(cfg) as lp:
        lp.reset(0)
        m = lp.measurement()
        T = lp.scene.T_world_cam()
        Z = world_to_camera(T, lp.truth.V_rest[lp.episode.vertex_ids])[:, 2]
        np.testing.assert_allclose(m.Z_m, Z, rtol=1e-12)  # the rest estimate: the rest depths
    for key in ("controller.features='estimated'", "controller.depth='estimate'"):
        with pytest.raises(ConfigError, match=r"controller\.(features|depth).*estimator\.name"):
            ClosedLoop(make_cfg(0.5, key))
    # with estimated features the depths are the estimate's: the image's would be ignored
    with pytest.raises(ConfigError, match=r"controller\.depth' = 'image' is not used"):
        ClosedLoop(make_cfg(0.5, "estimator.name='deform'", "controller.features='estimated'",
                            "controller.depth='image'"))


def test_without_an_estimator_the_record_keeps_the_tracked_reference():
    with ClosedLoop(make_cfg(0.2)) as lp:
        lp.reset(0)
        rec = lp.step()
        assert rec.estimate is None and rec.uv_ref_px.shape == rec.uv_tracked_px.shape
        assert not any(k.startswith("estimate_") for k in rec.metrics)
