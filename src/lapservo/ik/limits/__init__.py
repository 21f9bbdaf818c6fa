"""Hard limits of the scope IK (besides mink's ConfigurationLimit and VelocityLimit)."""

from lapservo.ik.limits.insertion_depth_limit import InsertionDepthLimit
from lapservo.ik.limits.joint_acceleration_limit import JointAccelerationLimit
from lapservo.ik.limits.keep_out_limit import KeepOutLimit
from lapservo.ik.limits.scope_speed_limit import ScopeSpeedLimit

__all__ = ["InsertionDepthLimit", "JointAccelerationLimit", "KeepOutLimit", "ScopeSpeedLimit"]
