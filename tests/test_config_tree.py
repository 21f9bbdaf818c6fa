"""The one configuration tree: every ranged key is checked at both bounds, unknown sections and
keys are errors, every key is read by the code and documented, ``--set`` and ``to_toml``."""

from __future__ import annotations

import re
import typing
from pathlib import Path

import pytest

from lapservo.config import (
    SECTIONS,
    ConfigError,
    SceneConfig,
    config_from_dict,
    config_to_dict,
    load_config,
    to_toml,
)
from lapservo.schema import walk_params

ROOT = Path(__file__).resolve().parents[1]
PARAMS = [(k, f, tp) for k, f, tp in walk_params(SceneConfig) if k != "forces"]


def _nest(key: str, value) -> dict:
    out: dict = {}
    node = out
    parts = key.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return out


def _base_type(tp):
    args = [a for a in typing.get_args(tp) if a is not type(None)]
    origin = typing.get_origin(tp)
    if origin in (tuple, list):
        return origin, args[0] if args else float
    if args and origin is not None:
        return None, args[0]
    return None, tp


RANGED = [(k, f, tp) for k, f, tp in PARAMS if f.metadata.get("range") is not None]


@pytest.mark.parametrize("key,f,tp", RANGED, ids=[k for k, _, _ in RANGED])
def test_both_bounds_of_every_ranged_key(key, f, tp):
    lo, hi = f.metadata["range"]
    seq, elem = _base_type(tp)
    step = 1 if elem is int else max(abs(lo), abs(hi), 1.0) * 1e-6
    default = f.default if f.default is not f.default_factory else None
    for bad in (lo - step, hi + step):
        bad = int(round(bad)) if elem is int else bad
        value = bad
        if seq is not None:
            n = f.metadata.get("length") or len(default or [0])
            value = [bad] * n
        with pytest.raises(ConfigError, match=re.escape(key)):
            config_from_dict(_nest(key, value), "t.toml")
        with pytest.raises(ConfigError, match=re.escape(key)):
            config_from_dict({}, "t.toml", ".", [f"{key}={value!r}".replace("'", '"')])


def test_unknown_sections_and_keys_name_the_file_the_key_and_what_is_allowed():
    with pytest.raises(ConfigError, match=r"t.toml: unknown key 'loggin'.*allowed keys.*recording"):
        config_from_dict({"loggin": {}}, "t.toml")
    with pytest.raises(ConfigError, match=r"t.toml: unknown key 'ik.rcm_cots'.*rcm_cost"):
        config_from_dict({"ik": {"rcm_cots": 5}}, "t.toml")
    with pytest.raises(ConfigError, match=r"t.toml: .*ik.rcm_cost.*-5"):
        config_from_dict({"ik": {"rcm_cost": -5}}, "t.toml")
    with pytest.raises(ConfigError, match=r"tracker.klt.win_pxx"):
        config_from_dict({"tracker": {"klt": {"win_pxx": 3}}}, "t.toml")


def test_set_overrides_go_through_the_same_validation():
    cfg = config_from_dict({}, "t.toml", ".", ["controller.gain=3", "ik.rcm_cost=50",
                                               "controller.interaction=mean", "plan.kind='sweep'"])
    assert cfg.controller.gain == 3.0 and cfg.ik.rcm_cost == 50.0
    assert cfg.controller.interaction == "mean" and cfg.plan.kind == "sweep"
    with pytest.raises(ConfigError, match=r"--set controller.gain=abc.*controller.gain.*number"):
        config_from_dict({}, "t.toml", ".", ["controller.gain=abc"])
    with pytest.raises(ConfigError, match=r"--set nope.x=1.*unknown key 'nope'"):
        config_from_dict({}, "t.toml", ".", ["nope.x=1"])
    with pytest.raises(ConfigError, match=r"expected KEY=VALUE"):
        config_from_dict({}, "t.toml", ".", ["controller.gain"])


def test_to_toml_round_trips_every_packaged_scene(tmp_path):
    for p in sorted((ROOT / "scenes").glob("*.toml")):
        cfg = load_config(p)
        out = tmp_path / p.name
        out.write_text(to_toml(cfg))
        again = load_config(out)
        assert config_to_dict(again) == config_to_dict(cfg), p.name


def test_every_key_is_read_by_the_code():
    """No silently ignored configuration: each leaf name is read as an attribute somewhere in
    src/ outside its own declaration."""
    src = "\n".join(
        p.read_text() for p in (ROOT / "src" / "lapservo").rglob("*.py")
    )
    missing = []
    for key, _f, _ in walk_params(SceneConfig):
        name = key.split(".")[-1]
        if not re.search(rf"\.{name}\b", src):
            missing.append(key)
    assert not missing, f"configuration keys never read: {missing}"


def test_docs_scene_md_documents_every_section_and_only_real_keys():
    text = (ROOT / "docs" / "scene.md").read_text()
    keys = {k for k, _, _ in walk_params(SceneConfig)} | {"name"}
    for sec in SECTIONS:
        assert f"[{sec}]" in text or f"[[{sec}]]" in text, f"section [{sec}] not in docs/scene.md"
    documented = set(re.findall(r"`((?:{})\.[a-z_.]+)`".format("|".join(SECTIONS)), text))
    unknown = sorted(d for d in documented if d not in keys and not d.startswith("forces"))
    assert not unknown, f"docs/scene.md documents keys that do not exist: {unknown}"
