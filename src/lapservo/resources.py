"""Packaged data: the MJCF models and assets (``models/``) and the scene files (``scenes/*.toml``).

Both folders stay at the top level of the checkout and ship inside the package as the data-only
subpackages ``lapservo.models`` and ``lapservo.scenes`` (``package-dir`` in pyproject.toml), so
an editable install and an installed wheel find them the same way, from any working directory,
through :mod:`importlib.resources`.

- :func:`model_path` ``("arm", "laparoscope.xml")``: a model file;
- :func:`scene_path` ``("combined")`` or ``("my_scene.toml")``: a scene file, packaged or not;
- :func:`packaged_scenes`: the names of the packaged scenes.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

_MODELS_PACKAGE = "lapservo.models"
_SCENES_PACKAGE = "lapservo.scenes"


def _package_dir(package: str) -> Path:
    root = resources.files(package)
    if not isinstance(root, Path):
        # MuJoCo and dm_control read the model files by name: they must be real files.
        raise RuntimeError(
            f"{package} is not a folder on disk ({root!r}); install lapservo unpacked "
            "(pip install), not from a zip archive"
        )
    return root


def model_path(*parts: str) -> Path:
    """Path of a packaged model file, e.g. ``model_path("arm", "laparoscope.xml")``.

    With no parts: the models folder itself (MJCF ``file=`` attributes are relative to it).
    Raises FileNotFoundError when the file is not in the package.
    """
    p = _package_dir(_MODELS_PACKAGE).joinpath(*parts)
    if not p.exists():
        raise FileNotFoundError(f"no packaged model file {'/'.join(parts)!r} (looked for {p})")
    return p


def packaged_scenes() -> list[str]:
    """Names (file stems) of the packaged scene files, sorted, e.g. ``["breathing", ...]``."""
    return sorted(p.stem for p in _package_dir(_SCENES_PACKAGE).glob("*.toml"))


def scene_path(name_or_path: str | os.PathLike[str]) -> Path:
    """A scene file: an existing file path as given, else a packaged scene by name.

    ``scene_path("combined")`` and ``scene_path("combined.toml")`` give the packaged
    ``combined.toml``; ``scene_path("runs/my.toml")`` gives that file if it exists. Only a bare
    name (no folder part) falls back to the packaged scenes: a missing file path is an error,
    not silently replaced. Raises FileNotFoundError naming the packaged scenes.
    """
    p = Path(name_or_path)
    if p.is_file():
        return p
    available = packaged_scenes()
    s = os.fspath(name_or_path)
    bare = p.name == s and s not in ("", ".", "..")
    if bare:
        stem = p.stem if p.suffix == ".toml" else p.name
        if stem in available:
            return _package_dir(_SCENES_PACKAGE) / f"{stem}.toml"
        what = f"no scene file {s!r} and no packaged scene {stem!r}"
    else:
        what = f"no scene file {s!r}"
    raise FileNotFoundError(f"{what}; packaged scenes: {', '.join(available)}")
