"""Writing the configuration tree as TOML (``lapservo config``, every run's ``config.toml``).

:func:`to_toml` writes a resolved tree that :func:`lapservo.config.load_config` reads back to the
same tree, each key commented with its doc and what is allowed; :func:`config_to_dict` gives the
plain data. Both are re-exported by :mod:`lapservo.config`. Standard library and
:mod:`lapservo.schema` only.
"""

from __future__ import annotations

import dataclasses
import json
import re
from typing import Any

from lapservo.schema import walk_params


def config_to_dict(cfg: Any) -> dict:
    """The tree as plain TOML-able data (tuples -> lists; None values and ``base_dir`` left out)."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {
                f.name: conv(getattr(v, f.name))
                for f in dataclasses.fields(v)
                if f.init and f.name != "base_dir" and getattr(v, f.name) is not None
            }
        if isinstance(v, (list, tuple)):
            return [conv(x) for x in v]
        if isinstance(v, dict):
            return {str(k): conv(x) for k, x in v.items()}
        return v

    return conv(cfg)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {v!r} as TOML")


def _toml_key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else _toml_value(k)


def _write_table(lines: list[str], name: str, table: dict, docs: dict[str, str]) -> None:
    scalars = {k: v for k, v in table.items() if not isinstance(v, dict) or k in _INLINE}
    subs = {k: v for k, v in table.items() if k not in scalars}
    lines.append(f"[{name}]")
    for k, v in scalars.items():
        doc = docs.get(f"{name}.{k}", "")
        line = f"{_toml_key(k)} = {_toml_value(v)}"
        lines.append(f"{line:<40} # {doc}" if doc else line)
    lines.append("")
    for k, v in subs.items():
        _write_table(lines, f"{name}.{k}", v, docs)


#: Dict-valued parameters written inline (they are values, not sub-sections).
_INLINE = frozenset({"joint_range_override"})


def _doc_line(md) -> str:
    """The comment of a key in :func:`to_toml`: its doc and what is allowed."""
    parts = [md.get("doc", "")] if md.get("doc") else []
    if md.get("range") is not None:
        parts.append(f"[{md['range'][0]}, {md['range'][1]}]")
    if md.get("choices") is not None:
        parts.append(" | ".join(map(str, md["choices"])))
    return "; ".join(parts)


def to_toml(cfg: Any) -> str:
    """The resolved tree (a :class:`lapservo.config.SceneConfig`) as a TOML document that
    :func:`lapservo.config.load_config` reads back to ``cfg``: the name first, then every
    section in field order, each key commented with its doc and what is allowed."""
    data = config_to_dict(cfg)
    docs = {k: _doc_line(f.metadata) for k, f, _ in walk_params(type(cfg))}
    sections = [f.name for f in dataclasses.fields(cfg) if f.name not in ("name", "base_dir")]
    lines = [f"name = {_toml_value(data.pop('name'))}", ""]
    for sec in sections:
        v = data.get(sec)
        if isinstance(v, list):
            for item in v:
                lines.append(f"[[{sec}]]")
                lines += [f"{_toml_key(k)} = {_toml_value(x)}" for k, x in item.items()]
                lines.append("")
        elif v is not None:
            _write_table(lines, sec, v, docs)
    return "\n".join(lines).rstrip() + "\n"
