"""The surgical world: liver mesh and soft body, patient, deformation drivers, composed scene.

``lapservo.scene.liver`` (and texture, organ_mesh, ground_truth) are pure numpy/trimesh; the
MuJoCo parts are imported lazily so that ``from lapservo.scene.liver import ...`` never loads
MuJoCo. ``build_scene`` and ``Scene`` come from :mod:`lapservo.scene.compose`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["build_scene", "Scene"]


def __getattr__(name: str) -> Any:
    if name in ("build_scene", "Scene"):
        from lapservo.scene import compose

        return getattr(compose, name)
    raise AttributeError(f"module 'lapservo.scene' has no attribute {name!r}")
