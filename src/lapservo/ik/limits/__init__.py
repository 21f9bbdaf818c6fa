"""Hard limits of the scope IK (besides mink's ConfigurationLimit and VelocityLimit).

The names load lazily on first use (PEP 562, :mod:`lapservo._lazy`).
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.ik.limits.insertion_depth_limit": ["InsertionDepthLimit"],
    "lapservo.ik.limits.joint_acceleration_limit": ["JointAccelerationLimit"],
    "lapservo.ik.limits.keep_out_limit": ["KeepOutLimit"],
    "lapservo.ik.limits.scope_speed_limit": ["ScopeSpeedLimit"],
})
