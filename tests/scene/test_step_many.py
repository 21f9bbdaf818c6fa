"""``Scene.step_many``: n physics steps in one GIL-free MuJoCo rollout give the same state as n
``Scene.step`` calls, bit for bit (the loop's physics stage uses it)."""

from __future__ import annotations

import threading
import time

import numpy as np

from lapservo.config import ForceItem, RetractionSection, SceneConfig
from lapservo.scene import build_scene

FIELDS = ("time", "qpos", "qvel", "act", "qacc_warmstart", "ctrl", "mocap_pos", "mocap_quat",
          "xfrc_applied", "xpos", "xquat", "flexvert_xpos", "qacc", "efc_force")


def _cfg() -> SceneConfig:
    """Breathing, the probe pushing from 0.05 s and a region force: every driver acts."""
    return SceneConfig(
        retraction=RetractionSection(enabled=True, start_s=0.05, ramp_s=0.2, hold_s=0.3),
        forces=[ForceItem(region="left_lobe", force_n=(0.0, 0.0, -0.5), start_s=0.1, end_s=0.4)],
    )


def test_step_many_is_step_bit_for_bit():
    a, b = build_scene(_cfg()), build_scene(_cfg())
    rng = np.random.default_rng(3)
    n = 17
    for frame in range(20):  # 0.68 s: approach, contact, force on and off
        q = a.home_q + 0.02 * np.sin(frame / 4.0)
        qs = q + np.arange(1, n + 1)[:, None] * 1e-4 * rng.standard_normal(len(q))
        qd = 0.01 * rng.standard_normal(len(q))
        for j in range(n):
            a.step(qs[j], qd)
        b.step_many(qs, qd)
        for f in FIELDS:
            x, y = np.asarray(getattr(a.data, f)), np.asarray(getattr(b.data, f))
            assert np.array_equal(x, y), f"{f} differs after frame {frame}"
    assert a.data.ncon > 0  # the probe was in contact: the constraint path was exercised
    assert [w.number for w in a.data.warning] == [w.number for w in b.data.warning]


def test_step_many_without_a_command_and_zero_steps():
    a, b = build_scene(_cfg()), build_scene(_cfg())
    b.step_many(n=0)
    assert b.data.time == 0.0
    for _ in range(5):
        a.step()
    b.step_many(n=5)
    assert np.array_equal(a.data.qpos, b.data.qpos) and a.data.time == b.data.time


def test_other_threads_run_while_it_steps():
    """The rollout releases the GIL: a pure-Python thread gets work done during it (with
    mj_step called from Python it would not)."""
    sc = build_scene(_cfg())
    stop, count = threading.Event(), [0]

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        time.sleep(0.01)
        c0 = count[0]
        sc.step_many(n=400)
        ran = count[0] - c0
    finally:
        stop.set()
        t.join()
    assert ran > 1000, ran



def test_warning_counts_from_before_are_kept():
    """The rollout zeroes MuJoCo's warning counters; step_many gives them back."""
    sc = build_scene(_cfg())
    sc.data.warning.number[2] = 3
    sc.data.warning.lastinfo[2] = 11
    sc.step_many(n=5)
    assert sc.data.warning.number[2] == 3 and sc.data.warning.lastinfo[2] == 11
    assert sc.data.warning.number.sum() == 3
