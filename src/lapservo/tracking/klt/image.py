"""Image and patch primitives of the KLT tracker: grey conversion, bilinear patch sampling,
patch statistics, normalised cross-correlation, the in-image share of a patch and the NCC
template search. Pixels; (u, v) = (column, row)."""

from __future__ import annotations

import math

import cv2
import numpy as np


def to_gray(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H, W) uint8 luminance."""
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


def sample_patches(img: np.ndarray, centres_px: np.ndarray, half: int) -> np.ndarray:
    """Bilinear (N, 2h+1, 2h+1) float32 patches of ``img`` centred at (N, 2) sub-pixel points."""
    c = np.asarray(centres_px, dtype=np.float32)
    n = c.shape[0]
    p = 2 * half + 1
    offs = np.arange(-half, half + 1, dtype=np.float32)
    m = np.empty((n, p, p, 2), np.float32)  # one two-channel (u, v) map
    m[..., 0] = c[:, 0, None, None] + offs[None, None, :]
    m[..., 1] = c[:, 1, None, None] + offs[None, :, None]
    out = cv2.remap(
        img, m.reshape(n * p, p, 2), None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    return out.reshape(n, p, p).astype(np.float32, copy=False)


def ncc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Zero-mean normalised cross-correlation of (N, p, p) patch stacks -> (N,) in [-1, 1]."""
    a = a.reshape(a.shape[0], -1)
    b = b.reshape(b.shape[0], -1)
    a = a - a.mean(axis=1, keepdims=True)
    b = b - b.mean(axis=1, keepdims=True)
    den = np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    num = (a * b).sum(axis=1)
    out = np.zeros(a.shape[0], dtype=np.float64)
    ok = den > 1e-6
    out[ok] = num[ok] / den[ok]
    return out


def patch_stats(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation (N,) of patches (N, p, p) (or (N, p*p))."""
    P = P.reshape(P.shape[0], -1)
    # float32 sums: with 8-bit data the std is right to ~1e-4 relative, plenty for a gain.
    m = P.sum(axis=1).astype(np.float64) / P.shape[1]
    q = np.einsum("ni,ni->n", P, P).astype(np.float64) / P.shape[1]
    return m, np.sqrt(np.maximum(q - m * m, 0.0))


def inside_fraction(uv_px: np.ndarray, half: int, w: int, h: int) -> np.ndarray:
    """(N,) share of the pixels of the (2 half + 1)^2 patches at ``uv_px`` inside a w x h image.

    Counts the patch's sample points ``uv + o`` (integer offsets ``o``) in [0, w-1] x [0, h-1];
    NaN positions count as outside.
    """
    uv = np.asarray(uv_px, float)

    def count(c: np.ndarray, size: int) -> np.ndarray:
        lo = np.maximum(np.ceil(-c), -half)
        hi = np.minimum(np.floor(size - 1 - c), half)
        return np.fmax(hi - lo + 1, 0)  # fmax: NaN -> 0

    return count(uv[:, 0], w) * count(uv[:, 1], h) / float((2 * half + 1) ** 2)


def search_templates(
    img: np.ndarray, T: np.ndarray, uv_px: np.ndarray, radius_px: int
) -> np.ndarray:
    """Best NCC position (integer pixels) of each template T (N, p, p) within ``radius_px``.

    Used to re-acquire lost vertices whose prediction may be off by more than the
    single-level LK basin. ``img`` float32; returns (N, 2) positions (the input where the
    search window leaves the image).
    """
    h, w = img.shape
    half = T.shape[1] // 2
    out = np.array(uv_px, dtype=float)
    for k in range(T.shape[0]):
        cu, cv = int(round(out[k, 0])), int(round(out[k, 1]))
        u0, v0 = cu - radius_px - half, cv - radius_px - half
        u1, v1 = cu + radius_px + half + 1, cv + radius_px + half + 1
        if u0 < 0 or v0 < 0 or u1 > w or v1 > h:
            continue
        res = cv2.matchTemplate(img[v0:v1, u0:u1], T[k], cv2.TM_CCOEFF_NORMED)
        _, _, _, (bu, bv) = cv2.minMaxLoc(res)
        out[k] = (u0 + bu + half, v0 + bv + half)
    return out


def roi_around(
    points: np.ndarray, margin_px: float, w: int, h: int, align: int = 1
) -> tuple[int, int, int, int]:
    """Smallest window ``(u0, v0, u1, v1)`` (pixels, ``img[v0:v1, u0:u1]``) of a w x h image
    holding every finite point of ``points`` (N, 2) with ``margin_px`` around it, clipped to
    the image; ``u0``, ``v0`` rounded down to multiples of ``align`` (so that an image
    pyramid of the window samples the same grid as the full image's). The whole image when
    no point is finite.

    OpenCV's LK builds its pyramids and image gradients over the whole image it is given;
    handing it this window instead makes that work grow with the area the points cover, not
    with the image size.
    """
    P = np.asarray(points, float).reshape(-1, 2)
    if P.shape[0] == 0:
        return 0, 0, w, h
    lo, hi = P.min(axis=0), P.max(axis=0)  # NaN or inf if any point is not finite
    if not (math.isfinite(lo.sum()) and math.isfinite(hi.sum())):
        P = P[np.isfinite(P).all(axis=1)]
        if P.size == 0:
            return 0, 0, w, h
        lo, hi = P.min(axis=0), P.max(axis=0)
    # Python scalars from here: numpy's per-call overhead dominates at this size.
    (lu, lv), (hu, hv) = lo.tolist(), hi.tolist()
    u0 = min(max(math.floor(lu - margin_px), 0), w) // align * align
    v0 = min(max(math.floor(lv - margin_px), 0), h) // align * align
    u1 = min(max(math.ceil(hu + margin_px) + 1, 0), w)
    v1 = min(max(math.ceil(hv + margin_px) + 1, 0), h)
    if u1 <= u0 or v1 <= v0:
        return 0, 0, w, h
    return u0, v0, u1, v1


def in_image(uv: np.ndarray, w: int, h: int, border_px: float = 0.0) -> np.ndarray:
    """(N,) bool: finite points of ``uv`` (N, 2) at least ``border_px`` inside a w x h image."""
    b = border_px
    return (
        np.isfinite(uv).all(axis=1)
        & (uv[:, 0] >= b)
        & (uv[:, 0] <= w - 1 - b)
        & (uv[:, 1] >= b)
        & (uv[:, 1] <= h - 1 - b)
    )
