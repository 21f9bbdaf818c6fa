"""Behaviour of lapservo.scenario that its mutants changed unseen (docs/reliability.md,
"Mutation testing"): which stream a seed's draw and its retries take, every choice reachable,
sections left as the scene's own objects, the occluders' onset and path shifts one by one, and
the ``--seed`` note's exact text. Pure configuration: no simulator."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from lapservo.config import load_config
from lapservo.occluder_config import OccluderItem
from lapservo.resources import scene_path
from lapservo.scenario import (
    SCENARIO_STREAM,
    RandomizeSection,
    Scenario,
    apply,
    draw,
    moved_occluders,
    scenario_rng,
    seed_note,
)


def _cfg(*sets):
    return load_config(scene_path("randomized"), list(sets))


# ---------------------------------------------------------------- draw

def test_a_seeds_draw_and_its_retries_take_their_own_streams():
    cfg = _cfg()
    sec = cfg.randomize
    first = draw(sec, cfg, 5)
    assert first == draw(sec, cfg, 5, attempt=0)
    # attempt 0 is the seed's scenario stream, drawn as from that Generator
    assert dataclasses.replace(draw(sec, cfg, scenario_rng(5)), seed=5) == first
    assert draw(sec, cfg, scenario_rng(5)).seed is None  # a caller's Generator: no seed
    retries = [draw(sec, cfg, 5, attempt=a) for a in (1, 2)]
    assert retries[0] != first and retries[1] != retries[0]
    for a, r in zip((1, 2), retries, strict=True):  # the seed's attempt-th other stream
        g = np.random.default_rng([SCENARIO_STREAM, 5, a])
        assert dataclasses.replace(draw(sec, cfg, g), seed=5) == r
        assert r.seed == 5


def test_every_choice_can_be_drawn():
    cfg = _cfg()
    sec = dataclasses.replace(cfg.randomize, plan_kinds=("hold", "sweep", "circle"))
    kinds = {draw(sec, cfg, s).plan_kind for s in range(40)}
    assert kinds == {"hold", "sweep", "circle"}


# ---------------------------------------------------------------- apply

def test_apply_leaves_the_undrawn_sections_as_the_scenes_own():
    cfg = _cfg()
    e = apply(Scenario(seed=0), cfg)
    for name in ("breathing", "retraction", "liver", "tracker", "plan"):
        assert getattr(e, name) is getattr(cfg, name), name  # not a copy


def test_a_drawn_breathing_amplitude_turns_the_breathing_on_and_the_direction_is_written():
    cfg = _cfg("breathing.enabled=false")
    assert not cfg.breathing.enabled
    e = apply(Scenario(seed=0, breathing_amplitude_m=0.01, plan_direction_deg=33.0), cfg)
    assert e.breathing.enabled is True and e.breathing.amplitude_m == 0.01
    assert e.plan.direction_deg == 33.0
    e = apply(Scenario(seed=0, breathing_rate_hz=0.3), cfg)  # the rate alone: still off
    assert e.breathing.enabled is False and e.breathing.rate_hz == 0.3


# ---------------------------------------------------------------- moved_occluders

ITEMS = [OccluderItem(start_s=1.0, end_s=2.0, path_u=(-1.0, 1.0), path_v=(0.1, 0.2)),
         OccluderItem(start_s=1.5, end_s=3.0, path_u=(0.5, 0.0), path_v=(-0.3, 0.3))]


def _moved(**drawn):
    return moved_occluders(ITEMS, Scenario(seed=0, **drawn))


def test_occluders_are_the_scenes_own_when_nothing_is_drawn():
    assert moved_occluders(ITEMS, Scenario(seed=0)) is ITEMS
    assert moved_occluders([], Scenario(seed=0, occluder_start_s=0.5)) == []


def test_the_drawn_onset_shifts_every_occluder_keeping_durations_and_paths():
    m = _moved(occluder_start_s=0.25)
    assert [(o.start_s, o.end_s) for o in m] == [(0.25, 1.25), (0.75, 2.25)]
    assert [o.path_u for o in m] == [o.path_u for o in ITEMS]
    assert [o.path_v for o in m] == [o.path_v for o in ITEMS]


def test_each_drawn_path_shift_moves_only_its_own_coordinate():
    m = _moved(occluder_path_du=0.5)
    assert [(o.start_s, o.end_s) for o in m] == [(1.0, 2.0), (1.5, 3.0)]  # the onset kept
    assert m[0].path_u == pytest.approx((-0.5, 1.5)) and m[1].path_u == pytest.approx((1.0, 0.5))
    assert [o.path_v for o in m] == [o.path_v for o in ITEMS]
    m = _moved(occluder_path_dv=0.2)
    assert [(o.start_s, o.end_s) for o in m] == [(1.0, 2.0), (1.5, 3.0)]
    assert [o.path_u for o in m] == [o.path_u for o in ITEMS]
    assert m[0].path_v == pytest.approx((0.3, 0.4)) and m[1].path_v == pytest.approx((-0.1, 0.5))
    m = _moved(occluder_start_s=2.0, occluder_path_du=-0.1, occluder_path_dv=-0.2)
    assert m[1].start_s == 2.5 and m[1].path_u == pytest.approx((0.4, -0.1))
    assert m[1].path_v == pytest.approx((-0.5, 0.1))


# ---------------------------------------------------------------- seed_note

NOTE = ("note: scene 'x' has no [randomize] section enabled: --seed only seeds the tracker "
        "noise and dropout")
QUIET = " (none configured here, so the run does not depend on it)"
SEE = "; see scenes/randomized.toml"


def _scene(noise=0.0, dropout=0.0, **kw):
    return SimpleNamespace(name="x", tracker=SimpleNamespace(pixel_noise_px=noise,
                                                             dropout=dropout), **kw)


def test_the_seed_note_says_whether_the_seed_changes_anything():
    assert seed_note(_scene()) == NOTE + QUIET + SEE  # a config without a [randomize]
    off = RandomizeSection(breathing_phase=(0.0, 1.0))  # ranges, but not enabled
    assert off.randomizes_anything
    assert seed_note(_scene(randomize=off)) == NOTE + QUIET + SEE
    assert seed_note(_scene(noise=0.5, randomize=off)) == NOTE + SEE  # noise: the seed counts
    assert seed_note(_scene(dropout=0.1)) == NOTE + SEE
    on = dataclasses.replace(off, enabled=True)
    assert seed_note(_scene(randomize=on)) is None
    assert seed_note(_scene(randomize=RandomizeSection(enabled=True))) == NOTE + QUIET + SEE


# ---------------------------------------------------------------- refusals, word for word

def test_a_probability_of_one_always_draws_the_retraction():
    cfg = _cfg()
    sec = dataclasses.replace(cfg.randomize, retraction_probability=1.0)
    assert all(draw(sec, cfg, s).retraction is True for s in range(10))
    sec = dataclasses.replace(cfg.randomize, retraction_probability=0.0)
    assert all(draw(sec, cfg, s).retraction is False for s in range(10))


def test_bad_choices_are_refused_naming_their_key():
    with pytest.raises(ValueError, match=r"^key 'plan_kinds' = \['waypoints'\]: choose from"):
        RandomizeSection(plan_kinds=("waypoints",))
    with pytest.raises(ValueError, match=r"^key 'retraction_regions' = \['spleen'\]: choose"):
        RandomizeSection(retraction_regions=("spleen",))


def test_cross_section_refusals_name_their_key_word_for_word():
    from lapservo.config import ConfigError
    from lapservo.scenario import check_randomize

    cfg = _cfg("retraction.enabled=false", "randomize.enabled=false")
    with pytest.raises(ConfigError, match=r"^key 'randomize.retraction_regions' needs "
                       r"\[retraction\] enabled = true in the scene$"):
        check_randomize(RandomizeSection(retraction_regions=("left_lobe",)), cfg)
    no_forces = dataclasses.replace(_cfg(), forces=[])
    with pytest.raises(ConfigError, match=r"^key 'randomize.force_scale' needs at least one "
                       r"\[\[forces\]\] item$"):
        check_randomize(RandomizeSection(force_scale=(0.5, 1.0)), no_forces)


def test_the_start_insertion_is_checked_against_the_range_at_its_ends():
    from lapservo.config import ConfigError
    from lapservo.scenario import check_randomize

    # binary fractions: home 62.5 mm, range [15.625, 109.375] mm; -46.875 / +46.875 mm reach
    # its ends exactly, and are allowed
    cfg = _cfg("arm.home_insertion_depth_m=0.0625", "ik.insertion_range_m=[0.015625, 0.109375]")
    check_randomize(RandomizeSection(start_insertion_mm=(-46.875, 46.875)), cfg)
    # the message's numbers in mm, rounded (chosen so that a factor of 1.001 would show)
    cfg = _cfg("arm.home_insertion_depth_m=0.12045", "ik.insertion_range_m=[0.30045, 0.40045]",
               "randomize.enabled=false")
    with pytest.raises(ConfigError) as e:
        check_randomize(RandomizeSection(start_insertion_mm=(120.0, 130.0)), cfg)
    assert str(e.value) == (
        "key 'randomize.start_insertion_mm' = [120.0, 130.0]: the start depth spans [240, 250] "
        "mm, outside ik.insertion_range_m [300, 400] mm (home 120 mm)")


def test_a_range_key_is_an_undrawn_pair_within_its_declared_range():
    """`_rng` builds each [randomize] range key; called here, at test time, since the class's
    own keys are built at import."""
    from lapservo.scenario import _rng

    f = _rng("a range", (0.0, 0.5))
    assert f.default is None
    assert dict(f.metadata) == {"range": (0.0, 0.5), "choices": None, "length": 2,
                                "doc": "a range"}
    assert dataclasses.fields(RandomizeSection)[1].metadata["length"] == 2
