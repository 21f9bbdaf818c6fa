"""A scene's deformation drivers from its configuration tree: built once (:func:`make_drivers`,
the scene build) and set again for each episode (:func:`configure_drivers`, the loop's reset),
both through the drivers' own ``from_section`` / ``configure_from``."""

from __future__ import annotations

from typing import Any

from lapservo.scene.deform import Breathing, LiverHandles, Probe, RegionForce


def make_drivers(cfg: Any, h: LiverHandles, mesh_l: Any, probe_mocap: int,
                 park_world=(0.0, 0.0, -1.0)) -> list:
    """The drivers of a configuration tree, in order: breathing (always: at rest when disabled),
    the retraction probe (when enabled), one force per ``[[forces]]`` item. ``mesh_l``: the
    liver mesh in the liver frame."""
    out: list = [Breathing(h, 0.0, 0.2)]  # keeps liver_base at rest unless configured
    out[0].configure_from(cfg.breathing)
    if cfg.retraction.enabled:
        out.append(Probe.from_section(h, probe_mocap, cfg.retraction, mesh_l, park_world))
    out += [RegionForce.from_section(h, f, mesh_l) for f in cfg.forces]
    return out


def configure_drivers(drivers: list, cfg: Any, mesh_l: Any, phase: float = 0.0) -> None:
    """Set a scene's ``drivers`` (:func:`make_drivers`) again from an episode's tree ``cfg``
    (every parameter, so that an episode does not inherit the previous one's) and the breathing
    ``phase`` at t = 0."""
    forces = iter(cfg.forces)
    for d in drivers:
        if isinstance(d, Breathing):
            d.configure_from(cfg.breathing, phase=phase)
        elif isinstance(d, Probe):
            d.configure_from(cfg.retraction, mesh_l)
        elif isinstance(d, RegionForce):
            d.configure_from(next(forces))
