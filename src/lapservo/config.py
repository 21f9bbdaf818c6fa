"""The configuration tree: every section of a lapservo TOML file, and its one loader.

A file (``scenes/*.toml``) is one :class:`SceneConfig`; its top-level tables are the sections,
each a frozen dataclass defined once with its defaults, ranges, allowed values and docs
(:mod:`lapservo.schema`), next to the code that reads it:

    [liver] [placement] [render] [physics] [breathing] [retraction] [[forces]]
                   lapservo.scene.config (re-exported here)
    [[occluders]]  lapservo.occluder_config.OccluderItem
    [arm]          lapservo.scene.arm_config.ArmConfig
    [ik]           lapservo.ik.config.IKConfig
    [tracker]      lapservo.tracking.config.TrackerConfig, with [tracker.klt] (KLTConfig)
    [controller]   lapservo.control.config.ControllerConfig
    [plan] [run] [recording] [health]   lapservo.run_config
    [estimator]    lapservo.estimation.config.EstimatorConfig, with [estimator.<name>]

:func:`load_config` validates every section of a file; an unknown section or key is a
:class:`ConfigError` naming the file, the key and what is allowed. ``overrides`` (the CLI's
``--set a.b=c``) go through the same validation. :func:`to_toml` writes a resolved tree back.
Defaults and their sources are documented in docs/scene.md and docs/method.md.
"""

from __future__ import annotations

import copy
import dataclasses
import re
import tomllib
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lapservo.config_toml import config_to_dict, to_toml  # noqa: F401 - re-exported (the writer)
from lapservo.control.config import ControllerConfig
from lapservo.estimation.config import EstimatorConfig
from lapservo.ik.config import IKConfig
from lapservo.occluder_config import OccluderItem
from lapservo.run_config import HealthSection, PlanSection, RecordingSection, RunSection
from lapservo.scenario import RandomizeSection, check_randomize
from lapservo.scene.arm_config import ArmConfig
from lapservo.scene.config import (  # noqa: F401 - re-exported: the scene's sections
    BreathingSection,
    ForceItem,
    LiverSection,
    PhysicsSection,
    PlacementSection,
    RenderSection,
    RetractionSection,
)
from lapservo.scene.regions import REGION_NAMES
from lapservo.schema import (  # noqa: F401 - re-exported: the mechanism's public names
    ConfigError,
    _f,
    check_fields,
    convert,
    from_dict,
    param,
    read_toml,
    section,
    walk_params,
)
from lapservo.tracking.config import TrackerConfig

#: Backwards-compatible name of the ``[arm]`` section.
ArmSection = ArmConfig


@section
@dataclass(frozen=True)
class SceneConfig:
    """The whole configuration tree: one scene file (``scenes/*.toml``)."""

    name: str = _f("scene", doc="run name (letters, digits, '-', '_', '.')")
    liver: LiverSection = field(default_factory=LiverSection)
    arm: ArmConfig = field(default_factory=ArmConfig)
    placement: PlacementSection = field(default_factory=PlacementSection)
    render: RenderSection = field(default_factory=RenderSection)
    physics: PhysicsSection = field(default_factory=PhysicsSection)
    breathing: BreathingSection = field(default_factory=BreathingSection)
    retraction: RetractionSection = field(default_factory=RetractionSection)
    forces: list[ForceItem] = field(default_factory=list)
    occluders: list[OccluderItem] = field(default_factory=list)
    plan: PlanSection = field(default_factory=PlanSection)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    ik: IKConfig = field(default_factory=IKConfig)
    run: RunSection = field(default_factory=RunSection)
    recording: RecordingSection = field(default_factory=RecordingSection)
    randomize: RandomizeSection = field(default_factory=RandomizeSection)
    health: HealthSection = field(default_factory=HealthSection)
    #: Directory relative paths in the file are resolved against (set by the loader).
    base_dir: str = _f(".")


#: The top-level sections (tables) of a file, in the order :func:`to_toml` writes them.
SECTIONS = tuple(f.name for f in dataclasses.fields(SceneConfig) if f.name not in ("name", "base_dir"))


# ----------------------------------------------------------------------------- loading


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"controller.gain=3"`` -> (["controller", "gain"], 3). The value is read as a TOML value
    (numbers, true/false, "strings", [arrays]); a bare word is taken as a string."""
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key or any(not p.strip() for p in key.split(".")):
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE with a dotted key, e.g. controller.gain=3")
    raw = raw.strip()
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return [p.strip() for p in key.split(".")], value


def apply_overrides(data: dict, overrides: typing.Iterable[str]) -> dict:
    """A copy of the raw table ``data`` with each ``KEY=VALUE`` set (dotted keys into tables)."""
    out = copy.deepcopy(data)
    for item in overrides:
        path, value = parse_override(item)
        node = out
        for i, part in enumerate(path[:-1]):
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ConfigError(
                    f"--set {item!r}: '{'.'.join(path[: i + 1])}' is not a table"
                )
            node = nxt
        node[path[-1]] = value
    return out


def config_from_dict(
    data: dict, src: str = "<dict>", base_dir: str | Path = ".", overrides: typing.Iterable[str] = ()
) -> SceneConfig:
    """Validate a whole tree given as a (TOML) table, then each override through the same
    checks; ConfigError names ``src`` (or the ``--set`` item) and the key."""
    cfg = from_dict(SceneConfig, data, src=src)
    overrides = list(overrides)
    if overrides:
        try:
            cfg = from_dict(SceneConfig, apply_overrides(data, overrides), src=f"{src} with --set")
        except ConfigError:
            for item in overrides:  # name the culprit when one override alone is wrong
                from_dict(SceneConfig, apply_overrides(data, [item]), src=f"--set {item}")
            raise
    cfg = dataclasses.replace(cfg, base_dir=str(Path(base_dir).resolve()))
    cfg = _resolve_paths(cfg, overrides)
    validate_scene_config(cfg, src)
    return cfg


def load_config(path: str | Path, overrides: typing.Iterable[str] = ()) -> SceneConfig:
    """Load and validate a scene file (every section) plus ``--set`` overrides."""
    data, src = read_toml(path)
    if not data:
        raise ConfigError(
            f"{src}: the file is empty; a scene file needs at least name = \"...\" (every "
            "other key has a default: see `lapservo config demo`)"
        )
    return config_from_dict(data, src, Path(path).resolve().parent, overrides)


def load_scene_config(path: str | Path, overrides: typing.Iterable[str] = ()) -> SceneConfig:
    """Same as :func:`load_config` (the name the scene code has always used)."""
    return load_config(path, overrides)


def load_section(path: str | Path, section: str, cls: type, required: bool = False) -> Any:
    """One top-level ``[section]`` of a file as dataclass ``cls`` (defaults when missing)."""
    data, src = read_toml(path)
    if section not in data:
        if required:
            raise ConfigError(f"{src}: missing section [{section}]")
        return cls()
    return convert(data[section], cls, section, src, {})


def with_overrides(cfg: SceneConfig, overrides: typing.Iterable[str]) -> SceneConfig:
    """``cfg`` with ``KEY=VALUE`` overrides applied through the loader's validation."""
    overrides = list(overrides)
    if not overrides:
        return cfg
    return config_from_dict(config_to_dict(cfg), f"<config {cfg.name}>", cfg.base_dir, overrides)


def _resolve_paths(cfg: SceneConfig, overrides: typing.Sequence[str] = ()) -> SceneConfig:
    """``liver.source`` made absolute: a path given in a file resolves against the file's
    folder, one given by ``--set liver.source=...`` against the current directory (as any
    command-line path)."""
    src = cfg.liver.source
    if src != "generated" and not Path(src).is_absolute():
        from_set = any(item.partition("=")[0].strip() == "liver.source" for item in overrides)
        base = Path.cwd() if from_set else Path(cfg.base_dir)
        liver = dataclasses.replace(cfg.liver, source=str((base / src).resolve()))
        cfg = dataclasses.replace(cfg, liver=liver)
    return cfg


def validate_scene_config(cfg: SceneConfig, src: str = "<config>") -> None:
    """Cross-section checks; raises ConfigError."""
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}", cfg.name) or ".." in cfg.name:
        raise ConfigError(
            f"{src}: key 'name' = {cfg.name!r}: use letters, digits, '-', '_' and '.', "
            "starting with a letter or digit (it names the run's output folder)"
        )
    if cfg.liver.source != "generated":
        p = resolve_liver_source(cfg)
        if not p.is_file():
            raise ConfigError(
                f"{src}: key 'liver.source' = {cfg.liver.source!r}: file not found (looked at {p})"
            )
        if p.suffix.lower() not in (".obj", ".stl", ".ply"):
            raise ConfigError(
                f"{src}: key 'liver.source' must be an .obj, .stl or .ply file, "
                f"got {cfg.liver.source!r}"
            )
    regions = [
        ("placement.target_region", cfg.placement.target_region),
        ("retraction.region", cfg.retraction.region),
        ("plan.roi_region", cfg.plan.roi_region),
    ] + [(f"forces[{i}].region", f.region) for i, f in enumerate(cfg.forces)]
    for key, region in regions:
        if region not in REGION_NAMES:
            raise ConfigError(
                f"{src}: key '{key}' = {region!r} is not a liver region; choose "
                f"one of {REGION_NAMES}"
            )
    pv = cfg.liver.physics_vertices
    if pv and cfg.liver.source != "generated":
        raise ConfigError(
            f"{src}: key 'liver.physics_vertices' = {pv}: a decoupled soft body is built for the "
            f"generated liver only (liver.source = {cfg.liver.source!r}); use 0 with an organ "
            "mesh (large meshes are decimated to liver.decimate_to_faces)"
        )
    if pv and (pv < 100 or pv >= cfg.liver.target_vertices):
        raise ConfigError(
            f"{src}: key 'liver.physics_vertices' = {pv}: use 0 (the soft body on the rendered "
            "surface) or a number from 100 to fewer than the rendered surface's vertices "
            f"(liver.target_vertices = {cfg.liver.target_vertices})"
        )
    d = cfg.retraction.direction_liver
    if sum(x * x for x in d) < 1e-6:
        raise ConfigError(f"{src}: key 'retraction.direction_liver' must be a non-zero vector")
    for i, o in enumerate(cfg.occluders):
        o.check(f"occluders[{i}]", src)
    for i, f in enumerate(cfg.forces):
        if f.end_s < f.start_s:
            raise ConfigError(f"{src}: key 'forces[{i}].end_s' = {f.end_s} must be >= start_s")
    if cfg.randomize.enabled:  # ranges that need a part of the scene it does not have
        try:
            check_randomize(cfg.randomize, cfg)
        except ConfigError as e:
            raise ConfigError(f"{src}: {e}") from None


def resolve_liver_source(cfg: SceneConfig) -> Path | None:
    """Absolute path of a user organ mesh, or None for the generated liver."""
    if cfg.liver.source == "generated":
        return None
    p = Path(cfg.liver.source)
    return p if p.is_absolute() else Path(cfg.base_dir) / p
