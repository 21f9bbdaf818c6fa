"""Surface estimation: the whole organ's surface from the tracked pixels (pure numpy + scipy).

The third kind of plug-in, between tracking and control: :class:`Estimator` (``reset`` /
``update``) and the registry :data:`ESTIMATORS` with :func:`make_estimator`. Built-ins ``rest``,
``rigid``, ``deform`` and ``deform_depth`` (docs/estimation.md). The package reads only what a
robot has (the rest mesh, the intrinsics, the camera pose from the arm's kinematics, the tracks,
optionally the depth image), never the simulator's state; it imports nothing of the scene, the
loop or the renderer (tests/estimation/test_structure.py).
"""

from __future__ import annotations

from lapservo._lazy import attach

# lazy (PEP 562): the configs load without SciPy; the estimators load it
__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.estimation.base": ["Estimator", "EstimatorInput", "RestSurface",
                                 "SurfaceEstimate", "check_estimate"],
    "lapservo.estimation.config": ["BUILTIN_ESTIMATORS", "DeformConfig", "EstimatorConfig",
                                   "RestConfig", "RigidConfig"],
    "lapservo.estimation.deform": ["DeformDepthEstimator", "DeformEstimator"],  # SciPy
    "lapservo.estimation.registry": ["ESTIMATORS", "make_estimator"],
    "lapservo.estimation.rest": ["RestEstimator", "RigidEstimator"],  # SciPy
})
