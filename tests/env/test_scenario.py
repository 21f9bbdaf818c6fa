"""Seeded scenarios: the [randomize] section, draw/apply, and ClosedLoop.reset applying a drawn
scenario to the built model (drivers, stiffness, tracker noise, plan, start pose)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from lapservo.config import ConfigError, config_from_dict, load_config
from lapservo.geometry import pose_error
from lapservo.loop import run_closed_loop
from lapservo.resources import scene_path
from lapservo.scenario import RandomizeSection, Scenario, apply, draw, seed_note
from lapservo.scene import deform
from lapservo.tracking.noise import NoisyTracker
from lapservo.trajectory import RCMPose
from tests.env.conftest import short


def _cfg(*sets):
    return load_config(scene_path("randomized"), list(sets))


@pytest.mark.slow
def test_same_seed_same_scenario_bit_for_bit_and_different_seeds_differ():
    cfg = _cfg()
    a, b = draw(cfg.randomize, cfg, 7), draw(cfg.randomize, cfg, 7)
    assert a == b and json.dumps(a.as_dict()) == json.dumps(b.as_dict())
    others = [draw(cfg.randomize, cfg, s) for s in range(8)]
    amps = {s.breathing_amplitude_m for s in others}
    assert len(amps) == 8 and len({s.liver_young_pa for s in others}) == 8
    assert {s.plan_kind for s in others} <= {"hold", "sweep", "circle"}
    for s in others:  # every drawn value within its range
        assert 0.006 <= s.breathing_amplitude_m <= 0.014
        assert 3000.0 <= s.liver_young_pa <= 6000.0
        assert -3.0 <= s.start_pan_deg <= 3.0
        assert s.retraction_region in ("superior_medial", "left_lobe")


def test_a_new_range_does_not_change_the_other_draws():
    cfg = _cfg()
    r = dataclasses.replace(cfg.randomize, plan_direction_deg=None, tracker_dropout=None)
    a, b = draw(cfg.randomize, cfg, 3), draw(r, cfg, 3)
    assert b.plan_direction_deg is None and b.tracker_dropout is None
    assert a.breathing_amplitude_m == b.breathing_amplitude_m
    assert a.start_insertion_mm == b.start_insertion_mm and a.plan_kind == b.plan_kind


def test_apply_writes_the_config_level_values():
    cfg = _cfg()
    s = Scenario(seed=1, breathing_amplitude_m=0.012, retraction=False, retraction_region="left_lobe",
                 force_scale=2.0, liver_young_pa=4000.0, tracker_pixel_noise_px=0.3,
                 plan_kind="hold", plan_amplitude_m=0.003)
    e = apply(s, cfg)
    assert e.breathing.amplitude_m == 0.012 and e.breathing.rate_hz == cfg.breathing.rate_hz
    assert not e.retraction.enabled and e.retraction.region == "left_lobe"
    assert e.forces[0].force_n == tuple(2.0 * x for x in cfg.forces[0].force_n)
    assert e.liver.young_pa == 4000.0 and e.tracker.pixel_noise_px == 0.3
    assert (e.plan.kind, e.plan.amplitude_m) == ("hold", 0.003)
    assert apply(Scenario(seed=0), cfg) == cfg


def test_bad_randomize_sections_are_config_errors():
    with pytest.raises(ConfigError, match="randomize.*lo must be <= hi"):
        config_from_dict({"randomize": {"breathing_amplitude_m": [0.02, 0.01]}}, "t.toml")
    with pytest.raises(ConfigError, match="randomize.breathing_rate_hz"):
        config_from_dict({"randomize": {"breathing_rate_hz": [0.1, 5.0]}}, "t.toml")
    with pytest.raises(ConfigError, match="retraction_regions.*choose from"):
        config_from_dict({"randomize": {"retraction_regions": ["spleen"]}}, "t.toml")
    with pytest.raises(ConfigError, match="plan_kinds"):
        config_from_dict({"randomize": {"plan_kinds": ["waypoints"]}}, "t.toml")
    # cross-section checks: when the file loads (randomize enabled) and again when drawing
    bad = [({"retraction_depth_m": [0.01, 0.02]}, r"randomize.retraction_depth_m.*\[retraction\] enabled"),
           ({"start_insertion_mm": [-80.0, 0.0]}, "start_insertion_mm.*insertion_range_m"),
           ({"force_scale": [0.5, 1.0]}, "force_scale.*forces")]
    for table, msg in bad:
        with pytest.raises(ConfigError, match=msg):
            config_from_dict({"randomize": {"enabled": True, **table}}, "t.toml")
        cfg = config_from_dict({"randomize": table}, "t.toml")  # not enabled: not checked
        with pytest.raises(ConfigError, match=msg):
            draw(cfg.randomize, cfg, 0)
    assert not RandomizeSection().randomizes_anything


def test_seed_note_for_scenes_without_randomization():
    assert "only seeds the tracker noise" in seed_note(load_config(scene_path("combined")))
    assert seed_note(_cfg()) is None


def test_reset_applies_the_scenario_without_rebuilding(randomized_loop):
    loop = randomized_loop
    model, data = loop.scene.model, loop.scene.data
    K0 = model.flex_stiffness.copy()  # the compiled stiffness: no episode has rescaled it yet
    for seed in (4, 5):
        ep = loop.reset(seed)
        s = loop.scenario
        assert loop.scene.model is model and loop.scene.data is data  # not rebuilt
        assert ep.info["scenario"] == s.as_dict() and ep.info["scenario"]["seed"] == seed
        assert ep.info["plan"] == s.plan_kind
        br = next(d for d in loop.scene.drivers if isinstance(d, deform.Breathing))
        assert (br.amplitude_m, br.rate_hz, br.phase0) == (
            s.breathing_amplitude_m, s.breathing_rate_hz, s.breathing_phase)
        probe = next(d for d in loop.scene.drivers if isinstance(d, deform.Probe))
        if s.retraction:
            assert probe.depth_m == s.retraction_depth_m and probe.start_s == s.retraction_start_s
            region = loop.scene.liver_local.regions[s.retraction_region]
            assert probe.target_vertex in region
        else:
            assert probe.start_s == 1e9
        force = next(d for d in loop.scene.drivers if isinstance(d, deform.RegionForce))
        np.testing.assert_allclose(force.force_n, s.force_scale * np.array(loop.cfg.forces[0].force_n))
        np.testing.assert_allclose(model.flex_stiffness, K0 * (s.liver_young_pa / 5000.0), rtol=1e-12)
        assert isinstance(loop.tracker, NoisyTracker)
        assert loop.tracker.config.sigma_px == s.tracker_pixel_noise_px
        assert loop.tracker.config.dropout_prob == s.tracker_dropout
        assert loop.traj.kind == s.plan_kind and loop.traj.amplitude_m == s.plan_amplitude_m
        # the camera starts at the drawn offset about the trocar, on the trocar
        home = loop.scene.home_pose
        goal = loop.traj.frame.T_world_cam(RCMPose(
            *np.radians([s.start_pan_deg, s.start_tilt_deg, s.start_roll_deg]),
            home["insertion_depth_m"] + s.start_insertion_mm * 1e-3))
        d_m, d_rad = pose_error(loop.scene.T_world_cam(), goal)
        assert d_m < 5e-5 and d_rad < 5e-5
        rec = loop.step()
        assert rec.metrics["rcm_error_mm"] < 0.05
        assert rec.metrics["pose_deviation_mm"] > 0.5  # off the reference: the offset is real


@pytest.mark.slow
def test_same_seed_same_series_through_one_loop_and_the_scenario_in_metrics(tmp_path):
    cfg = _cfg(*short(0.4))
    a = run_closed_loop(cfg, tmp_path / "a", seed=11)
    from lapservo.loop import ClosedLoop

    with ClosedLoop(cfg) as loop:
        run_closed_loop(cfg, loop=loop, seed=12)
        b = run_closed_loop(cfg, loop=loop, seed=11)  # after another scenario: the same again
        c = run_closed_loop(cfg, loop=loop, seed=12)
    for k in ("roi_view_error_px", "rcm_error_mm", "tracker_error_px", "twist_lin_mm_s"):
        assert a.series[k] == b.series[k], k
    assert a.series["roi_view_error_px"] != c.series["roi_view_error_px"]
    m = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert m["scenario"] == draw(cfg.randomize, cfg, 11).as_dict()
    assert m["seed"] == 11


def test_default_scenes_are_untouched_by_the_scenario_machinery():
    cfg = load_config(scene_path("combined"), short(0.3))
    from lapservo.loop import ClosedLoop

    with ClosedLoop(cfg) as loop:
        ep = loop.reset(0)
        assert "scenario" not in ep.info and loop.scenario is None and loop.episode_cfg is cfg
