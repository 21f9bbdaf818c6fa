"""Property tests (Hypothesis): configuration round trips on drawn trees. A few leaf keys of the
whole tree get drawn valid values (numbers in their range, one of their choices, booleans,
arrays of their length); then TOML -> config -> TOML -> config and config -> dict -> config give
the same tree, value for value. Derandomized, modest example counts."""

from __future__ import annotations

import dataclasses
import types
import typing

import pytest
from hypothesis import given, reject, settings
from hypothesis import strategies as st

from lapservo.config import (
    ConfigError,
    SceneConfig,
    config_from_dict,
    config_to_dict,
    load_config,
    to_toml,
)
from lapservo.schema import convert, walk_params

PROPS = settings(max_examples=30, deadline=None, derandomize=True)


def _leaf_strategy(f: dataclasses.Field, tp) -> st.SearchStrategy | None:
    """Valid values of one parameter, or None for those drawn here not at all (free strings,
    paths, tables, arrays of tables)."""
    md = f.metadata
    origin, args = typing.get_origin(tp), [a for a in typing.get_args(tp) if a is not type(None)]
    if origin in (typing.Union, types.UnionType):
        return _leaf_strategy(f, args[0]) if len(args) == 1 else None
    if origin in (tuple, list):
        if not args or dataclasses.is_dataclass(args[0]):
            return None
        n = md.get("length") or (len(args) if origin is tuple and args[-1] is not Ellipsis else None)
        elem = _scalar(args[0], md)
        if n is None or elem is None:
            return None
        return st.lists(elem, min_size=n, max_size=n)
    return _scalar(tp, md)


def _scalar(tp, md) -> st.SearchStrategy | None:
    if md.get("choices") is not None:
        return st.sampled_from(list(md["choices"]))
    rng = md.get("range")
    if tp is bool:
        return st.booleans()
    if tp is int and rng is not None:
        return st.integers(int(rng[0]), int(min(rng[1], 10**9)))
    if tp is float and rng is not None:
        return st.floats(float(rng[0]), float(rng[1]), allow_nan=False, allow_infinity=False)
    return None


LEAVES = {
    k: s
    for k, f, tp in walk_params(SceneConfig)
    if k not in ("name", "forces", "occluders") and (s := _leaf_strategy(f, tp)) is not None
}


def _nest(pairs: dict) -> dict:
    out: dict = {}
    for key, value in pairs.items():
        node = out
        *head, last = key.split(".")
        for p in head:
            node = node.setdefault(p, {})
        node[last] = value
    return out


@st.composite
def trees(draw) -> dict:
    keys = draw(st.lists(st.sampled_from(sorted(LEAVES)), min_size=1, max_size=6, unique=True))
    return _nest({k: draw(LEAVES[k]) for k in keys})


def _build(data: dict) -> SceneConfig:
    try:
        return config_from_dict(data, "drawn.toml")
    except ConfigError as e:  # a cross-key rule the draw broke (e.g. physics_vertices)
        if "out of range" in str(e) or "not allowed" in str(e) or "unknown key" in str(e):
            raise  # a drawn value is valid by construction: a per-key refusal is a bug
        reject()


def test_the_drawn_keys_cover_most_of_the_tree():
    assert len(LEAVES) > 100, len(LEAVES)


@PROPS
@given(data=trees())
def test_toml_config_toml_round_trip(data, tmp_path_factory):
    cfg = _build(data)
    path = tmp_path_factory.mktemp("rt") / "drawn.toml"
    text = to_toml(cfg)
    path.write_text(text)
    again = load_config(path)
    assert config_to_dict(again) == config_to_dict(cfg)
    assert to_toml(again) == text
    # every drawn key reads back as drawn (floats bit for bit)
    flat = config_to_dict(again)
    for key in _keys(data):
        node_in, node_out = data, flat
        for p in key.split("."):
            node_in, node_out = node_in[p], node_out[p]
        assert node_out == node_in, key


@PROPS
@given(data=trees())
def test_config_dict_config_round_trip(data):
    cfg = _build(data)
    assert config_from_dict(config_to_dict(cfg), "drawn.toml") == cfg


def _keys(data: dict, prefix: str = ""):
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            yield from _keys(v, key)
        else:
            yield key


@pytest.mark.parametrize("value,tp", [(1.5, int), (True, float), ("3", float), (float("inf"), float)])
def test_convert_refuses_what_the_type_does_not_allow(value, tp):
    with pytest.raises(ConfigError, match="key 'k'"):
        convert(value, tp, "k", "f.toml", {})
