"""Plug-ins by name or import path: one registry type for controllers and trackers.

A plug-in is given as a registered name (``"thesis"``), an import path ``"pkg.module:Attr"``
(the attribute is a class or a factory), a class, or a ready object. Classes are built with
``Cls.from_config(section, **context)`` when they define it, else ``Cls()``. Pure Python.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable
from typing import Any

from lapservo.errors import LapservoError, PluginError


def is_import_path(spec: str) -> bool:
    """True for ``"pkg.module:Attr"`` (module and attribute both non-empty)."""
    mod, sep, attr = spec.partition(":")
    return bool(sep and mod and attr)


def load_object(spec: str, what: str = "plug-in") -> Any:
    """The attribute named by ``"pkg.module:Attr.sub"``; PluginError naming what failed."""
    if not is_import_path(spec):
        raise PluginError(f"{what} {spec!r}: expected 'package.module:ClassName'")
    mod_name, _, attr = spec.partition(":")
    # Like ``python -m`` (and uvicorn, gunicorn): modules in the working directory are found.
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        obj: Any = importlib.import_module(mod_name)
    except ImportError as e:
        raise PluginError(
            f"{what} {spec!r}: cannot import module {mod_name!r} ({e}); is it on sys.path "
            "(installed, or run from its directory)?"
        ) from e
    except Exception as e:  # noqa: BLE001 - the plug-in module's own code failed on import
        raise PluginError(
            f"{what} {spec!r}: importing module {mod_name!r} raised {type(e).__name__}: {e}"
        ) from e
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise PluginError(f"{what} {spec!r}: module {mod_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


class Registry:
    """Named factories of one kind of plug-in (``CONTROLLERS``, ``TRACKERS``)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._items: dict[str, Callable[..., Any]] = {}

    def register(self, name: str) -> Callable:
        """Class decorator: ``@CONTROLLERS.register("thesis")``; the class gets ``name`` and is
        built with ``Cls.from_config(section, **context)`` (or ``Cls()``)."""

        def deco(cls):
            if getattr(cls, "name", None) in (None, ""):
                cls.name = name
            self.add(name, lambda section, **ctx: _construct(cls, section, ctx))
            return cls

        return deco

    def add(self, name: str, factory: Callable[..., Any]) -> None:
        """Register ``factory(section, **context) -> plug-in`` under ``name``."""
        if name in self._items:
            raise ValueError(f"{self.kind} {name!r} is already registered")
        self._items[name] = factory

    def names(self) -> tuple[str, ...]:
        return tuple(self._items)

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __getitem__(self, name: str) -> Callable[..., Any]:
        return self._items[name]

    def is_valid_spec(self, spec: str) -> bool:
        return spec in self._items or is_import_path(spec)

    def describe(self) -> str:
        return f"one of {', '.join(self._items)} or an import path 'package.module:ClassName'"

    def build(self, spec: Any, section: Any, **context: Any) -> Any:
        """An instance from a name, an import path, a class/factory, or an object (as is)."""
        if isinstance(spec, str) and spec in self._items:
            return build_plugin(self._items[spec], section, context, f"{self.kind} {spec!r}",
                                registered=True)
        if isinstance(spec, str):
            if is_import_path(spec):
                factory = load_object(spec, self.kind)
            else:
                raise PluginError(f"unknown {self.kind} {spec!r}; use {self.describe()}")
        elif isinstance(spec, type) or (callable(spec) and not _looks_built(spec)):
            factory = spec
        else:
            return spec
        return build_plugin(factory, section, context, f"{self.kind} {_name_of(spec)}")


def _construct(factory: Any, section: Any, context: dict) -> Any:
    if hasattr(factory, "from_config"):
        return factory.from_config(section, **context)
    return factory()


def build_plugin(factory: Any, section: Any, context: dict, what: str,
                 registered: bool = False) -> Any:
    """``factory`` built (:func:`_construct`); whatever its constructor raises, other than
    lapservo's own errors, is a :class:`PluginError` naming ``what`` and the class: bad input."""
    try:
        if registered:
            return factory(section, **context)
        return _construct(factory, section, context)
    except LapservoError:
        raise
    except TypeError as e:
        if registered:
            raise PluginError(f"{what}: its constructor raised TypeError: {e}") from e
        raise PluginError(
            f"{what}: cannot build it ({e}); a plug-in class needs a no-argument constructor "
            "or a classmethod from_config(section, **context)"
        ) from e
    except Exception as e:  # noqa: BLE001 - a plug-in's own code: its error is named as its
        raise PluginError(f"{what}: its constructor raised {type(e).__name__}: {e}") from e


def check_kind(obj: Any, kind: str, methods: tuple[str, ...], spec: Any) -> Any:
    """``obj`` (an object or a class) if it has every method of its protocol, else a
    :class:`PluginError` that names its class and what it lacks (e.g. a tracker given as a
    controller)."""
    missing = [m for m in methods if not callable(getattr(obj, m, None))]
    if missing:
        cls = obj if isinstance(obj, type) else type(obj)
        raise PluginError(
            f"{kind} {_name_of(spec)}: {cls.__module__}:{cls.__qualname__} is not a {kind}: it "
            f"has no {', '.join(m + '()' for m in missing)} (a {kind} has "
            f"{', '.join(m + '()' for m in methods)})"
        )
    return obj


def _looks_built(obj: Any) -> bool:
    """A ready plug-in object (it has the protocol's per-frame method)."""
    return any(hasattr(obj, m) for m in ("compute", "update")) and not isinstance(obj, type)


def _name_of(spec: Any) -> str:
    """``'name'`` or ``'pkg.module:Class'`` of a spec, a class or a factory (``module:Class``)."""
    if isinstance(spec, str):
        return repr(spec)
    qual = getattr(spec, "__qualname__", None)
    if qual is None:
        qual = type(spec).__qualname__
    return f"{getattr(spec, '__module__', None) or type(spec).__module__}:{qual}"


def plugin_name(obj: Any) -> str:
    """The name a plug-in object reports: its ``name`` attribute, else ``module:Class``."""
    name = getattr(obj, "name", None)
    if isinstance(name, str) and name:
        return name
    cls = type(obj)
    return f"{cls.__module__}:{cls.__qualname__}"
