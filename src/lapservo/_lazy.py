"""Lazy package faces (PEP 562): a package's public names load their module on first use.

A package ``__init__`` lists where each public name lives and gets its module-level
``__getattr__``, ``__dir__`` and ``__all__`` from :func:`attach`::

    __getattr__, __dir__, __all__ = attach(__name__, {
        "lapservo.tracking.klt": ["KLTConfig", "KLTTracker"],   # OpenCV: loaded on first use
    })

so that ``import lapservo.tracking.config`` (the configuration tree) does not load OpenCV,
and ``from lapservo.tracking import KLTTracker`` still works. Standard library only.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any


def attach(
    package: str, exports: Mapping[str, Iterable[str]]
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """Return ``(__getattr__, __dir__, __all__)`` for ``package``.

    ``exports`` maps a module's dotted name to the names the package re-exports from it. A name
    is imported from its module on first access and cached on the package, so later accesses
    are plain attribute lookups. Unknown names raise ``AttributeError`` as a module does.
    """
    where: dict[str, str] = {}
    for module, names in exports.items():
        for name in names:
            if name in where:
                raise ValueError(f"{package}: {name!r} is exported from both "
                                 f"{where[name]} and {module}")
            where[name] = module

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__, sorted(where)
