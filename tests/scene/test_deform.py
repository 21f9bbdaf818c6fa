"""Deformation drivers measured on the real simulation: breathing amplitude and rate,
retraction depth and return to rest, region forces, 30 s stability."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lapservo.config import ArmSection, BreathingSection, ForceItem, SceneConfig, load_scene_config
from lapservo.scene import build_scene
from lapservo.scene.deform import Probe

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def _run(sc, t_end, every_s=0.01, fn=None):
    out, ts = [], []
    n_every = int(round(every_s / sc.model.opt.timestep))
    k = 0
    while sc.time_s < t_end - 1e-9:
        sc.step(sc.home_q) if sc.arm is not None else sc.step()
        k += 1
        if k % n_every == 0:
            ts.append(sc.time_s)
            out.append(fn(sc))
    return np.array(ts), np.array(out)


def test_breathing_amplitude_and_rate_within_10_percent(breathing_scene):
    sc = breathing_scene
    cfg = sc.cfg.breathing
    sc.reset()
    # Liver centroid in the rest liver frame, over two breaths (0.2 Hz -> 10 s).
    ts, c = _run(sc, 10.0, fn=lambda s: s.liver_surface_vertices_liver().mean(axis=0))
    ptp = np.ptp(c, axis=0)
    assert ptp[1] == pytest.approx(cfg.amplitude_m, rel=0.10)  # cranio-caudal
    assert ptp[0] == pytest.approx(cfg.lateral_ratio * cfg.amplitude_m, rel=0.10)
    assert ptp[2] == pytest.approx(cfg.ap_ratio * cfg.amplitude_m, rel=0.10)
    # Rate: times of the two full-inhale peaks (most caudal, y minimum) -> period.
    y = c[:, 1]
    first = ts < 5.0
    t1 = ts[first][np.argmin(y[first])]
    t2 = ts[~first][np.argmin(y[~first])]
    assert 1.0 / (t2 - t1) == pytest.approx(cfg.rate_hz, rel=0.10)
    # Breathing moves the liver as a whole: its shape barely changes (< 0.5 mm).
    V = sc.liver_surface_vertices_liver()
    V -= V.mean(axis=0)
    R = sc.liver_local.vertices - sc.liver_local.vertices.mean(axis=0)
    assert np.abs(V - R).max() < 5e-4


def test_retraction_depth_within_15_percent_and_return_to_rest():
    sc = build_scene(SCENES / "retraction.toml")
    r = sc.cfg.retraction
    probe = next(d for d in sc.drivers if isinstance(d, Probe))
    rest = sc.liver_surface_vertices_liver()
    tv = probe.target_vertex
    ts, disp = _run(sc, probe.end_s + 1.5, fn=lambda s: (
        (s.liver_surface_vertices_base()[tv] - rest[tv]) @ probe.dir_liver))
    hold = (ts > r.start_s + r.ramp_s + 0.3) & (ts < r.start_s + r.ramp_s + r.hold_s)
    assert disp[hold].mean() == pytest.approx(r.depth_m, rel=0.15)
    # The superior medial region moved with it; the far left lobe tip much less.
    # After release (+1.5 s) the liver is back near its rest shape.
    V = sc.liver_surface_vertices_liver()
    assert np.linalg.norm(V - rest, axis=1).max() < 1e-3
    assert np.isfinite(sc.data.qpos).all()


def test_region_force_pushes_the_region_along_the_force():
    cfg = replace(SceneConfig(), arm=ArmSection(kind="free"),
                  forces=[ForceItem(region="left_lobe", force_n=(0.0, 0.0, -0.5), start_s=0.0,
                                    end_s=1.0)])
    sc = build_scene(cfg)
    rest = sc.liver_surface_vertices_liver()
    _run(sc, 0.8, every_s=0.1, fn=lambda s: 0)
    d = sc.liver_surface_vertices_liver() - rest
    left = sc.liver.regions["left_lobe"]
    right = sc.liver.regions["right_lobe"]
    assert d[left, 2].mean() < -1e-3  # pushed posteriorly by > 1 mm
    assert abs(d[left, 2].mean()) > 3 * abs(d[right, 2].mean())


@pytest.mark.slow
def test_combined_30_s_no_nan_no_warnings():
    sc = build_scene(SCENES / "combined.toml")
    cfg = load_scene_config(SCENES / "combined.toml")
    assert cfg.breathing.enabled and cfg.retraction.enabled and cfg.forces
    vmax = 0.0
    probe = next(d for d in sc.drivers if isinstance(d, Probe))
    r = cfg.retraction
    rest = sc.liver_surface_vertices_base()[probe.target_vertex]
    pushes = []
    while sc.time_s < 30.0:
        sc.step(sc.home_q)
        if int(round(sc.time_s * 1000)) % 100 == 0:
            vmax = max(vmax, float(np.abs(sc.data.qvel).max()))
            if r.start_s + r.ramp_s + 0.3 < sc.time_s < r.start_s + r.ramp_s + r.hold_s:
                v = sc.liver_surface_vertices_base()[probe.target_vertex]
                pushes.append((v - rest) @ probe.dir_liver)
    # the push rides on the breathing liver: measured in the moving base frame
    assert np.mean(pushes) == pytest.approx(r.depth_m, rel=0.15)
    assert np.isfinite(sc.data.qpos).all() and np.isfinite(sc.data.qvel).all()
    assert all(w.number == 0 for w in sc.data.warning), [w.number for w in sc.data.warning]
    assert vmax < 1.0  # m/s or rad/s: no blow-up
    # still breathing around the rest pose (no drift): within the breathing amplitude
    V = sc.liver_surface_vertices_liver()
    assert np.abs(V.mean(axis=0) - sc.liver_local.vertices.mean(axis=0)).max() < 0.012


def test_breathing_waveform_is_cos4():
    from lapservo.scene.deform import Breathing

    class H:
        R_world_liver = np.eye(3)
        p_world_liver = np.zeros(3)

    b = Breathing(H, amplitude_m=0.01, rate_hz=0.25)
    assert b.phase(0.0) == 0.0 and b.phase(2.0) == pytest.approx(1.0)
    assert b.phase(1.0) == pytest.approx(1 - np.cos(np.pi * 0.25) ** 4)
    assert BreathingSection().amplitude_m == 0.010


def test_reset_restores_rest_and_runs_are_deterministic():
    cfg = load_scene_config(SCENES / "retraction.toml")
    cfg = replace(cfg, arm=ArmSection(kind="free"))
    sc = build_scene(cfg)
    probe = next(d for d in sc.drivers if isinstance(d, Probe))
    t_hold = probe.start_s + probe.ramp_s + 0.5

    def run():
        _run(sc, t_hold, every_s=0.1, fn=lambda s: 0)
        return sc.liver_surface_vertices_world(), sc.data.mocap_pos[sc.probe_mocap].copy()

    V1, p1 = run()
    sc.reset()
    assert sc.time_s == 0.0
    np.testing.assert_allclose(sc.liver_surface_vertices_world(), sc.liver.vertices, atol=1e-9)
    np.testing.assert_allclose(sc.data.mocap_pos[sc.probe_mocap], probe.park_world)
    V2, p2 = run()
    np.testing.assert_array_equal(V1, V2)
    np.testing.assert_array_equal(p1, p2)


# ----------------------------------------------------------------------------- configure()


def _free_force_scene(young_pa):
    cfg = replace(SceneConfig(), arm=ArmSection(kind="free"),
                  forces=[ForceItem(region="left_lobe", force_n=(0.0, 0.0, -0.5), start_s=0.0,
                                    end_s=1.0)])
    cfg = replace(cfg, liver=replace(cfg.liver, young_pa=young_pa))
    return build_scene(cfg)


def _pushed(sc, t_end=0.4):
    sc.reset()
    _run(sc, t_end, every_s=0.1, fn=lambda s: 0)
    return sc.liver_surface_vertices_liver() - sc.liver_local.vertices


def test_flex_stiffness_carries_youngs_modulus_in_the_compiled_model():
    """Scaling mjModel.flex_stiffness by E'/E gives the deformation of a liver compiled with E'
    (what ClosedLoop.reset does for randomize.liver_young_pa), and the liver really is softer."""
    sc = _free_force_scene(5000.0)
    soft = _free_force_scene(3000.0)
    K0 = sc.model.flex_stiffness.copy()
    np.testing.assert_allclose(soft.model.flex_stiffness, K0 * 0.6, rtol=1e-12, atol=0)
    d_stiff = _pushed(sc)
    sc.model.flex_stiffness[:] = K0 * (3000.0 / 5000.0)
    d_scaled = _pushed(sc)
    d_soft = _pushed(soft)
    np.testing.assert_allclose(d_scaled, d_soft, atol=1e-9)
    left = sc.liver.regions["left_lobe"]
    assert abs(d_scaled[left, 2].mean()) > 1.3 * abs(d_stiff[left, 2].mean())
    sc.model.flex_stiffness[:] = K0
    np.testing.assert_array_equal(_pushed(sc), d_stiff)


def test_breathing_configure_and_phase():
    from lapservo.scene.deform import Breathing

    class H:
        R_world_liver = np.eye(3)
        p_world_liver = np.zeros(3)

    a = Breathing(H, amplitude_m=0.01, rate_hz=0.25, lateral_ratio=0.5, ap_ratio=0.4)
    b = Breathing(H, amplitude_m=0.02, rate_hz=0.2, lateral_ratio=1.0, ap_ratio=0.1, start_s=1.0)
    b.configure(amplitude_m=0.01, rate_hz=0.25, lateral_ratio=0.5, ap_ratio=0.4, start_s=0.0)
    for t in (0.0, 0.3, 1.7, 3.1):
        np.testing.assert_array_equal(a.offset_liver(t), b.offset_liver(t))
    b.configure(phase=0.5)  # full inhale at t = 0, a quarter period later end-exhale again
    assert b.phase(0.0) == pytest.approx(1.0)
    assert b.phase(2.0) == pytest.approx(0.0, abs=1e-12)
    assert b.phase(1.0) == pytest.approx(a.phase(3.0))
    b.configure(amplitude_m=0.0)
    assert not b.offset_liver(0.0).any()


def test_probe_configure_equals_a_probe_built_for_the_new_region(breathing_scene):
    from lapservo.scene.compose import make_drivers

    sc = breathing_scene
    cfg = sc.cfg
    park = sc.model.body_pos[sc.model.body("probe").id].copy()

    def probe(region, depth, start):
        r = replace(cfg.retraction, enabled=True, region=region, depth_m=depth, start_s=start)
        ds = make_drivers(replace(cfg, retraction=r), sc.handles, sc.liver_local, sc.probe_mocap,
                          park)
        return next(d for d in ds if isinstance(d, Probe))

    p = probe("superior_medial", 0.022, 1.0)
    want = probe("left_lobe", 0.015, 0.4)
    mesh = sc.liver_local
    ids = mesh.regions["left_lobe"]
    from lapservo.scene.deform import region_centre_vertex

    p.configure(depth_m=0.015, start_s=0.4, region_ids=ids,
                direction_liver=-mesh.vertex_normals()[region_centre_vertex(mesh.vertices, ids)])
    assert p.target_vertex == want.target_vertex and p.clearance_m == want.clearance_m
    for t in (0.0, 0.5, 1.2, 2.0, 3.0):
        np.testing.assert_array_equal(p.tip_center_liver(t), want.tip_center_liver(t))
    assert p.active(0.5) and not p.active(0.3)


def test_region_force_configure_scales_the_node_forces(breathing_scene):
    from lapservo.scene.deform import RegionForce

    sc = breathing_scene
    ids = sc.liver_local.regions["left_lobe"]
    f = RegionForce(sc.handles, ids, (0.0, 0.0, -0.5))
    g = RegionForce(sc.handles, ids, (0.0, 0.0, -1.0))
    half = f.node_force_world.copy()
    f.configure(force_n=(0.0, 0.0, -1.0))
    np.testing.assert_array_equal(f.node_force_world, g.node_force_world)
    np.testing.assert_allclose(f.node_force_world, 2.0 * half, rtol=1e-15)
    f.configure(start_s=2.0, end_s=3.0)
    assert (f.start_s, f.end_s) == (2.0, 3.0)
