"""Surface estimation: the whole organ's surface from the tracked pixels (pure numpy + scipy).

The third kind of plug-in, between tracking and control: :class:`Estimator` (``reset`` /
``update``) and the registry :data:`ESTIMATORS` with :func:`make_estimator`. Built-ins ``rest``,
``rigid``, ``deform`` and ``deform_depth`` (docs/estimation.md). The package reads only what a
robot has (the rest mesh, the intrinsics, the camera pose from the arm's kinematics, the tracks,
optionally the depth image), never the simulator's state; it imports nothing of the scene, the
loop or the renderer (tests/estimation/test_structure.py).
"""

from lapservo.estimation.base import (
    Estimator,
    EstimatorInput,
    RestSurface,
    SurfaceEstimate,
    check_estimate,
)
from lapservo.estimation.config import (
    BUILTIN_ESTIMATORS,
    DeformConfig,
    EstimatorConfig,
    RestConfig,
    RigidConfig,
)
from lapservo.estimation.deform import DeformDepthEstimator, DeformEstimator
from lapservo.estimation.registry import ESTIMATORS, make_estimator
from lapservo.estimation.rest import RestEstimator, RigidEstimator

__all__ = [
    "BUILTIN_ESTIMATORS",
    "ESTIMATORS",
    "DeformConfig",
    "DeformDepthEstimator",
    "DeformEstimator",
    "Estimator",
    "EstimatorConfig",
    "EstimatorInput",
    "RestConfig",
    "RestEstimator",
    "RestSurface",
    "RigidConfig",
    "RigidEstimator",
    "SurfaceEstimate",
    "check_estimate",
    "make_estimator",
]
