"""Stable names of the soft liver in a MuJoCo model (names only; :mod:`lapservo.scene.liver_flex`
and :mod:`lapservo.scene.liver_skin` re-export them)."""

from __future__ import annotations

#: Name of the flexcomp (and prefix of its node bodies).
FLEX_NAME = "liver"
#: The contact tetrahedra of a non-star-shaped organ, on the same nodes (hidden, no elasticity).
COLLISION_FLEX_NAME = "liver_collision"
#: Visual group of the contact flex (groups 3-5 are not rendered by default).
COLLISION_FLEX_GROUP = 3
#: Mocap body carrying the liver (pinned nodes live in it).
BASE_BODY = "liver_base"
TEXTURE_FILE = "liver_texture.png"
MESH_FILE = "liver_surface.obj"
