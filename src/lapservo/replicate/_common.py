"""Shared helpers of the chapter replications: figures (matplotlib, Agg) and results.json."""

from __future__ import annotations

import ctypes
import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lapservo.geometry import so3_log  # noqa: E402

#: Figure resolution: small PNGs (~30-80 KB) that still read well in docs.
DPI = 80


def to_jsonable(obj):
    """Recursively convert numpy scalars/arrays (and Paths) to plain JSON types."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        f = float(obj)
        return f if np.isfinite(f) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: Path, data: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_jsonable(data), indent=2) + "\n")
    return path


def savefig(fig, path: Path) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return str(path)


def pose_offset(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(translation [m], rotation [deg]) between two (4, 4) poses."""
    dT = np.linalg.inv(T_a) @ T_b
    return float(np.linalg.norm(dT[:3, 3])), float(np.degrees(np.linalg.norm(so3_log(dT[:3, :3]))))


def plot_twists(twists: np.ndarray, path: Path, title: str, xlabel: str = "iteration") -> str:
    """Two panels: translation (vx, vy, vz) [m/s] and rotation (wx, wy, wz) [rad/s]."""
    twists = np.asarray(twists).reshape(-1, 6)
    fig, axs = plt.subplots(1, 2, figsize=(8, 3))
    k = np.arange(twists.shape[0])
    for i, n in enumerate(("vx", "vy", "vz")):
        axs[0].plot(k, twists[:, i], label=n)
    for i, n in enumerate(("wx", "wy", "wz")):
        axs[1].plot(k, twists[:, 3 + i], label=n)
    axs[0].set_ylabel("m/s")
    axs[1].set_ylabel("rad/s")
    for ax in axs:
        ax.set_xlabel(xlabel)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return savefig(fig, path)


def plot_curves(
    curves: dict[str, np.ndarray],
    path: Path,
    title: str,
    ylabel: str,
    xlabel: str = "iteration",
    logy: bool = False,
) -> str:
    fig, ax = plt.subplots(figsize=(5.5, 3.2))
    for name, y in curves.items():
        y = np.asarray(y, dtype=float)
        ax.plot(np.arange(y.size), y, label=name)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return savefig(fig, path)


def draw_segments(ax, uv: np.ndarray, edges: np.ndarray, color: str, label: str, lw: float = 1.2):
    """Draw image segments (pixels) ``uv[edges]`` with one legend entry."""
    for n, (a, b) in enumerate(np.asarray(edges)):
        ax.plot(
            [uv[a, 0], uv[b, 0]],
            [uv[a, 1], uv[b, 1]],
            color=color,
            lw=lw,
            label=label if n == 0 else None,
        )


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """(E, 2) unique undirected edges of a triangle mesh."""
    f = np.asarray(faces)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    return np.unique(e, axis=0)


def image_axes(ax, title: str) -> None:
    """Image-plane axes in pixels (origin at the principal point), y down."""
    ax.set_aspect("equal")
    ax.invert_yaxis()
    ax.set_xlabel("u - cx [px]")
    ax.set_ylabel("v - cy [px]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def plot_camera_paths(
    paths: dict[str, np.ndarray],
    path: Path,
    title: str,
    points: np.ndarray | None = None,
) -> str:
    """3-D camera centres (K, 3) per path name, with optional object points (N, 3)."""
    fig = plt.figure(figsize=(5, 4))
    ax = fig.add_subplot(111, projection="3d")
    if points is not None:
        P = np.asarray(points)
        step = max(1, P.shape[0] // 1500)
        ax.scatter(P[::step, 0], P[::step, 1], P[::step, 2], s=1, c="0.6")
    for name, P in paths.items():
        P = np.asarray(P).reshape(-1, 3)
        ax.plot(P[:, 0], P[:, 1], P[:, 2], marker=".", ms=3, label=name)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return savefig(fig, path)


class single_thread_blas:
    """Context manager: run numpy's OpenBLAS on one thread, restore the previous count after.

    Why: the replication solves many small tall-skinny least-squares problems (6 unknowns,
    thousands of rows); on this 2-core machine OpenBLAS's threading makes them ~6x slower
    (2 ms -> 12 ms per 12k-vertex solve). Uses OpenBLAS's own ``*_set_num_threads`` entry
    point found among the loaded libraries (what threadpoolctl does); a no-op when none is found.
    """

    def __init__(self) -> None:
        self._lib = None
        self._prev = None
        try:
            maps = Path("/proc/self/maps").read_text()
            for path in sorted(set(re.findall(r"(/\S*openblas\S*\.so\S*)", maps))):
                lib = ctypes.CDLL(path)
                for get, set_ in (
                    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
                    ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
                    ("openblas_get_num_threads", "openblas_set_num_threads"),
                ):
                    if hasattr(lib, get) and hasattr(lib, set_):
                        self._lib = (getattr(lib, get), getattr(lib, set_))
                        break
                if self._lib:
                    break
        except (OSError, ValueError):  # no /proc (not Linux) or library not loadable
            self._lib = None

    def __enter__(self):
        if self._lib:
            self._prev = int(self._lib[0]())
            self._lib[1](1)
        return self

    def __exit__(self, *exc) -> None:
        if self._lib and self._prev:
            self._lib[1](self._prev)
