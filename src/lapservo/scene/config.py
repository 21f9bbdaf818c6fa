"""The scene's sections of the configuration tree: the organ, its placement, the images, the
physics step and the drivers that move the liver.

    [liver] [placement] [render] [physics] [breathing] [retraction] [[forces]]

Each a frozen dataclass with its defaults, ranges, allowed values and docs
(:mod:`lapservo.schema`); :class:`lapservo.config.SceneConfig` holds them, and
:mod:`lapservo.config` re-exports them (``from lapservo.config import LiverSection`` works as
before). The schema only: no MuJoCo, no scene code.
"""

from __future__ import annotations

from dataclasses import dataclass

from lapservo.schema import _f, section

__all__ = ["BreathingSection", "ForceItem", "LiverSection", "PhysicsSection", "PlacementSection",
           "RenderSection", "RetractionSection"]


@section
@dataclass(frozen=True)
class LiverSection:
    """[liver]: the organ mesh, its soft-body material and its texture."""

    source: str = _f("generated", doc="'generated' or a path to an OBJ/STL/PLY surface mesh")
    target_vertices: int = _f(600, range=(100, 200_000), doc="vertices of the generated mesh")
    physics_vertices: int = _f(
        0,
        range=(0, 200_000),
        doc="vertices of the surface the soft body's elastic and contact model is built on "
        "(0 = the rendered surface itself); fewer than the rendered surface decouples the "
        "physics cost from it: the rendered and tracked surface is moved by the same "
        "trilinear field, evaluated once per camera frame (docs/scene.md, thesis scale)",
    )
    seed: int = _f(0, range=(0, 2**31 - 1))
    size_m: tuple[float, float, float] = _f(
        (0.21, 0.16, 0.11),
        range=(0.02, 0.5),
        length=3,
        doc="transverse, cranio-caudal, antero-posterior size (docs/method.md parameters: 20-22.5, "
        "15-17.5, 10-12.5 cm)",
    )
    mesh_unit_m: float = _f(
        0.0,
        range=(0.0, 1.0),
        doc="user mesh: metres per file unit, e.g. 0.001 for mm (0 = guess m/cm/mm from the size)",
    )
    decimate_to_faces: int = _f(
        0,
        range=(0, 100_000),
        doc="user mesh: decimate to this many faces (0 = automatic: above the 25,000-face "
        "budget, to 25,000)",
    )
    repair: str = _f(
        "auto",
        choices=("auto", "off"),
        doc="user mesh that crosses itself or is not manifold: auto = remesh it (a voxel "
        "re-wrap, its distance from the original noted), off = refuse it",
    )
    young_pa: float = _f(5000.0, range=(500.0, 100_000.0), doc="docs/method.md parameters: 5 kPa (2-10)")
    poisson: float = _f(0.4, range=(0.0, 0.45), doc="docs/method.md parameters: 0.3-0.45 is stable")
    density_kg_m3: float = _f(1060.0, range=(500.0, 2000.0))
    damping: float = _f(
        0.05,
        range=(0.0, 0.5),
        doc="elasticity damping (s); 0.002 lets a pushed 600-vertex "
        "liver ring up and diverge within 10 s at dt = 1 ms, 0.05 decays in ~2 s",
    )
    cellcount: tuple[int, int, int] = _f(
        (3, 3, 2),
        range=(1, 12),
        length=3,
        doc="trilinear cells; (4, 3, 2) leaves near-empty cells at the thin left-lobe tip whose "
        "nodes keep oscillating after a push",
    )
    radius_m: float = _f(0.001, range=(0.0001, 0.005), doc="flex radius")
    texture_size: int = _f(1024, range=(64, 4096))
    texture_seed: int = _f(0, range=(0, 2**31 - 1))


@section
@dataclass(frozen=True)
class PlacementSection:
    """[placement]: where the patient goes relative to the scope's home pose."""

    working_distance_m: float = _f(0.10, range=(0.08, 0.12), doc="docs/method.md parameters: 80-120 mm")
    target_region: str = _f("superior_medial", doc="liver region centred in the home view")


@section
@dataclass(frozen=True)
class RenderSection:
    """[render]: off-screen camera images."""

    width: int = _f(320, range=(16, 1920), doc="docs/method.md parameters: 320x240 CI, 640x480 review")
    height: int = _f(240, range=(16, 1440))
    fps_hz: float = _f(30.0, range=(1.0, 120.0), doc="docs/method.md parameters: 25-30 Hz")
    msaa_samples: int = _f(
        0,
        range=(0, 16),
        doc="off-screen multisampling; 4x costs ~4x the RGB time on a CPU "
        "(llvmpipe) and changes only edge pixels (mean 0.1 grey level at 320x240)",
    )
    cull_outside_view: bool = _f(
        True,
        doc="skip drawing the geoms wholly outside the view frustum (the arm, the trocar): "
        "the same image, 0.75x the render time at 320x240; off by itself with shadow-casting "
        "lights or reflective materials",
    )


@section
@dataclass(frozen=True)
class PhysicsSection:
    """[physics]: integrator settings (flex elasticity needs Euler; docs/method.md pitfalls)."""

    timestep_s: float = _f(0.001, range=(0.0001, 0.005))
    gravity: bool = _f(True, doc="world gravity (the liver is always gravity-compensated)")


@section
@dataclass(frozen=True)
class BreathingSection:
    """[breathing]: cos^4 motion of the pinned liver base (docs/method.md parameters)."""

    enabled: bool = _f(False)
    amplitude_m: float = _f(0.010, range=(0.0, 0.04), doc="cranio-caudal peak-to-peak, 10 mm")
    rate_hz: float = _f(0.2, range=(0.05, 1.0), doc="12/min = 0.2 Hz (0.2-0.33)")
    lateral_ratio: float = _f(0.5, range=(0.0, 2.0), doc="left-right / cranio-caudal")
    ap_ratio: float = _f(0.4, range=(0.0, 2.0), doc="antero-posterior / cranio-caudal")
    start_s: float = _f(0.0, range=(0.0, 1e6))


@section
@dataclass(frozen=True)
class RetractionSection:
    """[retraction]: a mocap probe pushes a region by depth_m along direction_liver, releases."""

    enabled: bool = _f(False)
    region: str = _f("superior_medial")
    depth_m: float = _f(0.022, range=(0.0, 0.05), doc="thesis: 22 mm on the superior medial")
    along_normal: bool = _f(
        True,
        doc="push along the inward surface normal at the region centre (a push oblique "
        "to the surface makes the tissue slip sideways under the paddle)",
    )
    direction_liver: tuple[float, float, float] = _f(
        (0.0, 0.0, -1.0),
        range=(-1.0, 1.0),
        length=3,
        doc="push direction, liver frame (when along_normal = false)",
    )
    start_s: float = _f(0.5, range=(0.0, 1e6))
    ramp_s: float = _f(1.0, range=(0.05, 100.0))
    hold_s: float = _f(1.0, range=(0.0, 1e6))
    release_s: float = _f(1.0, range=(0.05, 100.0))
    standoff_m: float = _f(0.005, range=(0.0, 0.05))
    paddle_radius_m: float = _f(
        0.015,
        range=(0.003, 0.04),
        doc="flat retractor face; a small sphere slips between the "
        "vertices of a coarse mesh and under-pushes them by ~40%",
    )
    paddle_thickness_m: float = _f(0.006, range=(0.002, 0.02))


@section
@dataclass(frozen=True)
class ForceItem:
    """[[forces]]: a constant force on a region's vertices between start_s and end_s."""

    region: str = _f("superior_medial")
    force_n: tuple[float, float, float] = _f((0.0, 0.0, -1.0), range=(-100.0, 100.0), length=3)
    frame: str = _f("liver", choices=("liver", "world"))
    start_s: float = _f(0.0, range=(0.0, 1e6))
    end_s: float = _f(1.0, range=(0.0, 1e6))
