"""Lucas-Kanade (translation) solvers of the KLT tracker's reference refinement.

- :func:`refine_translation`: the refinement of a template bank in the current image; patches
  inside the image iterate in OpenCV (:func:`lk_from_templates`) and are polished by numpy
  inverse-compositional steps with a gain/offset model; patches crossing the image border use
  their pixels inside only (numpy).
- :func:`lk_from_templates`: OpenCV's pyramidal LK run on an atlas of the templates.
- Gauss-Newton helpers shared by both numpy paths and the template bank: :func:`inverse_det`,
  :func:`gn_step` (with the inverse-compositional steps in :mod:`.lk_numpy`), and the affine
  re-fit :func:`refine_affine` (:mod:`.lk_affine`): re-exported here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from lapservo.tracking.klt.image import inside_fraction, patch_stats, roi_around, sample_patches

# The numpy steps and the affine re-fit live in their own modules; re-exported here.
from lapservo.tracking.klt.lk_affine import refine_affine, sample_affine  # noqa: F401 - re-exported
from lapservo.tracking.klt.lk_numpy import _ic_lk_full, _ic_lk_masked, gn_step, inverse_det  # noqa: F401 - re-exported

if TYPE_CHECKING:
    from lapservo.tracking.klt.templates import Templates


# --- OpenCV LK on a template atlas ---------------------------------------------------------
def lk_from_templates(
    img: np.ndarray,
    img_f32: np.ndarray,
    tpl: Templates,
    uv_init: np.ndarray,
    iters: int,
    eps_px: float,
    idx: np.ndarray | None = None,
    cur_stats: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Translation LK of per-vertex templates in ``img``, run by OpenCV.

    OpenCV's pyramidal LK tracks a window of a *previous image* into the next one. Here the
    previous image is an atlas: the templates with their one-pixel ring (``tpl.big``) tiled
    side by side, each vertex's window centred on its tile. Before tiling, each template's
    gain and offset are matched to the current image patch at ``uv_init`` (OpenCV's LK has no
    brightness model). Args: ``img`` (H, W) uint8 and the same as float32, ``uv_init`` (N, 2)
    pixels, ``idx`` (N,) which templates (default all). ``cur_stats``: mean and std (N,) of
    the current patches where already known (e.g. from the last frame; NaN where not), so
    only the others are sampled. Returns the positions (N, 2) and OpenCV's status (N,) bool.
    """
    big, mt, st = (
        (tpl.big, tpl.mean, tpl.std) if idx is None else (tpl.big[idx], tpl.mean[idx], tpl.std[idx])
    )
    tiles = _gain_matched(big, mt, st, img_f32, uv_init, cur_stats)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, iters, eps_px)
    out, status = _atlas_lk(img, tiles, np.asarray(uv_init, np.float32), criteria)
    out = out.reshape(-1, 2).astype(float)
    ok = (status.ravel() == 1) & np.isfinite(out).all(axis=1)
    out[~ok] = np.asarray(uv_init, float)[~ok]
    return out, ok


def _gain_matched(
    big: np.ndarray,
    mt: np.ndarray,
    st: np.ndarray,
    img_f32: np.ndarray,
    uv_init: np.ndarray,
    cur_stats: tuple[np.ndarray, np.ndarray] | None,
) -> np.ndarray:
    """Ringed templates ``big`` (n, q, q) (mean ``mt``, std ``st``) with gain and offset matched
    to the current image patches at ``uv_init`` (statistics sampled where ``cur_stats`` has
    none)."""
    n, q, _ = big.shape
    half = (q - 2) // 2
    if cur_stats is None:
        mc, sc = np.full(n, np.nan), np.full(n, np.nan)
    else:
        mc, sc = (np.array(x, dtype=float) for x in cur_stats)
    todo = np.flatnonzero(~(np.isfinite(mc) & np.isfinite(sc)))
    if todo.size:
        mc[todo], sc[todo] = patch_stats(sample_patches(img_f32, uv_init[todo], half))
    gain = np.where(st > 1e-3, sc / np.maximum(st, 1e-3), 1.0).astype(np.float32)
    shift = (mc - gain * mt).astype(np.float32)
    return big * gain[:, None, None] + shift[:, None, None]


def _atlas_lk(
    img: np.ndarray, tiles: np.ndarray, init: np.ndarray, criteria: tuple
) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV LK (one level) of ringed tiles (n, q, q) into ``img`` (H, W) uint8 from ``init``
    (n, 2) float32. OpenCV wants both images the same size: the tiles go into image-sized
    atlases, in batches. Returns positions (n, 2) float32 and status (n,) uint8."""
    n, q, _ = tiles.shape
    p = q - 2
    half = p // 2
    # The atlas need only be as large as the window of the image the points can reach (the
    # LK window around each start, plus its one-level basin): OpenCV's gradient pass over the
    # atlas then grows with the area the vertices cover, not with the image size.
    u0, v0, u1, v1 = roi_around(init, p + 2, img.shape[1], img.shape[0])
    if (v1 - v0) < q or (u1 - u0) < q:  # too small to hold one tile: the whole image
        u0, v0, u1, v1 = 0, 0, img.shape[1], img.shape[0]
    o = np.array([u0, v0], np.float32)
    img = img[v0:v1, u0:u1]
    init = init - o
    h, w = img.shape
    rows, cols = h // q, w // q
    cap = rows * cols
    if cap == 0:
        raise ValueError(f"image {w}x{h} smaller than one {q}x{q} template tile")
    out = np.empty((n, 2), np.float32)
    status = np.zeros(n, np.uint8)
    for s0 in range(0, n, cap):
        m = min(cap, n - s0)
        r_used = -(-m // cols)  # tile rows in use
        grid = np.zeros((r_used * cols, q, q), np.uint8)
        grid[:m] = np.clip(np.rint(tiles[s0 : s0 + m]), 0, 255)
        atlas = np.zeros((h, w), np.uint8)
        atlas[: r_used * q, : cols * q] = (
            grid.reshape(r_used, cols, q, q).transpose(0, 2, 1, 3).reshape(r_used * q, cols * q)
        )
        k = np.arange(m)
        centres = np.stack([(k % cols) * q + 1 + half, (k // cols) * q + 1 + half], axis=1)
        nxt, st_b, _ = cv2.calcOpticalFlowPyrLK(
            atlas,
            img,
            centres.astype(np.float32).reshape(-1, 1, 2),
            init[s0 : s0 + m].reshape(-1, 1, 2).copy(),
            winSize=(p, p),
            maxLevel=0,
            criteria=criteria,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
        out[s0 : s0 + m] = nxt.reshape(-1, 2)
        status[s0 : s0 + m] = st_b.ravel()
    return out + o, status


# --- the refinement ------------------------------------------------------------------------
def refine_translation(
    img: np.ndarray,
    tpl: Templates,
    uv_init: np.ndarray,
    iters: int = 4,
    step_eps_px: float = 0.02,
    min_inside: float = 0.5,
    img_u8: np.ndarray | None = None,
    cur_stats: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, ...]:
    """Lucas-Kanade (translation) of templates ``tpl`` (N of them) in ``img`` (float32).

    Brightness gain and offset between template and image are removed per patch (zero mean,
    matched standard deviation), so smooth lighting changes do not bias the estimate. Patches
    that cross the image border use only their pixels inside the image (at least
    ``min_inside`` of them, else the vertex fails: step = inf, NCC = -1).

    With ``img_u8`` (the image as uint8), the iterations of the patches inside the image run
    in OpenCV (:func:`lk_from_templates`) and up to three inverse-compositional steps with the
    full gain/offset model follow; otherwise all iterations are numpy inverse-compositional LK.

    Returns the refined (N, 2) positions, the last step length (N,) in pixels, the NCC (N,)
    of template and image patch at the last sampled position (one step before the result),
    and the mean and std (N,) of that image patch (NaN for border patches); these can be
    passed back as ``cur_stats`` for the next frame (see :func:`lk_from_templates`).
    """
    half = tpl.T.shape[1] // 2
    h, w = img.shape[:2]
    uv = np.array(uv_init, dtype=float)
    frac = inside_fraction(uv, half, w, h)
    step = np.full(uv.shape[0], np.inf)
    score = np.full(uv.shape[0], -1.0)
    mean = np.full(uv.shape[0], np.nan)
    std = np.full(uv.shape[0], np.nan)
    inner = np.flatnonzero(frac >= 1.0)
    n_in = iters
    if img_u8 is not None and inner.size:
        # OpenCV iterates, then numpy steps with the gain/offset model polish (one for most
        # vertices: OpenCV's result is typically 0.01 px from that model's optimum; at most
        # three). Border patches stay numpy-only: OpenCV reads a reflected image beyond the
        # border, which pulls some of them into a wrong minimum.
        known = None if cur_stats is None else (cur_stats[0][inner], cur_stats[1][inner])
        uv[inner], _ = lk_from_templates(
            img_u8, img, tpl, uv[inner], iters, step_eps_px, inner, known
        )
        n_in = min(iters, 3)
    if inner.size:
        uv[inner], step[inner], score[inner], mean[inner], std[inner] = _ic_lk_full(
            img, tpl, inner, uv[inner], n_in, step_eps_px
        )
        # Those that moved across the border are redone with the border model, from the start.
        out = inner[inside_fraction(uv[inner], half, w, h) < 1.0]
        uv[out] = np.asarray(uv_init, dtype=float)[out]
        step[out], score[out], mean[out], std[out] = np.inf, -1.0, np.nan, np.nan
    else:
        out = inner[:0]
    # Patches crossing the border use their pixels inside (those with too few of them fail
    # without iterating). They start from the frame-to-frame track: 4 steps changed nothing
    # against 10 on the benchmark scenes (3 lost 0.2 % of valid points).
    border = np.union1d(np.flatnonzero((frac < 1.0) & (frac >= min_inside)), out)
    if border.size:
        uv[border], step[border], score[border] = _ic_lk_masked(
            img, tpl, border, uv[border], min(iters, 4), step_eps_px, min_inside
        )
    return uv, step, score, mean, std


def polish_translation(
    img: np.ndarray, tpl: Templates, sel: np.ndarray, uv: np.ndarray, iters: int, step_eps_px: float
) -> tuple[np.ndarray, ...]:
    """Up to ``iters`` numpy inverse-compositional translation steps (gain/offset model) of
    templates ``sel`` (n,) from ``uv`` (n, 2), patches inside the image. Returns positions,
    last step (px), NCC at the last sampled position, that patch's mean and std (n,)."""
    return _ic_lk_full(img, tpl, sel, uv, iters, step_eps_px)


