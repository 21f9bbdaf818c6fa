"""Lucas-Kanade (translation) solvers of the KLT tracker's reference refinement.

- :func:`refine_translation`: the refinement of a template bank in the current image; patches
  inside the image iterate in OpenCV (:func:`lk_from_templates`) and are polished by numpy
  inverse-compositional steps with a gain/offset model; patches crossing the image border use
  their pixels inside only (numpy).
- :func:`lk_from_templates`: OpenCV's pyramidal LK run on an atlas of the templates.
- Gauss-Newton helpers shared by both numpy paths and the template bank: :func:`inverse_det`,
  :func:`gn_step`.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import cv2
import numpy as np

from lapservo.tracking.klt.image import inside_fraction, patch_stats, roi_around, sample_patches

if TYPE_CHECKING:
    from lapservo.tracking.klt.templates import Templates


# --- Gauss-Newton helpers ------------------------------------------------------------------
def inverse_det(hxx: np.ndarray, hxy: np.ndarray, hyy: np.ndarray) -> np.ndarray:
    """(N,) 1 / det of the 2x2 Gauss-Newton Hessians [[hxx, hxy], [hxy, hyy]]; 0 if singular."""
    det = hxx * hyy - hxy * hxy
    return np.where(det > 1e-9, 1.0 / np.where(det > 1e-9, det, 1.0), 0.0)


def gn_step(
    inv: np.ndarray,
    hxx: np.ndarray,
    hxy: np.ndarray,
    hyy: np.ndarray,
    bx: np.ndarray,
    by: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton translation step (du, dv) = H^-1 (bx, by), H given by its entries."""
    return inv * (hyy * bx - hxy * by), inv * (hxx * by - hxy * bx)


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


# --- numpy inverse-compositional LK --------------------------------------------------------
def _ic_lk_full(
    img: np.ndarray,
    tpl: Templates,
    sel: np.ndarray,
    uv: np.ndarray,
    iters: int,
    step_eps_px: float,
) -> tuple[np.ndarray, ...]:
    """Inverse-compositional LK steps for templates ``sel`` (n,) whose patches at ``uv``
    (n, 2) lie inside the image; gain and offset removed per patch.

    With the template normalised (Tn zero-mean, unit std) and the image patch I normalised
    as (I - mean) / std, every sum the step needs is one product of I with the cached stack
    [Tn, gxn, gyn] plus the patch's mean and std. Returns positions, last step (px), NCC at
    the last sampled position, and that patch's mean and std (n,).
    """
    p2 = tpl.T.shape[1] * tpl.T.shape[2]
    half = tpl.T.shape[1] // 2
    uv = np.array(uv, dtype=float)
    n = sel.size
    step = np.full(n, np.inf)
    score = np.full(n, -1.0)
    mean = np.full(n, np.nan)
    std = np.full(n, np.nan)
    act = np.arange(n)  # vertices still moving by more than step_eps_px
    for _ in range(iters):
        if act.size == 0:
            break
        ix = sel[act]
        I = sample_patches(img, uv[act], half).reshape(act.size, p2)
        m, sd = patch_stats(I)
        sd = sd + 1e-6
        R = np.einsum("nkp,np->nk", tpl.G[ix], I).astype(np.float64)  # (n, 3)
        score[act] = R[:, 0] / (sd * p2)  # sum(Tn) = 0
        bx = (R[:, 1] - m * tpl.sg[ix, 0]) / sd - tpl.gT[ix, 0]
        by = (R[:, 2] - m * tpl.sg[ix, 1]) / sd - tpl.gT[ix, 1]
        du, dv = gn_step(tpl.inv[ix], tpl.hxx[ix], tpl.hxy[ix], tpl.hyy[ix], bx, by)
        uv[act, 0] -= du
        uv[act, 1] -= dv
        step[act] = np.hypot(du, dv)
        mean[act], std[act] = m, sd
        act = act[~(step[act] < step_eps_px)]
    return uv, step, score, mean, std


def _masked_normalise(
    P: np.ndarray, m: np.ndarray, cnt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Zero-mean, unit-std patches (N, p, p) over the pixels of mask ``m`` (``cnt`` of them);
    returns them (zero outside the mask) and the std (N,)."""
    mean = (P * m).sum(axis=(1, 2)) / cnt
    Z = (P - mean[:, None, None]) * m
    sd = np.sqrt((Z * Z).sum(axis=(1, 2)) / cnt) + 1e-6
    return Z / sd[:, None, None], sd


def _inside_mask(c: np.ndarray, half: int, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """Mask (n, p, p) float32 of the sample points of the patches at ``c`` (n, 2) inside a
    w x h image, and its pixel count (n,)."""
    o = np.arange(-half, half + 1, dtype=np.float64)
    mu = (c[:, 0, None] + o >= 0) & (c[:, 0, None] + o <= w - 1)
    mv = (c[:, 1, None] + o >= 0) & (c[:, 1, None] + o <= h - 1)
    m = (mv[:, :, None] & mu[:, None, :]).astype(np.float32)
    return m, m.sum(axis=(1, 2))


def _ic_lk_masked(
    img: np.ndarray,
    tpl: Templates,
    sel: np.ndarray,
    uv: np.ndarray,
    iters: int,
    step_eps_px: float,
    min_inside: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse-compositional LK steps for templates ``sel`` (n,) at ``uv`` (n, 2) whose patches
    cross the image border: only the pixels inside count (at least ``min_inside`` of them,
    else the vertex fails: step = inf, NCC = -1). Returns positions, last step, NCC."""
    T = tpl.T
    half = T.shape[1] // 2
    n = sel.size
    h, w = img.shape[:2]
    full = float(T.shape[1] * T.shape[2])
    uv = np.array(uv, dtype=float)
    step = np.full(n, np.inf)
    score = np.full(n, -1.0)
    dead = np.zeros(n, bool)
    act = np.arange(n)  # vertices still moving by more than step_eps_px
    for _ in range(iters):
        if act.size == 0:
            break
        c = uv[act]
        m, cnt = _inside_mask(c, half, w, h)
        few = cnt < min_inside * full
        dead[act[few]] = True
        cnt = np.maximum(cnt, 1.0)
        du, dv, score[act] = _masked_step(img, tpl, sel[act], c, m, cnt)
        du[few] = 0.0
        dv[few] = 0.0
        uv[act, 0] -= du
        uv[act, 1] -= dv
        step[act] = np.hypot(du, dv)
        act = act[~(step[act] < step_eps_px) & ~few]
    step[dead] = np.inf
    score[dead] = -1.0
    return uv, step, score


def _masked_step(
    img: np.ndarray, tpl: Templates, ix: np.ndarray, c: np.ndarray, m: np.ndarray, cnt: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One masked inverse-compositional step of templates ``ix`` at ``c`` (n, 2) over mask
    ``m`` (``cnt`` pixels): the step (du, dv) and the NCC at ``c`` (n,) each."""
    half = tpl.T.shape[1] // 2
    Tn, t_std = _masked_normalise(tpl.T[ix], m, cnt)
    gx, gy = tpl.gradients(ix)
    gxn = gx * m / t_std[:, None, None]
    gyn = gy * m / t_std[:, None, None]
    hxx = (gxn * gxn).sum(axis=(1, 2))
    hxy = (gxn * gyn).sum(axis=(1, 2))
    hyy = (gyn * gyn).sum(axis=(1, 2))
    inv = inverse_det(hxx, hxy, hyy)
    In, _ = _masked_normalise(sample_patches(img, c, half), m, cnt)
    # NCC at the last sampled position: within the last step (<= step_eps_px for a
    # converged vertex) of the result, so no extra sampling pass is needed.
    score = np.einsum("nij,nij->n", Tn, In) / cnt
    e = In - Tn
    bx = np.einsum("nij,nij->n", gxn, e)
    by = np.einsum("nij,nij->n", gyn, e)
    du, dv = gn_step(inv, hxx, hxy, hyy, bx, by)
    return du, dv, score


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
