"""The rigid laparoscope that the Jaco holds: shaft geom, tip, camera, camera site, tip light.

The MJCF template is ``models/arm/laparoscope.xml`` (compiles on its own); :func:`build_laparoscope`
loads it and rewrites the sizes. Frame "scope" (the body): origin at the wrist flange, +z along
the shaft from the wrist towards the tip, x/y normal to the shaft.

Layout along +z (metres): camera head / coupler ``[0, head_length]``, shaft
``[head_length, head_length + shaft_length]``, tip at ``head_length + shaft_length``.

Optics: the camera sits at the tip. In OpenCV axes (x right, y down, z forward) the camera frame
relative to the scope frame is ``R_scope_cv = Rx(-oblique)``: a 0 deg scope looks along the shaft
(z_cv = +z_scope); a 30 deg oblique scope looks 30 deg off the shaft towards the image's
*bottom* (+y_cv of the 0 deg view), so the shaft axis appears above the image centre.
The MuJoCo camera and the ``camera_site`` carry MuJoCo camera axes (``R_mj = R_cv diag(1,-1,-1)``,
through :mod:`lapservo.camera`, the only place that converts).

Defaults (docs/method.md, parameters, "Laparoscope and trocar"): 10 mm diameter, 0.30-0.35 m long,
0 or 30 deg optics, MuJoCo fovy about 45 deg at 4:3 (about 70 deg diagonal).

Stable local names (prefix ``laparoscope/`` after attach, see :mod:`lapservo.scene.arm`):
body ``scope``; geoms ``head``, ``shaft``; sites ``shaft_base``, ``shaft_mid``, ``tip``,
``camera_site``; camera ``camera``; light ``tip_light``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lapservo.camera import R_world_mj_from_cv
from lapservo.resources import model_path

#: Template MJCF of the scope.
LAPAROSCOPE_XML: Path = model_path("arm", "laparoscope.xml")

#: Oblique angle (deg) of each supported scope type.
SCOPE_TYPES: dict[str, float] = {"0deg": 0.0, "30deg": 30.0}


def oblique_angle_deg(scope_type: str) -> float:
    """Viewing angle off the shaft axis (deg) for ``scope_type`` ("0deg" or "30deg")."""
    if scope_type not in SCOPE_TYPES:
        raise ValueError(f"scope_type must be one of {sorted(SCOPE_TYPES)}, got {scope_type!r}")
    return SCOPE_TYPES[scope_type]


def R_scope_cv(scope_type: str) -> np.ndarray:
    """(3, 3) orientation of the OpenCV camera frame in the scope frame: ``Rx(-oblique)``."""
    th = -np.radians(oblique_angle_deg(scope_type))
    c, s = np.cos(th), np.sin(th)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def mat_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> unit quaternion (w, x, y, z) with w >= 0 (MuJoCo's order)."""
    import mujoco  # deferred: MuJoCo (arm_config reads SCOPE_TYPES here without the simulator)

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, dtype=float).reshape(9))
    return q if q[0] >= 0 else -q


def build_laparoscope(
    scope_type: str = "30deg",
    shaft_length_m: float = 0.33,
    shaft_diameter_m: float = 0.010,
    head_length_m: float = 0.06,
    fovy_deg: float = 45.0,
    tip_light: bool = True,
    head_mass_kg: float = 0.25,
    shaft_mass_kg: float = 0.15,
):
    """Scope MJCF (a ``dm_control.mjcf.RootElement``, model name "laparoscope") with these sizes.

    Args:
        scope_type: "0deg" or "30deg" optics.
        shaft_length_m: shaft length from the head to the tip (m).
        shaft_diameter_m: shaft outer diameter (m).
        head_length_m: camera head / coupler length between wrist flange and shaft (m).
        fovy_deg: vertical field of view of the tip camera (deg).
        tip_light: add a spot light at the tip shining along the optical axis.
    """
    from dm_control import mjcf  # deferred: dm_control (SCOPE_TYPES is read without it)

    root = mjcf.from_path(str(LAPAROSCOPE_XML))
    L, r, h = float(shaft_length_m), float(shaft_diameter_m) / 2.0, float(head_length_m)
    z_tip = h + L
    head = root.find("geom", "head")
    head.size = [max(0.02, 2.0 * r), h / 2.0]
    head.pos = [0.0, 0.0, h / 2.0]
    head.mass = head_mass_kg
    shaft = root.find("geom", "shaft")
    shaft.size = [r, L / 2.0]
    shaft.pos = [0.0, 0.0, h + L / 2.0]
    shaft.mass = shaft_mass_kg
    root.find("site", "shaft_base").pos = [0.0, 0.0, h]
    root.find("site", "shaft_mid").pos = [0.0, 0.0, h + L / 2.0]
    root.find("site", "tip").pos = [0.0, 0.0, z_tip]

    R_cv = R_scope_cv(scope_type)
    quat_mj = mat_to_quat_wxyz(R_world_mj_from_cv(R_cv))
    for el in (root.find("camera", "camera"), root.find("site", "camera_site")):
        el.pos = [0.0, 0.0, z_tip]
        el.quat = quat_mj
    root.find("camera", "camera").fovy = float(fovy_deg)
    light = root.find("light", "tip_light")
    if tip_light:
        # Just behind the lens so that the shaft end does not shadow it; aims along the view.
        light.pos = [0.0, 0.0, z_tip - 0.001]
        light.dir = R_cv[:, 2]
    else:
        light.remove()
    return root
