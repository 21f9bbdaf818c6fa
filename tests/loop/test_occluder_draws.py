"""``[randomize]`` draws the occluders' onset and path (issue 20, item 5): appended to the
section, so a seed's other draws are what they were; read by the OccluderInitializer, which
moves the instrument's schedule in the built scene."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lapservo.config import ConfigError, config_from_dict
from lapservo.loop import ClosedLoop
from lapservo.scenario import RandomizeSection, draw
from lapservo.scene.occluder import PARK_WORLD, Occluder

OCC = {"start_s": 0.2, "end_s": 1.2, "path_u": [1.6, 0.0, 0.0, 1.6], "path_v": [0.1] * 4,
       "axis_cam": [0.75, -0.35, -0.55]}
DRAWS = {"occluder_start_s": [0.1, 0.4], "occluder_path_du": [-0.3, 0.3],
         "occluder_path_dv": [-0.2, 0.2]}


def _cfg(randomize: dict, occluders=(OCC,)):
    return config_from_dict({
        "name": "t_occl_draw", "liver": {"target_vertices": 1500},
        "physics": {"timestep_s": 0.002}, "breathing": {"enabled": True},
        "plan": {"kind": "hold", "duration_s": 2.0}, "recording": {"enabled": False},
        "run": {"seconds": 0.6}, "occluders": list(occluders),
        "randomize": {"enabled": True, "breathing_phase": [0.0, 1.0], **randomize},
    }, "<test>")


def test_the_occluder_draws_keep_the_other_draws_and_depend_on_the_seed():
    cfg = _cfg(DRAWS)
    base = dataclasses.replace(cfg.randomize, occluder_start_s=None, occluder_path_du=None,
                               occluder_path_dv=None)
    for seed in range(5):  # appended: the seed's other values are those drawn without them
        assert draw(cfg.randomize, cfg, seed).breathing_phase == draw(base, cfg, seed).breathing_phase
    onsets = [draw(cfg.randomize, cfg, s).occluder_start_s for s in range(8)]
    assert len(set(onsets)) == 8 and all(0.1 <= x <= 0.4 for x in onsets)
    assert draw(cfg.randomize, cfg, 3) == draw(cfg.randomize, cfg, 3)
    with pytest.raises(ConfigError, match=r"randomize\.occluder_start_s.*\[\[occluders\]\]"):
        draw(RandomizeSection(enabled=True, occluder_start_s=(0.0, 1.0)),
             dataclasses.replace(cfg, occluders=[]), 0)


def test_the_drawn_onset_and_path_move_the_instrument_in_the_scene():
    with ClosedLoop(_cfg(DRAWS)) as lp:
        occ = next(d for d in lp.scene.drivers if isinstance(d, Occluder))
        seen = {}
        for seed in (0, 1, 0):
            ep = lp.reset(seed)
            sc = ep.info["scenario"]
            onset, du = sc["occluder_start_s"], sc["occluder_path_du"]
            assert occ.item.start_s == pytest.approx(onset)
            assert occ.item.end_s == pytest.approx(onset + 1.0)  # the duration kept
            assert occ.item.path_u[1] == pytest.approx(du)
            assert occ.tip_world(onset - 0.01) is None and occ.tip_world(onset + 0.01) is not None
            parked = []
            while not lp.done:  # the physics drives the body on the drawn schedule
                t = lp.step().t_s
                parked.append((t, bool(np.all(lp.scene.data.mocap_pos[occ.mocap_id] == PARK_WORLD))))
            # a frame's physics runs over [t, t + 1/30]: parked until the onset, then in view
            assert all(p for t, p in parked if t + 1 / 30 < onset - 1e-6)
            assert not any(p for t, p in parked if t > onset + 1e-6)
            seen.setdefault(seed, []).append((onset, occ.item.path_u, occ.item.path_v))
        assert seen[0][0] == seen[0][1]  # the same seed: the same onset and path
        assert seen[0][0][0] != seen[1][0][0]  # another seed: another onset
