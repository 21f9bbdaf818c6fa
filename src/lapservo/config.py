"""TOML configuration -> typed, validated, frozen dataclasses.

A generic loader (:func:`from_dict`) fills any dataclass from a TOML table, recursing into nested
dataclasses, tuples, lists of dataclasses and ``X | None``, and validating each value against
the field's metadata: ``range=(lo, hi)`` (inclusive), ``choices=(...)``, ``length=n``. Any
problem raises one :class:`ConfigError` that names the file, the dotted key, the value and what
is allowed. Other modules add their own sections by defining a dataclass and calling
:func:`load_section` (``[plan]``, ``[run]``, ``[controller]``, ``[tracker]``, ...); the scene
loader ignores the sections listed in :data:`OTHER_SECTIONS` and rejects any other unknown key.

Defaults cite ../shared/PARAMETERS.md.
"""

from __future__ import annotations

import dataclasses
import sys
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: Top-level TOML sections owned by other modules; :func:`load_scene_config` skips them.
OTHER_SECTIONS = frozenset(
    {"plan", "run", "controller", "tracker", "ik", "features", "logging", "recording", "loop"}
)


class ConfigError(ValueError):
    """A configuration problem; the message names the file, the key and what is allowed."""


def _f(
    default: Any,
    *,
    range: tuple | None = None,
    choices: tuple | None = None,
    length: int | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with validation metadata (tuple/list defaults are copied)."""
    md = {"range": range, "choices": choices, "length": length, "doc": doc}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=md)
    return field(default=default, metadata=md)


# ----------------------------------------------------------------------------- scene sections


@dataclass(frozen=True)
class LiverSection:
    """[liver]: the organ mesh, its soft-body material and its texture."""

    source: str = _f("generated", doc="'generated' or a path to an OBJ/STL/PLY surface mesh")
    target_vertices: int = _f(600, range=(100, 200_000), doc="vertices of the generated mesh")
    seed: int = _f(0, range=(0, 2**31 - 1))
    size_m: tuple[float, float, float] = _f(
        (0.21, 0.16, 0.11),
        range=(0.02, 0.5),
        length=3,
        doc="transverse, cranio-caudal, antero-posterior size (PARAMETERS.md: 20-22.5, "
        "15-17.5, 10-12.5 cm)",
    )
    mesh_unit_m: float = _f(
        0.0, range=(0.0, 1.0), doc="user mesh: metres per file unit (0 = guess from the size)"
    )
    decimate_to_faces: int = _f(0, range=(0, 1_000_000), doc="user mesh: 0 = keep")
    young_pa: float = _f(5000.0, range=(500.0, 100_000.0), doc="PARAMETERS.md: 5 kPa (2-10)")
    poisson: float = _f(0.4, range=(0.0, 0.45), doc="PARAMETERS.md: 0.3-0.45 is stable")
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


@dataclass(frozen=True)
class ArmSection:
    """[arm]: which scope carrier. 'jaco' = robot's arm builder; 'free' = a mocap-held scope."""

    kind: str = _f("jaco", choices=("jaco", "free"))
    scope_type: str = _f(
        "30deg", choices=("0deg", "30deg"), doc="PARAMETERS.md: 30 deg is the general standard"
    )
    tilt_deg: float = _f(30.0, range=(0.0, 60.0), doc="home shaft tilt from the vertical")


@dataclass(frozen=True)
class PlacementSection:
    """[placement]: where the patient goes relative to the scope's home pose."""

    working_distance_m: float = _f(0.10, range=(0.08, 0.12), doc="PARAMETERS.md: 80-120 mm")
    insertion_depth_m: float = _f(0.07, range=(0.01, 0.15), doc="PARAMETERS.md: 10-150 mm")
    target_region: str = _f("superior_medial", doc="liver region centred in the home view")


@dataclass(frozen=True)
class RenderSection:
    """[render]: off-screen camera images."""

    width: int = _f(320, range=(16, 1920), doc="PARAMETERS.md: 320x240 CI, 640x480 review")
    height: int = _f(240, range=(16, 1440))
    fps_hz: float = _f(30.0, range=(1.0, 120.0), doc="PARAMETERS.md: 25-30 Hz")
    msaa_samples: int = _f(
        0,
        range=(0, 16),
        doc="off-screen multisampling; 4x costs ~4x the RGB time on a CPU "
        "(llvmpipe) and changes only edge pixels (mean 0.1 grey level at 320x240)",
    )


@dataclass(frozen=True)
class PhysicsSection:
    """[physics]: integrator settings (flex elasticity needs Euler; DESIGN.md)."""

    timestep_s: float = _f(0.001, range=(0.0001, 0.005))
    gravity: bool = _f(True, doc="world gravity (the liver is always gravity-compensated)")


@dataclass(frozen=True)
class BreathingSection:
    """[breathing]: cos^4 motion of the pinned liver base (PARAMETERS.md)."""

    enabled: bool = _f(False)
    amplitude_m: float = _f(0.010, range=(0.0, 0.04), doc="cranio-caudal peak-to-peak, 10 mm")
    rate_hz: float = _f(0.2, range=(0.05, 1.0), doc="12/min = 0.2 Hz (0.2-0.33)")
    lateral_ratio: float = _f(0.5, range=(0.0, 2.0), doc="left-right / cranio-caudal")
    ap_ratio: float = _f(0.4, range=(0.0, 2.0), doc="antero-posterior / cranio-caudal")
    start_s: float = _f(0.0, range=(0.0, 1e6))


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


@dataclass(frozen=True)
class ForceItem:
    """[[forces]]: a constant force on a region's vertices between start_s and end_s."""

    region: str = _f("superior_medial")
    force_n: tuple[float, float, float] = _f((0.0, 0.0, -1.0), range=(-100.0, 100.0), length=3)
    frame: str = _f("liver", choices=("liver", "world"))
    start_s: float = _f(0.0, range=(0.0, 1e6))
    end_s: float = _f(1.0, range=(0.0, 1e6))


@dataclass(frozen=True)
class SceneConfig:
    """A whole scene file (``scenes/*.toml``)."""

    name: str = _f("scene")
    liver: LiverSection = field(default_factory=LiverSection)
    arm: ArmSection = field(default_factory=ArmSection)
    placement: PlacementSection = field(default_factory=PlacementSection)
    render: RenderSection = field(default_factory=RenderSection)
    physics: PhysicsSection = field(default_factory=PhysicsSection)
    breathing: BreathingSection = field(default_factory=BreathingSection)
    retraction: RetractionSection = field(default_factory=RetractionSection)
    forces: list[ForceItem] = field(default_factory=list)
    #: Directory relative paths in the file are resolved against (set by the loader).
    base_dir: str = _f(".")


# ----------------------------------------------------------------------------- generic loader


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _convert(value: Any, tp: Any, key: str, src: str, md: dict) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _convert(value, inner, key, src, md)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{src}: [{key}] must be a table, got {value!r}")
        return from_dict(tp, value, src=src, prefix=key)
    if origin is tuple or origin is list:
        seq_ok = isinstance(value, (list, tuple))
        if not seq_ok:
            raise ConfigError(f"{src}: key '{key}' must be an array, got {value!r}")
        n = md.get("length")
        if n is not None and len(value) != n:
            raise ConfigError(f"{src}: key '{key}' must have {n} elements, got {len(value)}")
        if origin is tuple and args and args[-1] is not Ellipsis and len(args) != len(value):
            raise ConfigError(f"{src}: key '{key}' must have {len(args)} elements, got {value!r}")
        elem_types = (
            args
            if origin is tuple and args and args[-1] is not Ellipsis
            else ([args[0]] * len(value))
        )
        sub_md = {"range": md.get("range"), "choices": None, "length": None}
        out = [
            _convert(v, t, f"{key}[{i}]", src, sub_md)
            for i, (v, t) in enumerate(zip(value, elem_types, strict=True))
        ]
        return tuple(out) if origin is tuple else out
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{src}: key '{key}' must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{src}: key '{key}' must be an integer, got {value!r}")
        out = value
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{src}: key '{key}' must be a number, got {value!r}")
        out = float(value)
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{src}: key '{key}' must be a string, got {value!r}")
        out = value
    else:  # pragma: no cover - programming error
        raise TypeError(f"unsupported config field type {_type_name(tp)} for {key}")
    rng = md.get("range")
    if rng is not None and not (rng[0] <= out <= rng[1]):
        raise ConfigError(
            f"{src}: key '{key}' = {value!r} is out of range; allowed [{rng[0]}, {rng[1]}]"
        )
    ch = md.get("choices")
    if ch is not None and out not in ch:
        raise ConfigError(f"{src}: key '{key}' = {value!r} is not allowed; choose one of {ch}")
    return out


def from_dict(
    cls: type, data: dict, src: str = "<dict>", prefix: str = "", ignore: frozenset = frozenset()
) -> Any:
    """Build dataclass ``cls`` from a (TOML) dict, validating every key.

    Args:
        cls: a dataclass type whose fields may carry ``range``/``choices``/``length`` metadata.
        data: the table.
        src: file name used in error messages.
        prefix: dotted key of this table in the file.
        ignore: keys to skip silently (sections owned by other modules).
    Raises:
        ConfigError naming ``src`` and the dotted key for unknown keys or bad values.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else k
        if k in ignore:
            continue
        if k not in fields or k == "base_dir":
            allowed = ", ".join(n for n in fields if n != "base_dir")
            raise ConfigError(f"{src}: unknown key '{key}'; allowed keys: {allowed}")
        f = fields[k]
        tp = hints[k]
        if typing.get_origin(tp) is list and dataclasses.is_dataclass(typing.get_args(tp)[0]):
            if not isinstance(v, list):
                raise ConfigError(f"{src}: '{key}' must be an array of tables ([[{key}]])")
            kwargs[k] = [
                from_dict(typing.get_args(tp)[0], item, src, f"{key}[{i}]")
                if isinstance(item, dict)
                else _raise(ConfigError(f"{src}: '{key}[{i}]' must be a table"))
                for i, item in enumerate(v)
            ]
            continue
        kwargs[k] = _convert(v, tp, key, src, dict(f.metadata))
    return cls(**kwargs)


def _raise(e: Exception):
    raise e


def _read_toml(path: str | Path) -> tuple[dict, str]:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: configuration file not found")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh), str(p)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: invalid TOML: {e}") from e


def load_section(path: str | Path, section: str, cls: type, required: bool = False) -> Any:
    """Load one top-level ``[section]`` of a TOML file into dataclass ``cls``.

    Missing section -> ``cls()`` defaults (or ConfigError when ``required``).
    """
    data, src = _read_toml(path)
    if section not in data:
        if required:
            raise ConfigError(f"{src}: missing section [{section}]")
        return cls()
    return _convert(data[section], cls, section, src, {})


def load_scene_config(path: str | Path) -> SceneConfig:
    """Load and validate a scene TOML file (``scenes/*.toml``) into a :class:`SceneConfig`.

    Relative ``liver.source`` paths are resolved against the file's directory. Sections named in
    :data:`OTHER_SECTIONS` are skipped; any other unknown key raises :class:`ConfigError`.
    """
    data, src = _read_toml(path)
    cfg = from_dict(SceneConfig, data, src=src, ignore=OTHER_SECTIONS)
    cfg = dataclasses.replace(cfg, base_dir=str(Path(path).resolve().parent))
    validate_scene_config(cfg, src)
    return cfg


def validate_scene_config(cfg: SceneConfig, src: str = "<config>") -> None:
    """Cross-field checks; raises ConfigError."""
    from lapservo.scene.liver import REGION_NAMES

    if cfg.liver.source != "generated":
        p = Path(cfg.liver.source)
        if not p.is_absolute():
            p = Path(cfg.base_dir) / p
        if not p.is_file():
            raise ConfigError(
                f"{src}: key 'liver.source' = {cfg.liver.source!r}: file not found (looked at {p})"
            )
        if p.suffix.lower() not in (".obj", ".stl", ".ply"):
            raise ConfigError(
                f"{src}: key 'liver.source' must be an .obj, .stl or .ply file, "
                f"got {cfg.liver.source!r}"
            )
    for key, region in [
        ("placement.target_region", cfg.placement.target_region),
        ("retraction.region", cfg.retraction.region),
    ] + [(f"forces[{i}].region", f.region) for i, f in enumerate(cfg.forces)]:
        if region not in REGION_NAMES:
            raise ConfigError(
                f"{src}: key '{key}' = {region!r} is not a liver region; choose "
                f"one of {REGION_NAMES}"
            )
    d = cfg.retraction.direction_liver
    if sum(x * x for x in d) < 1e-6:
        raise ConfigError(f"{src}: key 'retraction.direction_liver' must be a non-zero vector")
    for i, f in enumerate(cfg.forces):
        if f.end_s < f.start_s:
            raise ConfigError(f"{src}: key 'forces[{i}].end_s' = {f.end_s} must be >= start_s")


def resolve_liver_source(cfg: SceneConfig) -> Path | None:
    """Absolute path of a user organ mesh, or None for the generated liver."""
    if cfg.liver.source == "generated":
        return None
    p = Path(cfg.liver.source)
    return p if p.is_absolute() else Path(cfg.base_dir) / p
