"""Differential IK of the arm-held laparoscope through a trocar (mink on the arm-only model).

One control period: given the measured joint angles ``q`` and a commanded camera twist
``twist_cam`` (OpenCV camera frame, docs/method.md conventions: ``T_world_cam <- T_world_cam @ exp(v dt)``),
:meth:`ScopeIK.step` solves one mink QP and returns joint targets plus the joint-speed
feed-forward for the position + velocity actuators of :mod:`lapservo.scene.arm`.

The QP (``dq`` over the 6 arm joints, ``v = dq / dt``):

- tasks (least squares): :class:`RcmTask` (trocar / remote centre of motion, heavy cost), a
  ``mink.FrameTask`` on the camera site whose target is the current camera pose moved by
  ``twist_cam * dt``, a tiny posture regularizer;
- limits (hard, linear inequalities): joint ranges (``mink.ConfigurationLimit``), joint speeds
  (``mink.VelocityLimit``), the scope speed caps :class:`ScopeSpeedLimit` (20 deg/s pan/tilt,
  30 deg/s roll, 35 mm/s insertion: LapGym's values, :class:`lapservo.trocar.ScopeSpeedCaps`),
  the insertion-depth range :class:`InsertionDepthLimit` (10-150 mm), the joint-acceleration cap
  :class:`JointAccelerationLimit` and :class:`KeepOutLimit` (tip and shaft points stay outside
  caller-given half-spaces / spheres / ellipsoids, e.g. around the liver).

Twists that the trocar forbids (lateral camera translation without the matching rotation) are
realized in the least-squares sense: the camera gets the closest RCM-feasible motion. Use
:func:`trocar_twist` (from :mod:`lapservo.trocar`) to build exactly feasible twists (rotation
about the trocar + insertion).

Frames: everything the caller passes or gets back is in the world frame of the scene; the arm's
base frame (pedestal foot) sits at ``T_world_base``. Scope frame: origin at the shaft base site,
+z along the shaft towards the tip (lapservo.scene.laparoscope).

Layout (as mink's): ``config`` (:class:`IKConfig`, no mink import), ``regions`` (keep-out
shapes), ``tasks/`` and ``limits/`` (one per module), ``shaft`` (trocar geometry of the shaft
frame they share), ``result`` (:class:`IKResult`), ``scope_ik`` (the :class:`ScopeIK` facade).
The mink-based names load MuJoCo on first use; the others (config, regions, result) do not.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

# Light (numpy only): imported at once, so that configs can be read without MuJoCo.
from lapservo.ik.config import IKConfig
from lapservo.ik.regions import Ellipsoid, HalfSpace, Region, Sphere
from lapservo.ik.result import IKResult
from lapservo.trocar import trocar_twist

# mink / MuJoCo: loaded on first use.
_LAZY = {
    "InsertionDepthLimit": "lapservo.ik.limits",
    "JointAccelerationLimit": "lapservo.ik.limits",
    "KeepOutLimit": "lapservo.ik.limits",
    "ScopeSpeedLimit": "lapservo.ik.limits",
    "RcmTask": "lapservo.ik.tasks",
    "ScopeIK": "lapservo.ik.scope_ik",
}

if TYPE_CHECKING:
    from lapservo.ik.limits import (
        InsertionDepthLimit,
        JointAccelerationLimit,
        KeepOutLimit,
        ScopeSpeedLimit,
    )
    from lapservo.ik.scope_ik import ScopeIK
    from lapservo.ik.tasks import RcmTask


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'lapservo.ik' has no attribute {name!r}")


__all__ = [
    "Ellipsoid",
    "HalfSpace",
    "IKConfig",
    "IKResult",
    "InsertionDepthLimit",
    "JointAccelerationLimit",
    "KeepOutLimit",
    "RcmTask",
    "Region",
    "ScopeIK",
    "ScopeSpeedLimit",
    "Sphere",
    "trocar_twist",
]
