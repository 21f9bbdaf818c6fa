"""Affine re-fit of the KLT reference patches: a patch's full 2x2 shape found in the image.

:func:`refine_affine` runs Gauss-Newton on the six affine parameters of each template's warp
(translation and shape) with a gain/offset model; :func:`sample_affine` samples patches at
given affine maps (OpenCV's bilinear remap). Units: pixels. :mod:`lapservo.tracking.klt.lk`
re-exports these names.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from lapservo.tracking.klt.templates import Templates


# --- affine re-fit -------------------------------------------------------------------------
def sample_affine(img: np.ndarray, c: np.ndarray, M: np.ndarray, half: int) -> np.ndarray:
    """Bilinear (n, p, p) float32 patches of ``img`` sampled at ``c + M o`` for the integer
    offsets ``o`` in [-half, half]^2 (``o_u`` along columns): ``c`` (n, 2), ``M`` (n, 2, 2)."""
    W = np.concatenate([np.asarray(M, float), np.asarray(c, float)[:, :, None]], axis=2)
    return _sample_warp(img, W, _offsets(half)).reshape(-1, 2 * half + 1, 2 * half + 1)

@functools.lru_cache(maxsize=8)
def _offsets(half: int) -> np.ndarray:
    """(p*p, 3) homogeneous integer offsets [o_u, o_v, 1] of a patch, row-major (cached,
    read-only)."""
    o = np.arange(-half, half + 1, dtype=np.float64)
    G = np.stack([np.tile(o, o.size), np.repeat(o, o.size), np.ones(o.size**2)], axis=1)
    G.setflags(write=False)
    return G

def _sample_warp(img: np.ndarray, W: np.ndarray, G: np.ndarray) -> np.ndarray:
    """(n, p*p) float32 samples of ``img`` at the affine warps ``W`` (n, 2, 3) of the
    homogeneous offsets ``G`` (p*p, 3)."""
    n, q = W.shape[0], G.shape[0]
    p = int(round(q**0.5))
    m = (G @ W.transpose(0, 2, 1)).astype(np.float32).reshape(n * p, p, 2)  # (u, v) maps
    out = cv2.remap(img, m, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(n, q)

def refine_affine(
    img: np.ndarray,
    tpl: Templates,
    idx: np.ndarray,
    uv: np.ndarray,
    iters: int,
    step_eps_px: float,
    give_up: tuple[tuple[int, float], ...] = (),
    max_shape: float = np.inf,
) -> tuple[np.ndarray, ...]:
    """Affine Lucas-Kanade of templates ``idx`` (n,) in ``img`` (float32), from ``uv`` (n, 2):
    position *and* shape of each patch, for templates whose affine map (from the neighbours)
    is off, e.g. in a strongly deformed region whose neighbours are lost.

    Inverse-compositional over the 6 affine parameters, with brightness gain and offset
    projected out (the steepest-descent images are made orthogonal to the constant and to
    the template, so the step needs neither), i.e. the current patch ``I(c + M o)`` is fitted
    to ``g T(o) + b``. Stops per vertex once no pixel of the patch moves by more than
    ``step_eps_px``; for each ``(k, ncc_floor)`` of ``give_up``, a vertex whose NCC is still
    below ``ncc_floor`` after ``k`` steps is abandoned (step inf): the fits that end well have
    mostly got there by then, and the others would take every iteration; from the second
    step on, one whose shape correction ``M`` differs from the identity by more than
    ``max_shape`` in an entry is abandoned too. Returns the
    positions ``c`` (n, 2), the shape corrections ``M`` (n, 2, 2) (the template's map
    reference -> current becomes ``M @ A``), the last step (largest pixel motion, n), the NCC
    of template and patch at the last sampled warp, and that patch's mean and std (n,).
    """
    half = tpl.T.shape[1] // 2
    n = idx.size
    G = _offsets(half)  # (P, 3)
    P = G.shape[0]
    T = tpl.T[idx].reshape(n, P).astype(np.float64)
    Tz = T - T.mean(axis=1, keepdims=True)
    t_norm = np.sqrt(np.einsum("ni,ni->n", Tz, Tz)) + 1e-9
    Tn = Tz / t_norm[:, None]
    gx, gy = (g.reshape(n, P).astype(np.float64) for g in tpl.gradients(idx))
    ou, ov = G[:, 0], G[:, 1]
    SD = np.stack([gx * ou, gx * ov, gy * ou, gy * ov, gx, gy], axis=1)  # (n, 6, P)
    SD -= SD.mean(axis=2, keepdims=True)
    SD -= (SD @ Tn[:, :, None]) * Tn[:, None, :]
    # Steps: dp = H^-1 SD (I |Tz| / |Iz|); SD is orthogonal to the constant, so I need not be
    # centred for the product, and the gain is one factor per vertex.
    K = np.linalg.inv(SD @ SD.transpose(0, 2, 1) + 1e-9 * np.eye(6)) @ SD  # (n, 6, P)
    K = np.concatenate([K, Tn[:, None, :]], axis=1)  # and the NCC's product: one per step
    W = np.repeat(np.eye(2, 3)[None], n, axis=0)
    W[:, :, 2] = uv
    corners = G[[0, 2 * half, G.shape[0] - 1 - 2 * half, G.shape[0] - 1]].T  # (3, 4)
    step = np.full(n, np.inf)
    score = np.full(n, -1.0)
    mean = np.full(n, np.nan)
    std = np.full(n, np.nan)
    act = np.arange(n)
    floors = dict(give_up)
    for it in range(iters):
        if it in floors:
            hopeless = score[act] < floors[it]
            step[act[hopeless]] = np.inf
            act = act[~hopeless]
        if act.size == 0:
            break
        Wa = W[act]
        I = _sample_warp(img, Wa, G).astype(np.float64)
        s1 = I.sum(axis=1)
        i_norm = np.sqrt(np.maximum(np.einsum("ni,ni->n", I, I) - s1 * s1 / P, 0.0)) + 1e-9
        KI = np.einsum("nki,ni->nk", K[act], I)  # (a, 7); Tn and SD are zero-mean
        score[act] = KI[:, 6] / i_norm
        mean[act], std[act] = s1 / P, i_norm / np.sqrt(P)
        dp = KI[:, :6] * (t_norm[act] / i_norm)[:, None]
        # W <- W o Wd^-1, Wd(o) = (I + D) o + t: with E = (I + D)^-1, W = [M E | c - M E t].
        a, b, c, d = 1.0 + dp[:, 0], dp[:, 1], dp[:, 2], 1.0 + dp[:, 3]
        det = a * d - b * c
        ok = np.abs(det) > 1e-6  # a degenerate step stops the vertex
        det = np.where(ok, det, 1.0)
        E = np.empty((act.size, 2, 2))
        E[:, 0, 0], E[:, 0, 1], E[:, 1, 0], E[:, 1, 1] = d, -b, -c, a
        E /= det[:, None, None]
        ME = Wa[:, :, :2] @ E
        W_new = np.concatenate([ME, Wa[:, :, 2:] - ME @ dp[:, 4:, None]], axis=2)
        moved = (W_new - Wa) @ corners  # (a, 2, 4): how far each patch corner moved
        st = np.sqrt((moved * moved).sum(axis=1)).max(axis=1)
        ok &= np.isfinite(st)
        if it >= 1:
            ok &= np.abs(W_new[:, :, :2] - np.eye(2)).max(axis=(1, 2)) <= max_shape
        W[act[ok]] = W_new[ok]
        step[act] = np.where(ok, st, np.inf)
        act = act[ok & ~(st < step_eps_px)]
    return W[:, :, 2].copy(), W[:, :, :2].copy(), step, score, mean, std
