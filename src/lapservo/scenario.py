"""Seeded surgical scenarios: the ``[randomize]`` section and one scenario drawn per episode.

A scene file's ``[randomize]`` section gives ranges ``[lo, hi]`` (uniform), probabilities and
lists of choices for the parts of a surgical scene that differ from patient to patient and from
one minute to the next: breathing amplitude, rate and phase; the retraction's onset, depth and
region; the region forces; the liver's stiffness; the tracker's noise and dropout; the camera's
start offset about the trocar; the reference plan's kind, amplitude and direction::

    [randomize]
    enabled = true
    breathing_amplitude_m = [0.006, 0.014]
    retraction_regions = ["superior_medial", "left_lobe"]

A key left out keeps the scene's own value. :func:`draw` turns a seed into a
:class:`Scenario` (a frozen record of the drawn values) with one numpy ``Generator`` seeded from
the episode seed; every key consumes one uniform number in a fixed order, whether it is set or
not, so adding a range to a file does not change the values drawn for the other keys. The same
seed gives the same scenario to the last bit, different seeds different ones.

:func:`apply` writes the config-level values into a copy of the configuration tree;
:meth:`lapservo.loop.ClosedLoop.reset` applies all of them to the built model without rebuilding
it, through one episode initializer per concern (drivers, stiffness, tracker noise, plan, start
pose; :mod:`lapservo.loop.initializers`). A new randomized parameter is a range here (its
:class:`Scenario` field of the same name, and a line in :func:`apply` when it is a config key)
and an initializer that reads it. Pure Python + numpy.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from lapservo.scene.regions import REGION_NAMES
from lapservo.schema import ConfigError, check_fields, param

#: Plan kinds a scenario may draw (``waypoints`` needs rows of its own).
PLAN_KINDS = ("hold", "sweep", "circle")

#: Mixed into the episode seed so that the scenario stream differs from the tracker-noise stream.
SCENARIO_STREAM = 0x5CE7A


def _rng(doc: str, range_: tuple) -> Any:
    """A [lo, hi] range key within ``range_`` (None: not drawn)."""
    return param(None, range=range_, length=2, doc=doc)


@dataclass(frozen=True)
class RandomizeSection:
    """[randomize]: ranges [lo, hi] drawn uniformly once per episode (left out: the scene's
    value). Lengths m, times s, angles deg, pixels px."""

    enabled: bool = param(False, doc="draw a scenario from the seed at every reset")
    breathing_amplitude_m: tuple[float, float] | None = _rng(
        "breathing.amplitude_m range (enables breathing)", (0.0, 0.04)
    )
    breathing_rate_hz: tuple[float, float] | None = _rng("breathing.rate_hz range", (0.05, 1.0))
    breathing_phase: tuple[float, float] | None = _rng(
        "fraction of a breath done at t = 0 (0 end-exhale, 0.5 full inhale)", (0.0, 1.0)
    )
    retraction_probability: float | None = param(
        None, range=(0.0, 1.0), doc="chance that the episode has the retraction at all"
    )
    retraction_start_s: tuple[float, float] | None = _rng(
        "retraction.start_s range (onset)", (0.0, 1e6)
    )
    retraction_depth_m: tuple[float, float] | None = _rng("retraction.depth_m range", (0.0, 0.05))
    retraction_regions: tuple[str, ...] | None = param(
        None, doc="liver regions the retraction may push (one drawn)"
    )
    force_scale: tuple[float, float] | None = _rng(
        "factor on every [[forces]] force_n", (0.0, 10.0)
    )
    liver_young_pa: tuple[float, float] | None = _rng(
        "liver.young_pa range (set in the compiled model)", (500.0, 100_000.0)
    )
    tracker_pixel_noise_px: tuple[float, float] | None = _rng(
        "tracker.pixel_noise_px range", (0.0, 20.0)
    )
    tracker_dropout: tuple[float, float] | None = _rng("tracker.dropout range", (0.0, 0.9))
    start_pan_deg: tuple[float, float] | None = _rng(
        "camera start offset about the trocar: pan (plan limit +-40)", (-40.0, 40.0)
    )
    start_tilt_deg: tuple[float, float] | None = _rng(
        "camera start offset about the trocar: tilt (plan limit +-40)", (-40.0, 40.0)
    )
    start_roll_deg: tuple[float, float] | None = _rng(
        "camera start offset: roll about the shaft", (-180.0, 180.0)
    )
    start_insertion_mm: tuple[float, float] | None = _rng(
        "camera start offset along the shaft (within ik.insertion_range_m)", (-140.0, 140.0)
    )
    plan_kinds: tuple[str, ...] | None = param(
        None, doc="plan.kind choices (hold | sweep | circle), one drawn"
    )
    plan_amplitude_m: tuple[float, float] | None = _rng("plan.amplitude_m range", (0.0, 0.1))
    plan_direction_deg: tuple[float, float] | None = _rng(
        "plan.direction_deg range", (-360.0, 360.0)
    )
    # appended after the fields above (the draw takes one number per field in this order, so
    # the earlier fields of a seed draw the same values as before these existed)
    occluder_start_s: tuple[float, float] | None = _rng(
        "onset of the first [[occluders]] item (s); every item keeps its duration and its "
        "offset from the first", (0.0, 1e6)
    )
    occluder_path_du: tuple[float, float] | None = _rng(
        "shift of every [[occluders]] waypoint's path_u (image widths / 2)", (-5.0, 5.0)
    )
    occluder_path_dv: tuple[float, float] | None = _rng(
        "shift of every [[occluders]] waypoint's path_v (image heights / 2)", (-5.0, 5.0)
    )

    def __post_init__(self) -> None:
        check_fields(self)
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.metadata.get("length") == 2 and v is not None and v[0] > v[1]:
                raise ValueError(f"key '{f.name}' = {list(v)!r}: lo must be <= hi")
        for key, v, allowed in (
            ("retraction_regions", self.retraction_regions, REGION_NAMES),
            ("plan_kinds", self.plan_kinds, PLAN_KINDS),
        ):
            if v is not None and (not v or any(x not in allowed for x in v)):
                raise ValueError(f"key '{key}' = {list(v)!r}: choose from {allowed}")

    @property
    def randomizes_retraction(self) -> bool:
        """True when a retraction key is set (they need ``[retraction] enabled``)."""
        return any(v is not None for v in (self.retraction_probability, self.retraction_start_s,
                                           self.retraction_depth_m, self.retraction_regions))

    @property
    def randomizes_anything(self) -> bool:
        """True when a key other than ``enabled`` is set."""
        return any(
            getattr(self, f.name) is not None for f in dataclasses.fields(self) if f.name != "enabled"
        )


@dataclass(frozen=True)
class Scenario:
    """The values drawn for one episode (None: not randomized, the scene's value holds).

    seed: the episode seed (None when drawn from a caller's Generator); retraction: whether the retraction happens; start_*: the camera's
    start offset about the trocar (deg, mm) from the home pose; the others are the values of the
    config keys of the same names (``force_scale`` multiplies every ``force_n``).
    """

    seed: int | None
    breathing_amplitude_m: float | None = None
    breathing_rate_hz: float | None = None
    breathing_phase: float | None = None
    retraction: bool | None = None
    retraction_start_s: float | None = None
    retraction_depth_m: float | None = None
    retraction_region: str | None = None
    force_scale: float | None = None
    liver_young_pa: float | None = None
    tracker_pixel_noise_px: float | None = None
    tracker_dropout: float | None = None
    start_pan_deg: float | None = None
    start_tilt_deg: float | None = None
    start_roll_deg: float | None = None
    start_insertion_mm: float | None = None
    plan_kind: str | None = None
    plan_amplitude_m: float | None = None
    plan_direction_deg: float | None = None
    occluder_start_s: float | None = None
    occluder_path_du: float | None = None
    occluder_path_dv: float | None = None

    def as_dict(self) -> dict:
        """The drawn values (plain Python, None left out): ``metrics.json``'s ``scenario``."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    @property
    def start_offset(self) -> tuple[float, float, float, float]:
        """(pan deg, tilt deg, roll deg, insertion mm) of the camera's start pose from home."""
        return tuple(
            float(v or 0.0)
            for v in (
                self.start_pan_deg,
                self.start_tilt_deg,
                self.start_roll_deg,
                self.start_insertion_mm,
            )
        )


def check_randomize(section: RandomizeSection, cfg: Any) -> None:
    """Cross-section checks of ``[randomize]`` against the scene (ConfigError naming the key):
    the retraction keys need ``[retraction] enabled``, ``force_scale`` needs ``[[forces]]``, the
    start insertion must stay within ``ik.insertion_range_m``."""
    r = section
    if not cfg.retraction.enabled and r.randomizes_retraction:
        for key in ("retraction_probability", "retraction_start_s", "retraction_depth_m",
                    "retraction_regions"):
            if getattr(r, key) is not None:
                raise ConfigError(
                    f"key 'randomize.{key}' needs [retraction] enabled = true in the scene"
                )
    if r.force_scale is not None and not cfg.forces:
        raise ConfigError("key 'randomize.force_scale' needs at least one [[forces]] item")
    for key in ("occluder_start_s", "occluder_path_du", "occluder_path_dv"):
        if getattr(r, key) is not None and not cfg.occluders:
            raise ConfigError(f"key 'randomize.{key}' needs at least one [[occluders]] item")
    if r.start_insertion_mm is not None:
        lo, hi = cfg.ik.insertion_range_m
        d0 = cfg.arm.home_insertion_depth_m
        a, b = (d0 + x * 1e-3 for x in r.start_insertion_mm)
        if a < lo or b > hi:
            raise ConfigError(
                f"key 'randomize.start_insertion_mm' = {list(r.start_insertion_mm)!r}: the start "
                f"depth spans [{a * 1e3:.0f}, {b * 1e3:.0f}] mm, outside ik.insertion_range_m "
                f"[{lo * 1e3:.0f}, {hi * 1e3:.0f}] mm (home {d0 * 1e3:.0f} mm)"
            )


def scenario_rng(seed: int) -> np.random.Generator:
    """The episode's scenario stream: one ``Generator`` seeded from the seed."""
    return np.random.default_rng([SCENARIO_STREAM, int(seed)])


#: ``[randomize]`` keys drawn into a :class:`Scenario` field of another name.
_INTO = {"retraction_probability": "retraction", "retraction_regions": "retraction_region",
         "plan_kinds": "plan_kind"}
#: Keys drawn as one of a list of choices (the others: a chance for ``*_probability``, else a
#: uniform number in the range).
_CHOICES = ("retraction_regions", "plan_kinds")


def drawn_keys() -> dict[str, str]:
    """``[randomize]`` key -> the :class:`Scenario` field it draws, in the order of the draw."""
    return {f.name: _INTO.get(f.name, f.name) for f in dataclasses.fields(RandomizeSection)
            if f.name != "enabled"}


#: The Scenario fields drawn per episode (all but ``seed``): each has exactly one reader among
#: the loop's episode initializers (:mod:`lapservo.loop.initializers`).
DRAWN_FIELDS = tuple(drawn_keys().values())


def draw(section: RandomizeSection, cfg: Any, rng: np.random.Generator | int,
         attempt: int = 0) -> Scenario:
    """One scenario from the section's ranges. ``rng``: a Generator, or an episode seed (then
    :func:`scenario_rng`; ``attempt`` > 0: the seed's attempt-th other draw, for a reset that
    retries). Every key takes one uniform number, in the order of the fields."""
    check_randomize(section, cfg)
    if isinstance(rng, np.random.Generator):
        seed, g = None, rng
    else:
        seed = int(rng)
        g = scenario_rng(seed) if attempt == 0 else np.random.default_rng(
            [SCENARIO_STREAM, seed, int(attempt)])
    values: dict[str, Any] = {}
    for key, name in drawn_keys().items():
        u, spec = float(g.random()), getattr(section, key)
        if spec is None:
            values[name] = None
        elif key in _CHOICES:
            values[name] = spec[min(int(u * len(spec)), len(spec) - 1)]
        elif key.endswith("_probability"):
            values[name] = bool(u < spec)
        else:
            values[name] = float(spec[0] + u * (spec[1] - spec[0]))
    return Scenario(seed=seed, **values)


def apply(scenario: Scenario, cfg: Any) -> Any:
    """``cfg`` (a :class:`lapservo.config.SceneConfig`) with the scenario's config-level values:
    breathing amplitude and rate, retraction on/off, onset, depth and region, the forces scaled,
    the liver's Young's modulus, the tracker's noise and dropout, the plan's kind, amplitude and
    direction, the occluders' onset and path (:func:`moved_occluders`). The breathing phase and the start offset have no config key: the loop applies
    them (:meth:`lapservo.loop.ClosedLoop.reset`)."""
    s, rep = scenario, dataclasses.replace

    def upd(section: Any, **values: Any) -> Any:
        values = {k: v for k, v in values.items() if v is not None}
        return rep(section, **values) if values else section

    breathing = upd(
        cfg.breathing,
        amplitude_m=s.breathing_amplitude_m,
        rate_hz=s.breathing_rate_hz,
        enabled=True if s.breathing_amplitude_m is not None else None,
    )
    retraction = upd(
        cfg.retraction,
        enabled=s.retraction,
        start_s=s.retraction_start_s,
        depth_m=s.retraction_depth_m,
        region=s.retraction_region,
    )
    forces = cfg.forces
    if s.force_scale is not None:
        forces = [rep(f, force_n=tuple(s.force_scale * x for x in f.force_n)) for f in cfg.forces]
    return rep(
        cfg,
        breathing=breathing,
        retraction=retraction,
        forces=forces,
        occluders=moved_occluders(cfg.occluders, s),
        liver=upd(cfg.liver, young_pa=s.liver_young_pa),
        tracker=upd(cfg.tracker, pixel_noise_px=s.tracker_pixel_noise_px, dropout=s.tracker_dropout),
        plan=upd(
            cfg.plan, kind=s.plan_kind, amplitude_m=s.plan_amplitude_m,
            direction_deg=s.plan_direction_deg,
        ),
    )


def moved_occluders(items: list, s: Scenario) -> list:
    """``[[occluders]]`` ``items`` with the scenario's onset (the first item starts at
    ``occluder_start_s``, every item shifted by as much, durations kept) and path shift (added
    to every waypoint); the items themselves when neither is drawn."""
    if not items or (s.occluder_start_s is None and s.occluder_path_du is None
                     and s.occluder_path_dv is None):
        return items
    dt = 0.0 if s.occluder_start_s is None else s.occluder_start_s - items[0].start_s
    du, dv = s.occluder_path_du or 0.0, s.occluder_path_dv or 0.0
    return [dataclasses.replace(o, start_s=o.start_s + dt, end_s=o.end_s + dt,
                                path_u=tuple(u + du for u in o.path_u),
                                path_v=tuple(v + dv for v in o.path_v)) for o in items]


def seed_note(cfg: Any) -> str | None:
    """The CLI's note for ``--seed`` on a scene that randomizes nothing (None when it does)."""
    r = getattr(cfg, "randomize", None)
    if r is not None and r.enabled and r.randomizes_anything:
        return None
    noisy = cfg.tracker.pixel_noise_px > 0 or cfg.tracker.dropout > 0
    return (
        f"note: scene {cfg.name!r} has no [randomize] section enabled: --seed only seeds the "
        "tracker noise and dropout"
        + ("" if noisy else " (none configured here, so the run does not depend on it)")
        + "; see scenes/randomized.toml"
    )
