"""The ``[arm]`` configuration section: scope carrier, arm, scope and actuator settings.

Light module (numpy and :mod:`lapservo.schema` only, no MuJoCo / dm_control): the scene config
and the IK config read it without loading the simulator. The builders that use it live in
:mod:`lapservo.scene.arm`, which re-exports :class:`ArmConfig` and the arm's stable names.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from lapservo.scene.laparoscope import SCOPE_TYPES
from lapservo.schema import ConfigError, check_fields, param

# Stable names, local to the arm model (lapservo.scene.arm's docstring lists them); the IK
# and the configuration read them without loading MuJoCo.
ARM_MODEL_NAME = "jaco_arm"
JOINT_NAMES: tuple[str, ...] = tuple(f"joint_{i}" for i in range(1, 7))
POS_ACTUATOR_NAMES: tuple[str, ...] = tuple(f"pos_{i}" for i in range(1, 7))
VEL_ACTUATOR_NAMES: tuple[str, ...] = tuple(f"vel_{i}" for i in range(1, 7))
HOME_KEY = "home"
SCOPE_PREFIX = "laparoscope/"
CAMERA_NAME = SCOPE_PREFIX + "camera"
CAM_SITE_NAME = SCOPE_PREFIX + "camera_site"
TIP_SITE_NAME = SCOPE_PREFIX + "tip"
SHAFT_BASE_SITE_NAME = SCOPE_PREFIX + "shaft_base"
SHAFT_GEOM_NAME = SCOPE_PREFIX + "shaft"
SCOPE_BODY_NAME = SCOPE_PREFIX + "scope"

#: Joints without limits in dm_control's jaco_arm.xml (1-based numbers).
CONTINUOUS_JOINTS = (1, 4, 5, 6)

#: Scope carriers: the Jaco arm, or a free (mocap-held) scope.
ARM_KINDS = ("jaco", "free")


@dataclass(frozen=True)
class ArmConfig:
    """Arm, scope and actuator settings (metres, radians unless the name says deg).

    Defaults and where they come from:
      - pedestal 0.3 m under the Jaco base keeps the wrist away from singularities.
      - scope 10 mm x 0.33 m (laparoscopes are 0.30-0.35 m long), 0 or 30 deg optics (30 deg:
        the general surgery standard), fovy 45 deg (about 70 deg diagonal at 4:3).
      - home insertion depth 70 mm, inside the allowed 10-150 mm.
      - actuator gains: chosen here (not from a source) for a ~50 rad/s closed-loop bandwidth on
        the Jaco's large armature (4 kg m^2 large joints, 2 kg m^2 small joints); see
        docs/robot.md for the tracking they give.
      - joint torque caps 40 / 15 N m and speed caps 0.8 / 1.2 rad/s: assumed, of the order of a
        Jaco-class arm (no source); the scope speed caps (20 deg/s pan/tilt,
        :class:`lapservo.trocar.ScopeSpeedCaps`) keep the joints far below them.

    Home pose: the shaft passes ``home_trocar_m`` (arm frame) leaning ``home_tilt_deg`` from the
    vertical (tip down) towards the horizontal direction ``home_lean_azimuth_deg`` (0 = +x, away
    from the robot; 90 = +y, sideways), inserted ``home_insertion_depth_m`` past it, with the
    image x axis horizontal and the image top towards the lean. The default (trocar 0.35 m in
    front of the pedestal, 0.35 m up, leaning 30 deg sideways) came out of a search over trocar
    placements and lean directions: it maximizes the conditioning of pan/tilt/roll/insertion
    (about 7x better than leaning straight away from the robot, where an 11 deg/s tilt needed
    the wrist at 120 deg/s; docs/robot.md).

    ``kind`` is read by the scene; the arm builders ignore it.
    """

    kind: str = param(
        "jaco", choices=ARM_KINDS, doc="scope carrier: the Jaco arm or a free mocap-held scope"
    )
    pedestal_height_m: float = param(0.30, range=(0.0, 1.0), doc="pedestal under the Jaco base (m)")
    pedestal_radius_m: float = param(0.07, range=(0.02, 0.3), doc="pedestal radius (m)")
    scope_type: str = param(
        "30deg", choices=tuple(SCOPE_TYPES), doc="optics: 0 deg or 30 deg oblique"
    )
    scope_length_m: float = param(0.33, range=(0.20, 0.45), doc="shaft length (m)")
    scope_diameter_m: float = param(0.010, range=(0.003, 0.015), doc="shaft diameter (m)")
    head_length_m: float = param(
        0.06, range=(0.0, 0.2), doc="camera head / coupler between wrist and shaft (m)"
    )
    camera_fovy_deg: float = param(45.0, range=(10.0, 120.0), doc="vertical field of view (deg)")
    tip_light: bool = param(True, doc="light at the scope tip")
    home_trocar_m: tuple[float, float, float] = param(
        (0.35, 0.0, 0.35), length=3, doc="trocar point of the home pose, arm frame (m)"
    )
    home_tilt_deg: float = param(
        30.0, range=(0.0, 60.0), doc="home shaft tilt from the vertical (deg)"
    )
    home_lean_azimuth_deg: float = param(
        90.0, range=(-360.0, 360.0), doc="home lean direction (deg; 0 = +x, 90 = +y)"
    )
    home_insertion_depth_m: float = param(
        0.07, range=(0.01, 0.15), doc="home trocar-to-tip depth (m)"
    )
    kp_large: float = param(10000.0, range=(1.0, 1e6), doc="position gain, joints 1-3 (N m/rad)")
    kp_small: float = param(5000.0, range=(1.0, 1e6), doc="position gain, joints 4-6 (N m/rad)")
    kd_large: float = param(400.0, range=(0.0, 1e5), doc="velocity gain, joints 1-3 (N m s/rad)")
    kd_small: float = param(200.0, range=(0.0, 1e5), doc="velocity gain, joints 4-6 (N m s/rad)")
    torque_max_large_nm: float = param(40.0, range=(0.1, 1e4), doc="torque cap, joints 1-3")
    torque_max_small_nm: float = param(15.0, range=(0.1, 1e4), doc="torque cap, joints 4-6")
    joint_speed_max_large: float = param(
        0.8, range=(0.01, 10.0), doc="joint speed cap, joints 1-3 (rad/s)"
    )
    joint_speed_max_small: float = param(
        1.2, range=(0.01, 10.0), doc="joint speed cap, joints 4-6 (rad/s)"
    )
    continuous_joint_span_rad: float = param(
        math.pi, range=(0.5, 2.0 * math.pi), doc="continuous joints' range: home +- span (rad)"
    )
    gravcomp: bool = param(True, doc="passive gravity compensation of the arm and scope")
    scope_contype: int = param(1, range=(0, 2**31 - 1), doc="MuJoCo contype bitmask of the scope")
    scope_conaffinity: int = param(
        1, range=(0, 2**31 - 1), doc="MuJoCo conaffinity bitmask of the scope"
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.home_insertion_depth_m >= self.scope_length_m:
            raise ConfigError(
                f"ArmConfig: key 'home_insertion_depth_m' = {self.home_insertion_depth_m} must be less "
                f"than scope_length_m = {self.scope_length_m}"
            )

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str = "arm config") -> ArmConfig:
        """Config from a dict (e.g. a TOML table); unknown keys or bad values -> ConfigError
        (a ValueError) naming ``where``."""
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(names)}")
        try:
            return cls(**dict(values))
        except ValueError as exc:
            msg = str(exc).removeprefix(f"{cls.__name__}: ")
            raise ConfigError(f"{where}: {msg}") from exc

    @property
    def oblique_deg(self) -> float:
        return SCOPE_TYPES[self.scope_type]

    @property
    def tip_offset_m(self) -> float:
        """Distance from the wrist flange to the scope tip along the shaft (m)."""
        return self.head_length_m + self.scope_length_m

    def kp(self) -> np.ndarray:
        """(6,) position gains, N m / rad."""
        return np.array([self.kp_large] * 3 + [self.kp_small] * 3)

    def kd(self) -> np.ndarray:
        """(6,) velocity gains, N m s / rad."""
        return np.array([self.kd_large] * 3 + [self.kd_small] * 3)

    def joint_speed_max(self) -> np.ndarray:
        """(6,) joint speed caps, rad/s."""
        return np.array([self.joint_speed_max_large] * 3 + [self.joint_speed_max_small] * 3)
