"""Frustum culling of geoms in SceneRenderer (``render.cull_outside_view``): the sphere test
against sampled points, and the rendered images bit for bit the same as without the culling,
on the real scene from random arm poses (views into the abdomen and out of it)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from lapservo.geometry import spheres_outside_frustum  # noqa: E402
from lapservo.render import SceneRenderer  # noqa: E402


def _inside(P, pos, forward, up, window, near, far):
    """(M, 3) world points -> (M,) bool: inside the frustum (the definition, per point)."""
    right = np.cross(forward, up)
    d = P - pos
    x, y, z = d @ right, d @ up, d @ forward
    left, rgt, bottom, top = window
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = x / z * near, y / z * near
    return (z >= near) & (z <= far) & (u >= left) & (u <= rgt) & (v >= bottom) & (v <= top)


def _random_frustum(rng):
    forward = rng.normal(size=3)
    forward /= np.linalg.norm(forward)
    up = np.cross(forward, rng.normal(size=3))
    up /= np.linalg.norm(up)
    near = rng.uniform(0.001, 0.05)
    c, hw, hh = rng.uniform(-0.3, 0.3) * near, rng.uniform(0.2, 1.0) * near, rng.uniform(0.2, 1.0) * near
    b = rng.uniform(-0.3, 0.3) * near
    return rng.normal(size=3), forward, up, (c - hw, c + hw, b - hh, b + hh), near, rng.uniform(1.0, 5.0)


def test_no_sphere_with_a_point_in_the_frustum_is_called_outside():
    rng = np.random.default_rng(7)
    n_out = n_in = 0
    for _ in range(40):
        pos, fwd, up, win, near, far = _random_frustum(rng)
        centers = pos + rng.normal(scale=1.5, size=(150, 3))
        radii = rng.uniform(0.01, 0.6, size=150)
        out = spheres_outside_frustum(centers, radii, pos, fwd, up, win, near, far)
        # points filling each ball: its surface and inside
        dirs = rng.normal(size=(600, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        scale = np.concatenate([np.ones(300), rng.uniform(0, 1, 300) ** (1 / 3)])[:, None]
        for c, r, o in zip(centers, radii, out, strict=True):
            hit = _inside(c + r * scale * dirs, pos, fwd, up, win, near, far).any()
            assert not (hit and o), (c, r)  # never culled when a point of it is in view
            n_out += o
            n_in += hit
    assert n_out > 1000 and n_in > 500  # both cases were tried, and the test culls


@pytest.mark.parametrize("side", range(6))
def test_the_bound_is_exact_at_each_plane(side):
    # unit axes; window +-1 at near 1, far 10: spheres just past each plane, by r +- 1e-6
    pos, fwd, up = np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    win, near, far, r = (-1.0, 1.0, -1.0, 1.0), 1.0, 10.0, 0.1
    right = np.cross(fwd, up)
    mid = 5.0 * fwd
    n = [right - fwd, -right - fwd, up - fwd, -up - fwd, -fwd, fwd][side]  # outward normals
    n = n / np.linalg.norm(n)
    on_plane = [mid + 5.0 * right, mid - 5.0 * right, mid + 5.0 * up, mid - 5.0 * up,
                near * fwd, far * fwd][side]
    for t, want in ((r + 1e-6, True), (r - 1e-6, False), (0.0, False)):
        got = spheres_outside_frustum((on_plane + t * n)[None], [r], pos, fwd, up, win, near, far)
        assert got[0] == want, (side, t)


@pytest.fixture(scope="module")
def scene():
    from lapservo.config import config_from_dict
    from lapservo.scene import build_scene

    cfg = config_from_dict({"name": "t", "liver": {"target_vertices": 600}}, "<test>", ".", [])
    sc = build_scene(cfg)
    sc.reset()
    return sc


def test_culled_images_are_the_same_from_random_arm_poses(scene):
    m, d = scene.model, scene.data
    q0 = scene.arm.q(d).copy()
    rng = np.random.default_rng(3)
    culled = []
    with scene.renderer(cull=True) as a, scene.renderer(cull=False) as b:
        assert a.cull and not b.cull
        try:
            for i in range(24):  # small moves keep the view inside, large ones look out of it
                scene.arm.set_q(d, q0 + rng.normal(0, 0.1 if i % 2 else 0.6, size=q0.shape))
                mujoco.mj_forward(m, d)
                a.do_seg = b.do_seg = i % 4 == 0
                fa, fb = a.render(d), b.render(d)
                np.testing.assert_array_equal(fa.rgb, fb.rgb)
                np.testing.assert_array_equal(fa.depth_m, fb.depth_m)
                np.testing.assert_array_equal(fa.seg, fb.seg)
                culled.append(a.n_culled)
                assert b.n_culled == 0
            scene.arm.set_q(d, q0)
            mujoco.mj_forward(m, d)
            a.render(d)
            # at the home view inside the abdomen the arm's links and the table are left out
            arm = sum("jaco_arm/" in m.geom(g).name and "laparoscope" not in m.geom(g).name
                      for g in range(m.ngeom))
            assert a.n_culled >= arm
        finally:
            scene.arm.set_q(d, q0)
            mujoco.mj_forward(m, d)
    assert min(culled) > 0 and max(culled) > min(culled)


def _inline(light_shadow=False, reflect=0.0, x=0.0):
    xml = f"""<mujoco><visual><global offwidth="320" offheight="240"/></visual>
      <asset><material name="m" reflectance="{reflect}"/></asset>
      <worldbody><light pos="0 0 1" dir="0 0 -1" castshadow="{str(light_shadow).lower()}"/>
      <geom type="plane" size="1 1 0.01" pos="0 0 -0.02" material="m"/>
      <geom type="sphere" size="0.01" pos="{x} 0 0" rgba="0.9 0.2 0.2 1"/>
      <camera name="cam" pos="0 0 0.2" fovy="45"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_a_sphere_at_the_edge_of_the_view():
    # the camera looks down -z from 0.2 m: the image half-width at z = 0 is 0.2 tan(22.5) 4/3
    edge = 0.2 * np.tan(np.radians(22.5)) * 320 / 240
    for x, want in ((edge + 0.005, 0), (edge + 0.02, 1), (edge + 0.5, 1)):
        model, data = _inline(x=x)
        with SceneRenderer(model, 320, 240, "cam") as a, \
                SceneRenderer(model, 320, 240, "cam", cull=False) as b:
            fa, fb = a.render(data), b.render(data)
            np.testing.assert_array_equal(fa.rgb, fb.rgb)
            assert a.n_culled == want, (x, a.n_culled)  # the plane is never culled
    model, data = _inline(x=edge - 0.005)  # partly in view: drawn, the image shows it
    with SceneRenderer(model, 320, 240, "cam") as a:
        f = a.render(data)
        assert a.n_culled == 0 and (f.rgb[:, -1, 0] > f.rgb[:, -1, 1] + 50).any()


@pytest.mark.parametrize("kw", [{"light_shadow": True}, {"reflect": 0.3}])
def test_off_where_a_geom_outside_the_view_can_show(kw):
    # a shadow or a reflection of a geom outside the frustum can fall inside it
    model, data = _inline(x=1.0, **kw)
    with SceneRenderer(model, 320, 240, "cam") as r:
        assert not r.cull
        r.render(data)
        assert r.n_culled == 0


def test_the_config_key_turns_it_off():
    from lapservo.config import config_from_dict
    from lapservo.scene import build_scene

    cfg = config_from_dict({"name": "t", "liver": {"target_vertices": 600},
                            "render": {"cull_outside_view": False}}, "<test>", ".", [])
    with build_scene(cfg).renderer() as r:
        assert not r.cull
