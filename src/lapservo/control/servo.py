"""The closed-loop view controllers under the names they had before the plug-in protocol.

Everything here is defined in :mod:`lapservo.control.controllers` (the protocol, the registry
and the five built-ins) and :mod:`lapservo.control.config` (``[controller]``); this module keeps
the older names importable: ``ServoConfig`` is ``ControllerConfig``, ``ServoMeasurement`` is
``Measurement``, ``ServoOutput`` is ``ControlOutput``.
"""

from __future__ import annotations

from lapservo.control.config import BUILTIN_CONTROLLERS, ControllerConfig, ServoConfig
from lapservo.control.controllers import (
    CONTROLLERS as REGISTRY,
)
from lapservo.control.controllers import (
    ControlOutput,
    Measurement,
    make_controller,
    servo_step,
    usable_triangles,
)

#: Names of the built-in controllers.
CONTROLLERS = BUILTIN_CONTROLLERS
ServoMeasurement = Measurement
ServoOutput = ControlOutput

__all__ = [
    "CONTROLLERS",
    "REGISTRY",
    "ControlOutput",
    "ControllerConfig",
    "Measurement",
    "ServoConfig",
    "ServoMeasurement",
    "ServoOutput",
    "make_controller",
    "servo_step",
    "usable_triangles",
]
