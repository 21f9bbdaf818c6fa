"""The one configuration mechanism: typed dataclass sections whose fields carry their own
defaults, ranges, allowed values and docs, and one validator for all of them.

A section is a frozen dataclass whose fields are declared with :func:`param`::

    @dataclass(frozen=True)
    class IKConfig:
        rcm_cost: float = param(1000.0, range=(1e-9, 1e12), doc="per metre of lateral error")

        def __post_init__(self) -> None:
            check_fields(self)          # ranges / choices / types, also for direct construction

:func:`from_dict` fills a section from a (TOML) table with the same checks and error messages
that name the file and the dotted key; :func:`check_fields` runs them on an object built in
Python. Nothing here imports MuJoCo or any other lapservo module.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import field
from pathlib import Path
from typing import Any

import numpy as np

from lapservo.errors import ConfigError  # noqa: F401 - re-exported here


def param(
    default: Any,
    *,
    range: tuple | None = None,
    choices: tuple | None = None,
    length: int | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with validation metadata.

    range: inclusive (lo, hi) for numbers (and for each element of an array); choices: allowed
    values; length: number of elements of an array; doc: one line for the docs and
    ``lapservo config``. List/dict defaults are copied per instance.
    """
    md = {"range": range, "choices": choices, "length": length, "doc": doc}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=md)
    return field(default=default, metadata=md)


#: Short alias used throughout the config modules.
_f = param


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def convert(value: Any, tp: Any, key: str, src: str, md: dict) -> Any:
    """Check ``value`` against type ``tp`` and metadata ``md``; return it normalised (tuples
    for tuple fields, floats for float fields). Raises ConfigError naming ``src`` and ``key``."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return convert(value, inner, key, src, md)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{src}: [{key}] must be a table, got {value!r}")
        return from_dict(tp, value, src=src, prefix=key)
    if tp is Any:
        return value
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{src}: key '{key}' must be a table, got {value!r}")
        return dict(value)
    if origin is tuple or origin is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{src}: key '{key}' must be an array, got {value!r}")
        n = md.get("length")
        if n is not None and len(value) != n:
            raise ConfigError(f"{src}: key '{key}' must have {n} elements, got {len(value)}")
        fixed = origin is tuple and args and args[-1] is not Ellipsis
        if fixed and len(args) != len(value):
            raise ConfigError(f"{src}: key '{key}' must have {len(args)} elements, got {value!r}")
        elem_types = args if fixed else ([args[0] if args else Any] * len(value))
        sub_md = {"range": md.get("range"), "choices": None, "length": None}
        out = [
            convert(v, t, f"{key}[{i}]", src, sub_md)
            for i, (v, t) in enumerate(zip(value, elem_types, strict=True))
        ]
        return tuple(out) if origin is tuple else out
    if tp is bool:
        if not isinstance(value, (bool, getattr(__import__("numpy"), "bool_", bool))):
            raise ConfigError(f"{src}: key '{key}' must be true or false, got {value!r}")
        return bool(value)
    if tp is int:
        if isinstance(value, bool) or not _is_int(value):
            raise ConfigError(f"{src}: key '{key}' must be an integer, got {value!r}")
        out = int(value)
    elif tp is float:
        if isinstance(value, bool) or not _is_number(value):
            raise ConfigError(f"{src}: key '{key}' must be a number, got {value!r}")
        out = float(value)
        if not math.isfinite(out):
            raise ConfigError(f"{src}: key '{key}' must be a finite number, got {value!r}")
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


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating))


def check_fields(obj: Any, src: str | None = None) -> None:
    """Validate (and normalise in place) every field of dataclass instance ``obj`` against its
    :func:`param` metadata and type. Call it first in ``__post_init__``.

    Raises ConfigError ``"<ClassName>: key 'field' = ... allowed ..."``.
    """
    src = src or type(obj).__name__
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        v = getattr(obj, f.name)
        out = convert(v, hints[f.name], f.name, src, dict(f.metadata))
        if out is not v:
            object.__setattr__(obj, f.name, out)


def from_dict(
    cls: type, data: dict, src: str = "<dict>", prefix: str = "", ignore: frozenset = frozenset()
) -> Any:
    """Build section ``cls`` from a (TOML) table, validating every key.

    Args:
        cls: a dataclass whose fields carry :func:`param` metadata.
        data: the table.
        src: file name used in error messages.
        prefix: dotted key of this table in the file.
        ignore: keys to skip.
    Raises:
        ConfigError naming ``src`` and the dotted key for unknown keys or bad values; a
        cross-field check of the section (a ValueError from its ``__post_init__``) is re-raised
        as ConfigError naming the section.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else k
        if k in ignore:
            continue
        if k not in fields or k == "base_dir":
            allowed = ", ".join(n for n in fields if n != "base_dir")
            where = f"[{prefix}]" if prefix else "the top level"
            raise ConfigError(f"{src}: unknown key '{key}'; allowed keys in {where}: {allowed}")
        tp = hints[k]
        if typing.get_origin(tp) is list and dataclasses.is_dataclass(typing.get_args(tp)[0]):
            item_cls = typing.get_args(tp)[0]
            if not isinstance(v, list):
                raise ConfigError(f"{src}: '{key}' must be an array of tables ([[{key}]])")
            items = []
            for i, item in enumerate(v):
                if not isinstance(item, dict):
                    raise ConfigError(f"{src}: '{key}[{i}]' must be a table")
                items.append(from_dict(item_cls, item, src, f"{key}[{i}]"))
            kwargs[k] = items
            continue
        kwargs[k] = convert(v, tp, key, src, dict(fields[k].metadata))
    try:
        return cls(**kwargs)
    except ConfigError as e:
        msg = str(e)
        if msg.startswith(f"{cls.__name__}: "):
            msg = msg[len(cls.__name__) + 2 :]
            raise ConfigError(f"{src}: [{prefix or 'top level'}] {msg}") from None
        raise
    except ValueError as e:
        raise ConfigError(f"{src}: [{prefix or 'top level'}] {e}") from None


def read_toml(path: str | Path) -> tuple[dict, str]:
    """(table, file name) of a TOML file; ConfigError for a missing file or bad syntax."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: configuration file not found")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh), str(p)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: invalid TOML: {e}") from e
    except UnicodeDecodeError as e:
        raise ConfigError(f"{p}: not a UTF-8 text file: {e}") from e


def walk_params(cls: type, prefix: str = ""):
    """Yield (dotted key, dataclasses.Field, type) of every leaf parameter of a section tree
    (nested sections recurse; arrays of tables are yielded as one leaf)."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if not f.init or f.name == "base_dir":
            continue
        key = f"{prefix}.{f.name}" if prefix else f.name
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            yield from walk_params(tp, key)
        else:
            yield key, f, tp


def section(cls: type) -> type:
    """Class decorator for a frozen dataclass section: validates every field on construction
    (:func:`check_fields`), then runs the class's own ``__post_init__`` (cross-field checks).

    A dataclass's ``__init__`` calls ``__post_init__`` only if the class had one when
    ``@dataclass`` made it, so for a class without one the check is added to ``__init__``
    (it used to be skipped: ``RenderSection(width=10**12)`` was accepted)."""
    own = cls.__dict__.get("__post_init__")

    def __post_init__(self) -> None:
        check_fields(self)
        if own is not None:
            own(self)

    cls.__post_init__ = __post_init__
    if own is None:
        init = cls.__init__

        def __init__(self, *args, **kwargs) -> None:
            init(self, *args, **kwargs)
            __post_init__(self)

        __init__.__doc__, __init__.__wrapped__ = init.__doc__, init
        cls.__init__ = __init__
    return cls
