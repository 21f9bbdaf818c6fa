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


def test_the_view_features_are_every_mesh_face_painted_as_the_tracked_mesh():
    """features = 'estimated_view': every face of the surface, wound as the ROI's, each with
    the tracked mesh's multiplier (the mean over its corners of plan.roi_weight in the ROI, 1
    outside)."""
    with ClosedLoop(make_cfg(0.1, "estimator.name='rest'", "controller.features='estimated_view'",
                             "plan.roi_weight=4.0")) as lp:
        tv, cam = lp.truth, lp.camera
        T = lp.scene.home_pose["T_world_cam"]
        rv = lp.reference.roi
        roi = roi_features(tv.faces, tv.roi_mask, tv.V_rest, T, cam)
        assert len(rv.faces) == len(tv.faces) and len(rv.vertex_ids) == len(np.unique(tv.faces))
        F = rv.vertex_ids[rv.faces]
        n_roi = tv.roi_mask[F].sum(axis=1)
        np.testing.assert_allclose(rv.roi_tri, (4.0 * n_roi + (3 - n_roi)) / 3)
        assert (rv.roi_tri[n_roi == 3] == 4.0).all() and (rv.roi_tri[n_roi == 0] == 1.0).all()
        # the ROI's faces, wound the same way as with features = 'estimated'
        wound = {tuple(f) for f in F.tolist()}
        assert all(tuple(f) in wound for f in roi.vertex_ids[roi.faces].tolist())


def _cfg(name, features="estimated"):
    return make_cfg(1.0, "tracker.kind='truth'", f"controller.name='{name}'",
                    "estimator.name='rigid'", f"controller.features='{features}'",
                    "retraction.enabled=true", "retraction.start_s=0.2")


@pytest.fixture(scope="module")
def open_loop_roi_px():
    return float(np.mean(run_closed_loop(_cfg("open_loop"), None).series["roi_view_error_px"]))


@pytest.mark.slow
@pytest.mark.parametrize("features", ["estimated", "estimated_view"])
@pytest.mark.parametrize("name", CONTROLLERS[1:])
def test_every_controller_servoes_on_the_estimated_roi(name, features, open_loop_roi_px):
    """The feedback controllers on the estimated ROI (the retraction starts at 0.2 s) use the
    ROI's own triangles (or, for estimated_view, the whole surface's the estimate sees) every
    frame and hold the ROI at less than half the open loop's error."""
    cfg = _cfg(name, features)
    res = run_closed_loop(cfg, None)
    s = res.series
    assert res.completed and len(s["t_s"]) >= 29
    with ClosedLoop(cfg) as lp:
        n_faces = len(lp.reference.roi.faces)
        n_roi_faces = int(lp.truth.roi_mask[lp.truth.faces].all(axis=1).sum())
    used = np.asarray(s["triangles_used"])
    assert used.max() <= n_faces
    if features == "estimated":
        assert used.min() > 40  # far more than the tracked ROI's
    else:
        assert used.min() > n_roi_faces  # the visible surface beyond the ROI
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
    for key in ("controller.features='estimated'", "controller.features='estimated_view'",
                "controller.depth='estimate'"):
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
