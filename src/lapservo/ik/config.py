"""The IK's configuration section (:class:`IKConfig`). No mink / MuJoCo import: the solver's
availability is checked by importing qpsolvers only when a config is built."""

from __future__ import annotations

from dataclasses import dataclass, field

from lapservo.scene.arm_config import JOINT_NAMES
from lapservo.schema import ConfigError, check_fields, param
from lapservo.trocar import ScopeSpeedCaps

_CAPS = ScopeSpeedCaps()
#: Lower bound that encodes "> 0" for the inclusive ranges below.
_TINY = 1e-12
_COST = (_TINY, 1e12)
_GAIN = (_TINY, 1.0)


@dataclass(frozen=True)
class IKConfig:
    """Costs, gains and caps of :class:`lapservo.ik.ScopeIK` (SI units; speeds per second).

    Scope speed caps: :class:`lapservo.trocar.ScopeSpeedCaps` (pan/tilt 20 deg/s, roll 30 deg/s,
    insertion 35 mm/s: LapGym's values); insertion depth 10-150 mm. Costs are relative: the RCM
    task (per metre of lateral error) outweighs the camera task (per metre and per radian /
    ``orientation_scale_m``) by ``rcm_cost / cam_position_cost`` = 1e3, so an infeasible twist
    leaks into the trocar at about 1e-6 of its size. The posture task (towards home) is only a
    regularizer and must stay tiny: at 1e-3 it pulled the camera 0.1 deg / 0.14 mm off an
    open-loop reference path within 3 s; at 1e-6 the drift is 0.017 deg / 0.04 mm.
    """

    pan_tilt_speed_max_deg_s: float = param(
        _CAPS.pan_tilt_deg_s, range=(_TINY, 360.0), doc="pan and tilt speed cap, each (deg/s)"
    )
    roll_speed_max_deg_s: float = param(
        _CAPS.roll_deg_s, range=(_TINY, 360.0), doc="roll speed cap (deg/s)"
    )
    insertion_speed_max_m_s: float = param(
        _CAPS.insertion_m_s, range=(_TINY, 1.0), doc="insertion speed cap (m/s)"
    )
    insertion_range_m: tuple[float, float] = param(
        (0.010, 0.150), range=(0.0, 0.5), doc="(min, max) trocar-to-tip depth (m)"
    )
    rcm_cost: float = param(1000.0, range=_COST, doc="RCM task cost, per metre of lateral error")
    rcm_gain: float = param(1.0, range=_GAIN, doc="RCM task gain (fraction of the error per step)")
    cam_position_cost: float = param(1.0, range=_COST, doc="camera task cost, per metre")
    cam_orientation_cost: float = param(0.1, range=_COST, doc="camera task cost, per radian")
    posture_cost: float = param(1e-6, range=_COST, doc="posture regularizer towards home")
    damping: float = param(1e-8, range=(_TINY, 1e3), doc="Levenberg-Marquardt damping of the QP")
    joint_limit_gain: float = param(0.5, range=_GAIN, doc="joint-range limit gain")
    limit_gain: float = param(0.5, range=_GAIN, doc="insertion-depth and keep-out limit gain")
    joint_accel_max_rad_s2: float = param(
        3.0, range=(_TINY, 1000.0), doc="joint acceleration cap (rad/s^2)"
    )
    carry_max_m: float = param(
        0.002, range=(_TINY, 0.05), doc="carried linearization shortfall, translation cap (m)"
    )
    carry_max_deg: float = param(
        1.0, range=(_TINY, 30.0), doc="carried linearization shortfall, rotation cap (deg)"
    )
    keep_out_margin_m: float = param(
        0.005, range=(_TINY, 0.1), doc="clearance kept from keep-out regions (m)"
    )
    keep_out_escape_speed_m_s: float = param(
        0.01, range=(_TINY, 1.0), doc="top speed out of a violated keep-out region (m/s)"
    )
    solver: str = param("daqp", doc="qpsolvers QP solver (must be installed)")
    joint_range_override: dict = field(
        default_factory=dict,
        hash=False,
        compare=False,
        metadata={"doc": "{joint name: (lo, hi) rad} replacing the arm's joint ranges"},
    )

    def __post_init__(self) -> None:
        check_fields(self)
        lo, hi = self.insertion_range_m
        if not lo < hi:
            raise ConfigError(
                f"IKConfig: key 'insertion_range_m' = {self.insertion_range_m!r} must be "
                "(min, max) with min < max"
            )
        for name, rng in self.joint_range_override.items():
            if name not in JOINT_NAMES or len(rng) != 2 or not rng[0] < rng[1]:
                raise ConfigError(
                    f"IKConfig: key 'joint_range_override' [{name!r}] = {rng!r}: keys must be one of "
                    f"{JOINT_NAMES}, values (lo, hi) rad with lo < hi"
                )
        import qpsolvers  # deferred: qpsolvers loads its QP backends (mink's solvers)

        if self.solver not in qpsolvers.available_solvers:
            raise ConfigError(
                f"IKConfig: key 'solver' = {self.solver!r} is not installed; available: "
                f"{qpsolvers.available_solvers}"
            )

    @property
    def speed_caps(self) -> ScopeSpeedCaps:
        """The scope speed caps of this config."""
        return ScopeSpeedCaps(
            self.pan_tilt_speed_max_deg_s, self.roll_speed_max_deg_s, self.insertion_speed_max_m_s
        )
