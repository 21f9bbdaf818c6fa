"""The named vertex regions every liver mesh provides (names only: no numpy, no MuJoCo).

The configuration tree validates ``retraction.region`` and ``randomize.retraction_regions``
against :data:`REGION_NAMES` without loading the mesh code; :mod:`lapservo.scene.liver`
computes the regions and re-exports the names.
"""

from __future__ import annotations

#: Region names every LiverMesh provides (vertex id arrays).
REGION_NAMES: tuple[str, ...] = (
    "superior_medial",
    "posterior_inferior",
    "right_lobe",
    "left_lobe",
    "anterior",
)
