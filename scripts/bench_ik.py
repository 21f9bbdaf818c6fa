"""Benchmark the laparoscope IK: solve time per period, and RCM / tracking of the simulated arm.

    MUJOCO_GL=egl .venv/bin/python scripts/bench_ik.py [--out out/bench_ik.json] [--seconds 8]

Part 1: median / p95 time of one ``ScopeIK.step`` (mink QP with daqp) along a circular survey
about the trocar, for both scope types, with and without keep-out regions.
Part 2: the arm-only MuJoCo model driven at 30 Hz by the IK (measured q fed back) on the same
survey (started at full speed, and once ramped in over 0.5 s), with three command modes: position targets only (held per period, no feed-forward, no
acceleration cap), position ramp + velocity feed-forward, and that plus the IK's joint
acceleration cap (the default). Reports the RCM error at every physics step, the camera's
deviation from the IK's predicted pose at the end of each period, and at the end of the run
from the path the commanded twists integrate to (open-loop accuracy).
Prints markdown tables and writes JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from lapservo.geometry import integrate_twist, pose_error
from lapservo.ik import HalfSpace, IKConfig, ScopeIK, Sphere
from lapservo.scene.arm import ArmConfig, arm_handles, build_arm_only_model, home_scope_pose

DT = 1.0 / 30.0


def survey_twist(ik: ScopeIK, q: np.ndarray, t: float, amp_deg: float = 15.0) -> np.ndarray:
    """Circular survey about the trocar (15 deg/s pan/tilt, slow roll, depth in and out)."""
    w = math.radians(amp_deg) * np.array(
        [math.sin(2 * math.pi * 0.25 * t), math.cos(2 * math.pi * 0.25 * t), 0.3]
    )
    return ik.feasible_twist(q, w, 0.01 * math.cos(t))


def bench_solve(scope_type: str, keep_out: bool, n: int) -> dict:
    cfg = ArmConfig(scope_type=scope_type)
    pose = home_scope_pose(cfg)
    regions = []
    if keep_out:
        tip, a = pose["tip_world"], pose["shaft_axis_world"]
        regions = [HalfSpace(tuple(tip + 0.06 * a), tuple(-a)), Sphere(tuple(tip + 0.1 * a), 0.03)]
    ik = ScopeIK(cfg, pose["trocar_world"], keep_out=regions)
    q = ik.q_home.copy()
    times, rcm = [], []
    for k in range(n):
        t0 = time.perf_counter()
        res = ik.step(q, survey_twist(ik, q, k * DT), DT)
        times.append(time.perf_counter() - t0)
        rcm.append(res.rcm_error_m)
        q = res.q_cmd
    times = np.array(times[5:]) * 1e3
    return {
        "scope_type": scope_type,
        "keep_out_regions": len(regions),
        "steps": n,
        "median_ms": float(np.median(times)),
        "p95_ms": float(np.percentile(times, 95)),
        "max_rcm_error_mm_kinematic": float(max(rcm) * 1e3),
    }


def bench_sim(
    mode: str, timestep_s: float, seconds: float, ramp_s: float = 0.0, scope_type: str = "30deg"
) -> dict:
    cfg = ArmConfig(scope_type=scope_type)
    accel = 3.0 if mode == "pos+vel+accel_cap" else 1000.0
    ik = ScopeIK(cfg, home_scope_pose(cfg)["trocar_world"], IKConfig(joint_accel_max_rad_s2=accel))
    model = build_arm_only_model(cfg, timestep_s=timestep_s)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    h = arm_handles(model)
    n_sub = round(DT / timestep_s)
    rcm, dev_mm, torque = [], [], []
    T_open_loop = h.T_world_cam(data)
    t0 = time.perf_counter()
    for k in range(int(seconds / DT)):
        q = h.q(data)
        ramp = min(1.0, k * DT / ramp_s) if ramp_s > 0 else 1.0
        twist = survey_twist(ik, q, k * DT) * ramp
        T_open_loop = integrate_twist(T_open_loop, twist, DT)
        res = ik.step(q, twist, DT)
        for i in range(n_sub):
            if mode == "pos_only":
                h.set_command(data, res.q_cmd, None)
            else:
                h.set_command(data, res.q_target_at((i + 1) * timestep_s), res.qd_cmd)
            mujoco.mj_step(model, data)
            rcm.append(ik.rcm_error(h.q(data)))
            torque.append(np.abs(data.qfrc_actuator).max())
        dev_mm.append(pose_error(h.T_world_cam(data), res.T_world_cam)[0] * 1e3)
    wall = time.perf_counter() - t0
    rcm_mm = np.array(rcm) * 1e3
    ol_m, ol_rad = pose_error(h.T_world_cam(data), T_open_loop)
    return {
        "mode": mode,
        "timestep_s": timestep_s,
        "ramp_in_s": ramp_s,
        "sim_seconds": seconds,
        "rcm_error_mm_max": float(rcm_mm.max()),
        "rcm_error_mm_p95": float(np.percentile(rcm_mm, 95)),
        "rcm_error_mm_mean": float(rcm_mm.mean()),
        "cam_vs_ik_mm_max": float(max(dev_mm)),
        "cam_vs_ik_mm_mean": float(np.mean(dev_mm)),
        "cam_vs_commanded_path_mm_end": float(ol_m * 1e3),
        "cam_vs_commanded_path_deg_end": float(np.degrees(ol_rad)),
        "peak_joint_torque_nm": float(max(torque)),
        "real_time_factor": float(seconds / wall),
    }


def _table(rows: list[dict], cols: list[str]) -> str:
    def fmt(v):
        return f"{v:.3f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r[c]) for c in cols) + " |" for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench_ik.json"))
    ap.add_argument("--steps", type=int, default=300, help="IK steps per solve-time case")
    ap.add_argument("--seconds", type=float, default=8.0, help="simulated seconds per case")
    args = ap.parse_args(argv)

    solve = [
        bench_solve(st, ko, args.steps) for st in ("0deg", "30deg") for ko in (False, True)
    ]
    sims = [
        bench_sim(mode, ts, args.seconds, ramp)
        for ts in (0.001, 0.002)
        for mode, ramp in (
            ("pos_only", 0.0), ("pos+vel", 0.0), ("pos+vel+accel_cap", 0.0),
            ("pos+vel+accel_cap", 0.5),
        )
    ]
    print("## IK solve time per period (one mink QP, daqp)\n")
    print(_table(solve, ["scope_type", "keep_out_regions", "steps", "median_ms", "p95_ms",
                         "max_rcm_error_mm_kinematic"]))
    print("\n## Simulated arm (arm-only model), circular survey at 15 deg/s, IK at 30 Hz\n")
    print(_table(sims, ["mode", "timestep_s", "ramp_in_s", "rcm_error_mm_max", "rcm_error_mm_p95",
                        "cam_vs_ik_mm_max", "cam_vs_commanded_path_mm_end",
                        "cam_vs_commanded_path_deg_end", "peak_joint_torque_nm",
                        "real_time_factor"]))
    result = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "python": platform.python_version(), "mujoco": mujoco.__version__},
        "ik_solve": solve,
        "simulated_tracking": sims,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
