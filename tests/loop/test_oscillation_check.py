"""The oscillation check tells following from oscillating (issue 20, item 4): a feedback twist
above ``health.max_feedback_rms_*`` is flagged only when the loop does not follow the organ, its
ROI error more than ``health.max_following_ratio`` of the organ's own motion
(``roi_motion_px``). Real runs of scenes/harsh.toml: the thesis controller following 15 mm,
0.3 Hz breathing is not flagged; the same with gain 50 and 200 ms latency (a limit cycle) is."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lapservo.cli import load_cli_config
from lapservo.loop import run_closed_loop
from lapservo.loop.health import assess, following_ratio, oscillation_warnings
from lapservo.run_config import HealthSection

DT = 1 / 30


def _series(n: int, fb_vz: np.ndarray, err: np.ndarray, motion: np.ndarray | None) -> dict:
    s = {"t_s": list(np.arange(n) * DT), "roi_view_error_px": list(err)}
    for k in ("fb_vx_mm_s", "fb_vy_mm_s", "fb_wx_deg_s", "fb_wy_deg_s", "fb_wz_deg_s"):
        s[k] = [0.0] * n
    s["fb_vz_mm_s"] = list(fb_vz)
    if motion is not None:
        s["roi_motion_px"] = list(motion)
    return s


def test_a_large_twist_is_flagged_only_when_the_error_is_not_well_below_the_motion():
    n, h = 300, HealthSection()
    t = np.arange(n) * DT
    vz = 20.0 * np.sin(2 * np.pi * 0.3 * t)  # RMS 14 mm/s > 10
    motion = 60.0 * np.abs(np.sin(2 * np.pi * 0.3 * t))
    follows = _series(n, vz, 0.3 * motion, motion)
    assert following_ratio(follows, DT, h.settle_s) == pytest.approx(0.3, rel=1e-9)
    assert oscillation_warnings(follows, DT, h) == [] and assess(follows, DT, h) == []
    fights = _series(n, vz, 0.8 * motion, motion)
    w = oscillation_warnings(fights, DT, h)
    assert len(w) == 1 and "vz" in w[0] and "0.80 of the organ's own motion" in w[0]
    # the bound on the twist is untouched: a small twist is never flagged
    assert oscillation_warnings(_series(n, 0.5 * vz, 0.8 * motion, motion), DT, h) == []
    # a still organ: any large twist is an oscillation; no motion series: the RMS alone
    assert len(oscillation_warnings(_series(n, vz, 0.3 * motion, 0 * motion), DT, h)) == 1
    w_old = oscillation_warnings(_series(n, vz, 0.3 * motion, None), DT, h)
    assert len(w_old) == 1 and "organ" not in w_old[0]
    # the ratio bound is a key: 0.2 flags the following run too
    assert len(oscillation_warnings(follows, DT, dataclasses.replace(h, max_following_ratio=0.2)))


def _harsh(seed: int, *sets: str) -> dict:
    cfg = load_cli_config("harsh", ["recording.enabled=false", "run.seconds=6", *sets])
    return run_closed_loop(cfg, None, seed=seed).series


def _fb_rms_mm_s(s: dict, h: HealthSection) -> float:
    skip = int(round(h.settle_s / DT))
    return max(float(np.sqrt(np.nanmean(np.square(s[k][skip:]))))
               for k in ("fb_vx_mm_s", "fb_vy_mm_s", "fb_vz_mm_s"))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_following_harsh_breathing_is_not_flagged_and_a_limit_cycle_is(seed):
    h = HealthSection()
    follow = _harsh(seed)
    # the twist is above the bound (the RMS alone would flag it) but the loop follows
    assert _fb_rms_mm_s(follow, h) > h.max_feedback_rms_mm_s
    assert following_ratio(follow, DT, h.settle_s) < 0.45
    assert oscillation_warnings(follow, DT, h) == []
    cycle = _harsh(seed, "controller.gain=50", "controller.latency_s=0.2")
    assert _fb_rms_mm_s(cycle, h) > h.max_feedback_rms_mm_s
    assert following_ratio(cycle, DT, h.settle_s) > 0.55
    w = oscillation_warnings(cycle, DT, h)
    assert w and all("not following it" in x for x in w)
