"""SceneRenderer draws RGB and depth in one pass and reads depth/segmentation only when asked:
the same pixels as mujoco.Renderer's separate RGB, depth and segmentation passes, on an inline
model and on a frame of the real scene (deformed liver, arm, scope)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from lapservo.render import SceneRenderer, linear_depth  # noqa: E402


def _reference(model, data, cam_id, w, h):
    """RGB, depth and segmentation from mujoco.Renderer (three passes), as before the change."""
    with mujoco.Renderer(model, h, w) as r:
        r.update_scene(data, camera=cam_id)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        depth = r.render().copy()
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        seg = r.render().copy()
    return rgb, depth, seg


def _check(model, data, cam_name, w, h):
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam_name)
    rgb0, depth0, seg0 = _reference(model, data, cam_id, w, h)
    with SceneRenderer(model, w, h, cam_name) as r:
        f = r.render(data)
        r.do_depth, r.do_seg = False, False
        g = r.render(data)
    np.testing.assert_array_equal(f.rgb, rgb0)  # the same pass: bit-identical
    finite = depth0 < 0.99 * model.vis.map.zfar * model.stat.extent
    assert finite.mean() > 0.5
    rel = np.abs(f.depth_m - depth0) / depth0
    assert rel.max() < 1e-4, rel.max()
    np.testing.assert_array_equal(f.seg, seg0)
    # nothing read that was not asked for; the RGB is still the same
    np.testing.assert_array_equal(g.rgb, rgb0)
    assert not g.depth_m.any() and (g.seg == -1).all() and not g.seg_liver.any()
    return f


@pytest.mark.parametrize("msaa", [0, 4])
def test_one_pass_matches_the_three_passes_on_an_inline_model(msaa):
    # msaa 0: the scenes' default, depth from the RGB pass; 4: the depth in a pass of its own
    xml = f"""<mujoco><visual><global offwidth="640" offheight="480"/><map znear="0.002"/>
      <quality offsamples="{msaa}"/></visual><worldbody><light pos="0 0 1" dir="0 0 -1" directional="true"/>
      <geom type="plane" size="1 1 0.01" pos="0 0 -0.02" rgba="0.3 0.3 0.3 1"/>
      <geom type="sphere" size="0.01" pos="0.01 0 0" rgba="0.9 0.2 0.2 1"/>
      <geom type="box" size="0.01 0.02 0.005" pos="-0.03 0.01 0" rgba="0.2 0.9 0.2 1"/>
      <camera name="cam" pos="0.03 -0.09 0.08" xyaxes="0.95 0.31 0 -0.2 0.6 0.77" fovy="45"/>
      </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for w, h in ((320, 240), (640, 480)):
        _check(model, data, "cam", w, h)
    assert SceneRenderer(model, 320, 240, "cam").one_pass == (msaa == 0)


def test_one_pass_matches_on_a_real_scene_frame():
    from lapservo.config import config_from_dict
    from lapservo.scene import build_scene

    cfg = config_from_dict(
        {"name": "t", "liver": {"target_vertices": 600}, "breathing": {"enabled": True}},
        "<test>", ".", [],
    )
    sc = build_scene(cfg)
    sc.reset()
    for _ in range(300):  # breathing moves and deforms the liver off its rest shape
        mujoco.mj_step(sc.model, sc.data)
    assert sc.model.vis.quality.offsamples == 0  # [render] msaa_samples default: one pass
    f = _check(sc.model, sc.data, sc.camera_name, 320, 240)
    assert f.seg_liver.mean() > 0.2  # the liver fills much of the view


@pytest.mark.parametrize("ortho", [False, True])
def test_linear_depth_is_the_renderer_formula(ortho):
    """mujoco.Renderer's depth pass: float32 clip constants, float64 evaluation."""
    model = mujoco.MjModel.from_xml_string("<mujoco/>")
    z = np.linspace(0.0, 1.0, 101, dtype=np.float32)[None]
    n = np.float32(model.vis.map.znear * model.stat.extent)
    f = np.float32(model.vis.map.zfar * model.stat.extent)
    z64 = z.astype(np.float64)
    if ortho:
        want = f - z64 * (f - n)
    else:
        c = np.float32(-0.5) * (-(f + n) / (f - n)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * f * n) / (f - n))
        want = d / (z64 + c)
        assert want[0, 0] == pytest.approx(f, rel=1e-4) and want[0, -1] == pytest.approx(n)
    got = linear_depth(z, model, ortho)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, want, rtol=1e-5)
