"""The numpy Lucas-Kanade (translation) steps of the KLT reference refinement.

- Gauss-Newton helpers shared by both numpy paths and the template bank: :func:`inverse_det`,
  :func:`gn_step`.
- Inverse-compositional LK with a gain/offset model, for patches inside the image
  (:func:`_ic_lk_full`) and for patches crossing its border, on their pixels inside only
  (:func:`_ic_lk_masked`).

Units: pixels. :mod:`lapservo.tracking.klt.lk` re-exports these names.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from lapservo.tracking.klt.image import patch_stats, sample_patches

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
