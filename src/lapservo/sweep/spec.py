"""A sweep: scenes x controllers x seeds x variants, each run a fully resolved configuration.

A spec comes from the command line or a TOML file (``studies/*.toml``)::

    [sweep]
    scenes = ["breathing", "retraction", "combined"]
    controllers = ["open_loop", "stacked", "thesis"]
    seeds = "0-9"                       # or [0, 1, 2]
    variants = ["none", "noise:3", "latency:0.1"]   # or joined: "estimator:deform+noise:3"
    set = ["randomize.enabled=true"]    # --set overrides for every run
    seconds = 10.0
    allow_identical_seeds = false       # refuse seeds that all draw the same scenario

    [sweep.scene_set]                   # more overrides for one scene's runs
    breathing = ["randomize.breathing_phase=[0.0, 1.0]"]

Every run's directory is named by a hash of its resolved configuration (and seed), so a sweep
started again finds the runs it already has.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from lapservo.config import SceneConfig, config_to_dict, load_config
from lapservo.resources import scene_path
from lapservo.schema import ConfigError, check_fields, from_dict, param, read_toml

#: Variant name -> ``--set`` overrides (``name:value``).
VARIANTS = {
    "none": lambda v: [],
    "noise": lambda v: [f"tracker.pixel_noise_px={float(v)}"],
    "dropout": lambda v: [f"tracker.dropout={float(v)}"],
    "latency": lambda v: [f"controller.latency_s={float(v)}"],
    "gain": lambda v: [f"controller.gain={float(v)}"],
    "depth": lambda v: [f"controller.depth={json.dumps(v)}"],
    "interaction": lambda v: [f"controller.interaction={json.dumps(v)}"],
    "estimator": lambda v: [f"estimator.name={json.dumps(v)}"],
    "features": lambda v: [f"controller.features={json.dumps(v)}"],
    "feedforward": lambda v: [f"controller.feedforward={json.dumps(v)}"],
}


def variant_sets(variant: str) -> list[str]:
    """The overrides of a variant: ``none``, ``noise:3``, ``latency:0.1``, ... or several joined
    by ``+`` (``estimator:deform+features:estimated+noise:3``), applied left to right."""
    out = []
    for part in variant.split("+"):
        kind, _, val = part.partition(":")
        if kind not in VARIANTS or (kind != "none" and not val) or (kind == "none" and "+" in variant):
            raise ConfigError(
                f"variant {variant!r}: use none, KIND:VALUE or KIND:VALUE+KIND:VALUE... with KIND "
                f"one of {', '.join(k for k in VARIANTS if k != 'none')}"
            )
        try:
            out += VARIANTS[kind](val)
        except ValueError as e:
            raise ConfigError(f"variant {variant!r}: {e}") from None
    return out


def parse_seeds(spec) -> list[int]:
    """``"0-9"``, ``"0,3,5"``, ``[0, 1]`` or an int -> sorted unique seeds."""
    if isinstance(spec, int):
        return [spec]
    if isinstance(spec, (list, tuple)):
        out = [int(s) for s in spec]
    else:
        out = []
        for part in str(spec).split(","):
            part = part.strip()
            if not part:
                continue
            lo, sep, hi = part.partition("-")
            try:
                out += list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
            except ValueError:
                raise ConfigError(f"seeds {spec!r}: use e.g. 0-9 or 0,3,5") from None
    if not out or min(out) < 0:
        raise ConfigError(f"seeds {spec!r}: need at least one seed >= 0")
    return sorted(set(out))


@dataclass(frozen=True)
class SweepSpec:
    """[sweep]: what to run."""

    scenes: list[str] = param([], doc="scene files or packaged scene names")
    controllers: list[str] = param(["open_loop", "stacked", "thesis"], doc="controller specs")
    seeds: str = param("0-9", doc="seeds: 0-9, or 0,3,5")
    variants: list[str] = param(
        ["none"], doc="none | noise:PX | latency:S | gain:G | estimator:NAME | features:F | ..., "
        "or several joined by +"
    )
    set: list[str] = param([], doc="--set overrides applied to every run")
    scene_set: dict = param({}, doc="scene name -> more --set overrides for that scene's runs")
    seconds: float = param(10.0, range=(0.1, 3600.0), doc="sim time of each run")
    record: bool = param(False, doc="write each run's Rerun recording")
    allow_identical_seeds: bool = param(
        False, doc="run seeds that all draw the same scenario (refused by default: intervals "
        "over identical runs mean nothing)"
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.scenes:
            raise ConfigError("key 'scenes' is empty: give at least one scene")
        if not self.controllers:
            raise ConfigError("key 'controllers' is empty")
        parse_seeds(self.seeds)
        for v in self.variants:
            variant_sets(v)
        for k, v in self.scene_set.items():
            if k not in self.scenes or not isinstance(v, list):
                raise ConfigError(
                    f"key 'scene_set.{k}': must name one of the scenes {self.scenes} and be a "
                    "list of KEY=VALUE overrides"
                )


def load_spec(path: str | Path) -> SweepSpec:
    data, src = read_toml(path)
    if set(data) - {"sweep"}:
        raise ConfigError(f"{src}: unknown sections {sorted(set(data) - {'sweep'})}; use [sweep]")
    table = dict(data.get("sweep", {}))
    if isinstance(table.get("seeds"), (list, int)):
        table["seeds"] = ",".join(str(s) for s in parse_seeds(table["seeds"]))
    base = Path(path).resolve().parent
    table["scenes"] = [
        str((base / s).resolve()) if s.endswith(".toml") and not Path(s).is_absolute() else s
        for s in table.get("scenes", [])
    ]
    return from_dict(SweepSpec, table, src=src, prefix="sweep")


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: labels, the resolved configuration (as a table) and its id."""

    scene: str
    controller: str
    seed: int
    variant: str
    config: dict = field(repr=False)
    run_id: str = ""

    @property
    def labels(self) -> dict:
        return {"scene": self.scene, "controller": self.controller, "seed": self.seed,
                "variant": self.variant, "run_id": self.run_id}


#: Keys added to the configuration tree after sweep folders were first written (2026-12-22):
#: left out of a run's hash while they hold their defaults, so a folder written before them
#: resumes (a run with these keys at their defaults is the same run, bit for bit).
LATER_KEYS = (("run", "max_reset_attempts"), ("liver", "repair"), ("estimator",),
              ("occluders",), ("controller", "features"), ("health", "max_following_ratio"),
              ("controller", "feedforward"))


@functools.cache
def _tree_defaults() -> dict:
    """The configuration tree's defaults as a dict (built once: every run's hash reads it)."""
    return config_to_dict(SceneConfig())


def _without_later_defaults(config: dict) -> dict:
    default = _tree_defaults()
    out = json.loads(json.dumps(config))
    for path in LATER_KEYS:
        d, c = default, out
        for k in path[:-1]:
            d, c = d.get(k, {}), c.get(k, {})
        if path[-1] in c and c[path[-1]] == d.get(path[-1]):
            del c[path[-1]]
    return out


def config_hash(config: dict, seed: int) -> str:
    """12 hex digits of the SHA-256 of the resolved configuration and seed (keys added later,
    :data:`LATER_KEYS`, left out at their defaults)."""
    blob = json.dumps({"config": _without_later_defaults(config), "seed": seed},
                      sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def expand(spec: SweepSpec) -> list[RunSpec]:
    """Every run of the sweep, resolved and validated (a bad scene, key or controller fails
    here, before anything runs)."""
    runs = []
    for scene in spec.scenes:
        path = scene_path(scene)
        for variant in spec.variants:
            for ctrl in spec.controllers:
                for seed in parse_seeds(spec.seeds):
                    sets = [*spec.set, *spec.scene_set.get(scene, []), *variant_sets(variant),
                            f"controller.name={json.dumps(ctrl)}", f"run.seed={seed}",
                            f"run.seconds={spec.seconds}",
                            f"recording.enabled={'true' if spec.record else 'false'}"]
                    cfg = config_to_dict(load_config(path, sets))
                    label = Path(scene).stem if scene.endswith(".toml") else scene
                    runs.append(RunSpec(label, ctrl, seed, variant, cfg, config_hash(cfg, seed)))
    return runs
