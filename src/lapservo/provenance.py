"""Where a run came from: package versions and the git commit, for metrics.json and the
recording (so that a run can be reproduced from its own outputs)."""

from __future__ import annotations

import functools
import subprocess
from importlib import metadata
from pathlib import Path

#: Distributions whose versions every run records.
PACKAGES = ("lapservo", "mujoco", "mink", "opencv-python-headless", "rerun-sdk", "numpy", "dm-control")


@functools.lru_cache(maxsize=1)
def versions() -> dict[str, str | None]:
    """{distribution: version or None when not installed}."""
    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


@functools.lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The commit of the lapservo source checkout (with ``+dirty`` when it has local changes),
    or None for an installed wheel / no git."""
    here = Path(__file__).resolve().parent
    try:
        top = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "--show-toplevel"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()
        if not (Path(top) / "src" / "lapservo").is_dir():
            return None
        sha = subprocess.run(
            ["git", "-C", top, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", top, "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def provenance() -> dict:
    """{"versions": {...}, "git_commit": ...}."""
    return {"versions": versions(), "git_commit": git_commit()}
