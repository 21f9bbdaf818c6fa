"""Which limits a configuration of the scope IK violates, as text (:meth:`ScopeIK.diagnose`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from lapservo.scene.arm_config import JOINT_NAMES

if TYPE_CHECKING:
    from lapservo.ik.scope_ik import ScopeIK


def diagnose(ik: ScopeIK, q: np.ndarray) -> str:
    """The joint ranges, insertion depth (mm) and keep-out margins (mm) that ``q`` (6,) rad
    violates, and the RCM error (mm), joined by ``"; "``. Updates ``ik``'s configuration."""
    ik._update(q)
    out = []
    for i, name in enumerate(JOINT_NAMES):
        if not ik.q_lower[i] <= q[i] <= ik.q_upper[i]:
            out.append(
                f"{name} = {q[i]:.3f} rad outside [{ik.q_lower[i]:.3f}, "
                f"{ik.q_upper[i]:.3f}]"
            )
    d = ik.depth_limit.depth(ik.configuration)
    lo, hi = ik.cfg.insertion_range_m
    if not lo <= d <= hi:
        out.append(f"insertion depth {d * 1e3:.1f} mm outside [{lo * 1e3:.0f}, {hi * 1e3:.0f}]")
    if ik.keep_out_limit.regions:
        dist = ik.keep_out_limit.distances(ik.configuration).min()
        if dist < ik.cfg.keep_out_margin_m:
            out.append(
                f"scope {dist * 1e3:.1f} mm from a keep-out region (margin "
                f"{ik.cfg.keep_out_margin_m * 1e3:.0f} mm)"
            )
    out.append(f"RCM error {ik._rcm_error_now() * 1e3:.2f} mm")
    return "; ".join(out)
