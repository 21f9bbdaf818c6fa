"""The surgical world: liver mesh and soft body, patient, deformation drivers, composed scene.

``lapservo.scene.liver`` (and texture, organ_mesh, ground_truth) are pure numpy/trimesh; the
MuJoCo parts are imported lazily so that ``from lapservo.scene.liver import ...`` never loads
MuJoCo. ``build_scene`` and ``Scene`` come from :mod:`lapservo.scene.compose`.
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.scene.compose": ["Scene", "build_scene"],  # MuJoCo, dm_control
})
