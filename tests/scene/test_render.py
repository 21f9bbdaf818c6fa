"""SceneRenderer on tiny inline models: Frame fields, metric depth, camera conventions (1 px)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from lapservo.render import Frame, SceneRenderer  # noqa: E402
from lapservo.scene.ground_truth import project_vertices  # noqa: E402

MARKERS = np.array([[0.0, 0.0, 0.0], [0.03, 0.01, 0.0], [-0.025, -0.02, 0.01], [0.01, 0.025, -0.01]])


def _model():
    spheres = "\n".join(
        f'<geom name="m{i}" type="sphere" size="0.0015" pos="{x} {y} {z}" rgba="1 1 1 1"/>'
        for i, (x, y, z) in enumerate(MARKERS)
    )
    xml = f"""<mujoco><visual><global offwidth="640" offheight="480"/>
      <map znear="0.002"/></visual>
      <worldbody><light pos="0 0 1" dir="0 0 -1" directional="true"/>
      <geom name="plane" type="plane" size="1 1 0.01" pos="0 0 -0.02" rgba="0.3 0.3 0.3 1"/>
      {spheres}
      <camera name="cam" pos="0.03 -0.09 0.08" xyaxes="0.95 0.31 0 -0.2 0.6 0.77" fovy="45"/>
      </worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def test_frame_fields_and_depth():
    model = _model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with SceneRenderer(model, 320, 240, "cam") as r:
        f = r.render(data, index=7)
    assert isinstance(f, Frame) and f.index == 7 and f.t_s == 0.0
    assert f.rgb.shape == (240, 320, 3) and f.rgb.dtype == np.uint8
    assert f.depth_m.shape == (240, 320) and f.depth_m.dtype == np.float32
    assert f.seg.shape == (240, 320, 2) and f.seg.dtype == np.int32
    assert f.seg_liver.dtype == bool and not f.seg_liver.any()  # no liver here
    np.testing.assert_allclose(f.K, f.camera.K)
    # Metric depth along the optical axis: the plane z = -0.02 at the centre pixel.
    R, t = f.T_world_cam[:3, :3], f.T_world_cam[:3, 3]
    ray = R @ np.array([0.5 / f.camera.fx, 0.5 / f.camera.fy, 1.0])  # pixel (160,120) centre
    s = (-0.02 - t[2]) / ray[2]
    z_expected = s  # ray has unit z in the camera frame
    assert f.depth_m[120, 160] == pytest.approx(z_expected, abs=5e-4)


@pytest.mark.parametrize("size", [(320, 240), (640, 480)])
def test_known_points_project_where_rendered(size):
    model = _model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with SceneRenderer(model, *size, "cam") as r:
        f = r.render(data)
    uv, vis = project_vertices(MARKERS, f.T_world_cam, f.camera)
    assert vis.all()
    for i in range(len(MARKERS)):
        gid = model.geom(f"m{i}").id
        mask = (f.seg[..., 0] == gid) & (f.seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM))
        assert mask.sum() > 3
        vv, uu = np.nonzero(mask)
        # PinholeCamera uses OpenCV's convention (integer coordinates are pixel centres,
        # cx = (W-1)/2): the rendered markers' pixel centroids sit within 0.25 px (issue 3: 1 px).
        centroid = np.array([uu.mean(), vv.mean()])
        assert np.linalg.norm(centroid - uv[i]) < 0.25, (i, centroid, uv[i])


def test_errors():
    model = _model()
    with pytest.raises(ValueError, match="camera 'nope'"):
        SceneRenderer(model, 320, 240, "nope")
    with pytest.raises(ValueError, match="off-screen buffer"):
        SceneRenderer(model, 1280, 960, "cam")
