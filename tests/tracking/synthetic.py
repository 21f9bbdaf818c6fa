"""Synthetic image sequences with known motion, for tracker tests that need no scene.

A procedural multi-scale texture is warped with ``cv2.remap`` by an analytic backward map
``src = g(dst)``; the ground-truth position of a source point ``p`` is the ``x`` with
``g(x) = p``, found by fixed-point iteration. Deterministic given a seed.
"""

from __future__ import annotations

from collections.abc import Callable
from types import SimpleNamespace

import cv2
import numpy as np


def texture(width: int = 320, height: int = 240, seed: int = 0) -> np.ndarray:
    """(H, W, 3) uint8 liver-coloured texture with blotches, streaks and speckle."""
    rng = np.random.default_rng(seed)
    big = (width * 2, height * 2)
    acc = np.zeros((big[1], big[0]), np.float32)
    for sigma, amp in ((12.0, 1.0), (4.0, 0.6), (1.5, 0.4)):
        n = rng.standard_normal((big[1], big[0])).astype(np.float32)
        k = int(6 * sigma) | 1
        n = cv2.GaussianBlur(n, (k, k), sigma)
        acc += amp * n / max(float(n.std()), 1e-9)
    acc = cv2.resize(acc, (width, height), interpolation=cv2.INTER_AREA)
    acc = (acc - acc.mean()) / acc.std()
    base = np.array([120.0, 45.0, 35.0])
    rgb = base[None, None, :] * (1.0 + 0.35 * acc[..., None]) + 10.0 * acc[..., None]
    return np.clip(rgb, 0, 255).astype(np.uint8)


BackwardMap = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def warp(img: np.ndarray, g: BackwardMap) -> np.ndarray:
    """Image whose pixel x shows ``img`` at ``g(x)`` (bilinear)."""
    h, w = img.shape[:2]
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    mx, my = g(xs, ys)
    return cv2.remap(
        img,
        mx.astype(np.float32),
        my.astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REFLECT,
    )


def forward(g: BackwardMap, p: np.ndarray, iters: int = 50) -> np.ndarray:
    """(N, 2) source points -> their (N, 2) positions in the warped image (solves g(x) = p)."""
    x = np.array(p, dtype=float)
    for _ in range(iters):
        gx, gy = g(x[:, 0], x[:, 1])
        x = x - np.column_stack([gx - p[:, 0], gy - p[:, 1]])
    return x


def breathing_map(t_s: float, amp_px: float = 6.0, freq_hz: float = 0.2) -> BackwardMap:
    """A smooth non-rigid motion: a vertical bulk shift plus a spatially varying bulge."""
    phase = np.sin(2 * np.pi * freq_hz * t_s)

    def g(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        bump = np.exp(-(((x - 160.0) / 90.0) ** 2 + ((y - 120.0) / 70.0) ** 2))
        dx = 0.4 * amp_px * phase * bump
        dy = amp_px * phase * (0.6 + 0.4 * bump)
        return x - dx, y - dy

    return g


def frame(rgb: np.ndarray, index: int = 0) -> SimpleNamespace:
    """Minimal Frame stand-in for the image tracker (rgb + index)."""
    return SimpleNamespace(rgb=rgb, index=index, t_s=index / 30.0)


def grid_points(width: int = 320, height: int = 240, step: int = 16, margin: int = 20):
    """(N, 2) grid of points and a (F, 3) triangulation of it (ids = row-major grid order)."""
    us = np.arange(margin, width - margin + 1, step, dtype=float)
    vs = np.arange(margin, height - margin + 1, step, dtype=float)
    U, V = np.meshgrid(us, vs)
    pts = np.column_stack([U.ravel(), V.ravel()])
    nu, nv = us.size, vs.size
    idx = np.arange(nu * nv).reshape(nv, nu)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, 1:].ravel(),
        idx[1:, :-1].ravel(),
    )
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return pts, faces


def paint_bar(
    img: np.ndarray, x0_px: float, width_px: float = 30.0, angle_deg: float = 15.0
) -> tuple[np.ndarray, Callable[[np.ndarray], np.ndarray]]:
    """Paint an instrument-like grey shaft (shaded cylinder, specular line) across ``img``.

    Returns the image and a function ``covered(uv (N, 2), inset_px=0) -> (N,) bool``.
    """
    h, w = img.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    a = np.radians(angle_deg)

    # Signed distance across the shaft axis (the axis passes through (x0, h/2)).
    def across(u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return (u - x0_px) * np.cos(a) + (v - h / 2.0) * np.sin(a)

    d = across(xs, ys)
    inside = np.abs(d) <= width_px / 2.0
    shade = np.sqrt(np.clip(1.0 - (2.0 * d / width_px) ** 2, 0.0, 1.0))
    grey = 70.0 + 110.0 * shade + 60.0 * np.exp(-(((d - 0.2 * width_px) / 2.0) ** 2))
    out = img.copy()
    out[inside] = np.clip(grey[inside, None] * np.array([0.95, 0.97, 1.0]), 0, 255).astype(np.uint8)

    def covered(uv: np.ndarray, inset_px: float = 0.0) -> np.ndarray:
        """True for points at least ``inset_px`` inside the shaft."""
        return np.abs(across(uv[:, 0], uv[:, 1])) <= width_px / 2.0 - inset_px

    return out, covered
