"""Estimators by name: the built-ins of :data:`ESTIMATORS` and users' import paths.

Every estimator implements :class:`lapservo.estimation.base.Estimator` (``reset(rest, camera)``
once per episode, ``update(inp) -> SurfaceEstimate`` per frame). Built-ins are built with
``Cls.from_config(section)`` from the ``[estimator]`` section (:class:`EstimatorConfig`) or
their own sub-section; a user's class the same way when it defines ``from_config``, else
``Cls()``.
"""

from __future__ import annotations

from typing import Any

from lapservo.plugins import Registry

ESTIMATORS = Registry("estimator")


def _register_builtins() -> None:
    # the estimators need scipy: registered when the registry is first imported
    from lapservo.estimation.deform import DeformDepthEstimator, DeformEstimator
    from lapservo.estimation.rest import RestEstimator, RigidEstimator  # scipy

    for cls in (RestEstimator, RigidEstimator, DeformEstimator, DeformDepthEstimator):
        ESTIMATORS.add(cls.name, lambda section, _cls=cls, **ctx: _cls.from_config(section, **ctx))


_register_builtins()


def make_estimator(spec: Any = None, cfg_section: Any = None) -> Any:
    """An estimator from a registered name, ``"module:Class"``, a class, or an object (as is);
    None for ``"none"`` (no estimator stage: the loop skips it). ``spec`` None: the section's
    ``name``. ``cfg_section``: an :class:`lapservo.estimation.config.EstimatorConfig` (None:
    the defaults) or, for a built-in, its own sub-section.

    Raises PluginError for an unknown name or an import path that cannot be loaded or built.
    """
    from lapservo.estimation.config import EstimatorConfig

    section = EstimatorConfig() if cfg_section is None else cfg_section
    if spec is None:
        spec = getattr(section, "name", "none")
    if isinstance(spec, str) and spec == "none":
        return None
    return ESTIMATORS.build(spec, section)
