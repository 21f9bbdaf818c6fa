"""Markerless vertex tracker: pyramidal Lucas-Kanade on the liver texture, with mesh checks.

Per frame (all steps OpenCV / numpy, no ground truth; docs/tracking.md has the details):

1. Frame-to-frame pyramidal LK (``cv2.calcOpticalFlowPyrLK``) of the currently valid vertices,
   from a constant-velocity prediction: initial guesses, a robust homography reference ->
   current, and the fallback ("coasting") track.
2. Lost vertices are predicted from their tracked mesh neighbours (local affine maps fitted
   reference -> current), and every vertex gets the local affine map of its neighbourhood.
3. Drift control (default ``reference="affine"``): each vertex's reference patch, warped by its
   local affine map, is re-found in the current image: OpenCV's LK on an atlas of the
   templates, then inverse-compositional steps with a gain/offset model in numpy. Errors
   therefore do not accumulate over long runs. (``reference="homography"``: OpenCV LK from the
   reference image warped by the global homography instead.)
4. Checks: convergence of that refinement, normalised cross-correlation (NCC) of template and
   current patch, local-affine coherence with the mesh neighbours (a vertex must land where
   the affine map fitted on its neighbours puts it), foreshortening (the local affine area
   ratio against the global one collapses when the surface turns away), and image borders.
5. Vertices failing a check are invalid; their position is predicted from valid neighbours
   (local affine from the reference positions) or, lacking neighbours, from the homography.
   An invalid vertex becomes valid again after passing every check on ``reacquire_frames``
   consecutive frames close to its prediction.

Units: pixels; images are the (H, W, 3) uint8 RGB of :class:`lapservo.render.Frame`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

import cv2
import numpy as np
from scipy.spatial import cKDTree

from lapservo.tracking.base import TrackResult, check_registration, frame_rgb
from lapservo.tracking.neighbours import tracked_neighbours


@dataclass(frozen=True)
class KLTConfig:
    """Tracker parameters (pixels unless stated).

    Attributes:
        win_px: LK window side (odd, >= 5).
        max_level: pyramid levels of the frame-to-frame LK (0 = no pyramid). It starts from
            a constant-velocity prediction, so one level (two images) covers prediction
            errors up to about 10 px per frame.
        refine_level: pyramid levels of the reference LK; with the default 15 px window,
            2 levels capture inter-frame motions up to about 20 px.
        frame_to_frame: run a frame-to-frame LK first: initial guesses, the homography, and
            the fallback ("coasting") track while the reference appearance does not match.
            Off: one LK call less; the previous positions and homography are the guesses
            and a vertex whose reference match fails is invalid at once.
        fb_check: run the backward LK of the forward-backward check (one more LK call);
            ``reference="homography"`` only.
        reference: how the reference appearance is matched. ``"affine"``: each vertex's
            reference patch is warped by the local affine map of its neighbours and refined
            by inverse-compositional LK with gain/offset normalisation (robust to view
            changes on the curved liver). ``"homography"``: OpenCV LK from the reference
            image warped by one global homography (cheaper, biased under strong view change).
        template_tol: a vertex's warped template is recomputed when an entry of its affine
            map changed by more than this since the template was made (0.02: a template
            corner 5 px from the centre off by at most 0.1 px; 0.01 gave 0.002 px lower
            median error on the benchmark scenes at 1.5x the warps).
        ff_win_px: window of the frame-to-frame LK (its result is mostly a guess: 9 instead
            of 11 changed valid fractions by 0.1-0.2 %).
        lk_iters_ref, converge_px: most iterations of the affine refinement and the largest
            last step (px) counted as converged.
        ref_eps_px: the affine refinement stops once a step is below this (px; 0.02 gave the
            same errors on the benchmark scenes at about 10 % more time).
        max_coast_frames: longest run of frames a vertex stays valid on its frame-to-frame
            track alone (3 s at 30 Hz).
        coast_ncc_min, coast_ncc_drop: coasting also needs the reference NCC to stay above
            ``coast_ncc_min`` and to fall by at most ``coast_ncc_drop`` per frame (an occluder
            sliding over a vertex makes it fall fast; a view change, slowly).
        lk_iters, lk_eps: LK stopping criteria (iterations, pixel step).
        fb_max_px: maximum forward-backward error of the reference LK (homography mode; in
            affine mode the last LK step must be below ``converge_px`` instead).
        patch_px: side of the NCC patch (odd).
        ncc_min: minimum NCC of current vs (warped) reference patch, in [-1, 1].
        coherence_max_px: maximum distance between a vertex and its neighbours' local-affine
            prediction, for images ``reference_width_px`` wide; it scales with the image
            width (local deformation residuals do: at 640x480, 2 px flagged 2.8 % of the
            visible vertices on the combined scene, against 0.5 % at 320x240).
        reference_width_px: image width at which ``coherence_max_px`` is given.
        min_area_ratio: a vertex whose local affine area ratio, divided by the global one, falls
            below this is treated as turned away (foreshortened) and invalid.
        border_px: vertices closer than this to the image border are invalid (the affine
            refinement uses the part of a patch inside the image, at least half of it).
        reacquire_frames: consecutive good frames needed before a lost vertex is valid again.
        reacquire_max_px: largest correction the reference refinement may apply to a
            frame-to-frame track (homography mode: also the largest distance of a
            re-acquired measurement from its prediction).
        search_px: affine mode: lost vertices are searched for (NCC template matching) this
            far around their prediction before the LK refinement.
        max_neighbours: neighbours per vertex in the coherence check.
        ransac_px: reprojection threshold of the robust (USAC) homography fit.
    """

    win_px: int = 11
    max_level: int = 1
    refine_level: int = 2
    frame_to_frame: bool = True
    fb_check: bool = True
    max_coast_frames: int = 90
    reference: str = "affine"
    lk_iters_ref: int = 10
    ref_eps_px: float = 0.05
    template_tol: float = 0.02
    ff_win_px: int = 9
    converge_px: float = 0.1
    coast_ncc_min: float = 0.5
    coast_ncc_drop: float = 0.08
    lk_iters: int = 10
    lk_eps: float = 0.03
    fb_max_px: float = 0.8
    patch_px: int = 11
    ncc_min: float = 0.9
    coherence_max_px: float = 2.0
    reference_width_px: int = 320
    min_area_ratio: float = 0.25
    border_px: float = 0.0
    reacquire_frames: int = 2
    reacquire_max_px: float = 3.0
    search_px: int = 8
    max_neighbours: int = 8
    ransac_px: float = 3.0

    def __post_init__(self) -> None:
        def bad(name: str, allowed: str) -> ValueError:
            return ValueError(f"KLTConfig.{name} = {getattr(self, name)!r}; allowed: {allowed}")

        if self.win_px < 5 or self.win_px % 2 == 0:
            raise bad("win_px", "odd integer >= 5")
        if self.ff_win_px < 5 or self.ff_win_px % 2 == 0:
            raise bad("ff_win_px", "odd integer >= 5")
        if not self.template_tol >= 0:
            raise bad("template_tol", ">= 0")
        if self.patch_px < 3 or self.patch_px % 2 == 0:
            raise bad("patch_px", "odd integer >= 3")
        if not 0 <= self.max_level <= 6:
            raise bad("max_level", "0..6")
        if not 0 <= self.refine_level <= 6:
            raise bad("refine_level", "0..6")
        if not -1.0 <= self.ncc_min < 1.0:
            raise bad("ncc_min", "[-1, 1)")
        if self.reference not in ("affine", "homography"):
            raise bad("reference", "'affine' or 'homography'")
        if self.lk_iters_ref < 1:
            raise bad("lk_iters_ref", "integer >= 1")
        if self.reference_width_px < 1:
            raise bad("reference_width_px", "integer >= 1")
        if self.search_px < 0:
            raise bad("search_px", "integer >= 0")
        if self.max_coast_frames < 0:
            raise bad("max_coast_frames", "integer >= 0")
        if self.reacquire_frames < 1:
            raise bad("reacquire_frames", "integer >= 1")
        if self.max_neighbours < 3:
            raise bad("max_neighbours", "integer >= 3")
        for name in (
            "fb_max_px",
            "coherence_max_px",
            "reacquire_max_px",
            "ransac_px",
            "lk_eps",
            "ref_eps_px",
        ):
            if not getattr(self, name) > 0:
                raise bad(name, "> 0")
        if not 0.0 <= self.min_area_ratio < 1.0:
            raise bad("min_area_ratio", "[0, 1)")
        if self.border_px < 0:
            raise bad("border_px", ">= 0")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> KLTConfig:
        """Build from a mapping (e.g. a TOML table); unknown keys are an error."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown KLTConfig key(s) {unknown}; allowed: {sorted(known)}")
        return cls(**d)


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


def apply_homography(H: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(3, 3) homography applied to (N, 2) pixels."""
    p = np.asarray(uv, dtype=float) @ H[:2, :2].T + H[:2, 2]
    w = np.asarray(uv, dtype=float) @ H[2, :2] + H[2, 2]
    return p / w[:, None]


def homography_area_ratio(H: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N,) local area magnification det(dH/duv) of homography ``H`` at (N, 2) pixels."""
    w = np.asarray(uv, dtype=float) @ H[2, :2] + H[2, 2]
    return np.linalg.det(H) / w**3


def local_affine(
    uv0: np.ndarray,
    uv: np.ndarray,
    nbrs: np.ndarray,
    use: np.ndarray,
    return_A: bool = False,
    rows: np.ndarray | None = None,
) -> tuple[np.ndarray, ...]:
    """Per-vertex affine map from reference to current positions, fitted on its neighbours.

    Args:
        uv0: (N, 2) reference pixels; uv: (N, 2) current pixels (entries not in ``use`` are
            ignored, NaN allowed there).
        nbrs: (N, K) neighbour indices (-1 = none); use: (N,) bool, which vertices may serve
            as neighbours.

    Returns:
        pred (N, 2) position of each vertex predicted by its neighbours' affine map (the vertex
        itself is excluded from its own fit), det (N,) the map's area ratio, count (N,) the
        number of neighbours used. pred/det are NaN where fewer than 3 neighbours are usable.
        With ``return_A`` also A (N, 2, 2), the linear part (current = A @ reference + b),
        NaN where unavailable. With ``rows`` (L,), only those vertices are fitted: ``nbrs`` is
        then (L, K) and the outputs have L rows.
    """
    centre = uv0 if rows is None else uv0[rows]
    use = np.asarray(use, bool)
    have = nbrs >= 0
    j = np.where(have, nbrs, 0)
    m = (have & use[j]).astype(float)  # (L, K) neighbour weights 0/1
    L, K = nbrs.shape
    # Least squares [x y 1] params = [u v] over the neighbours, coordinates centred on the
    # vertex; normal equations by batched matmuls (einsum is several times slower here).
    D = np.empty((L, K, 3))
    D[..., :2] = uv0[j] - centre[:, None, :]
    D[..., 2] = 1.0
    DmT = (D * m[..., None]).transpose(0, 2, 1)
    M = DmT @ D  # (L, 3, 3)
    R = DmT @ np.where(use[:, None], uv, 0.0)[j]  # (L, 3, 2)
    a, b, c = M[:, 0, 0], M[:, 0, 1], M[:, 0, 2]
    d, e, f = M[:, 1, 1], M[:, 1, 2], M[:, 2, 2]
    # Ridge on the linear part only: collinear neighbours then give the affine map closest
    # to a pure translation instead of a singular system.
    ridge = 1e-4 * np.maximum((a + d) / np.maximum(f, 1), 1e-6)
    a = a + ridge
    d = d + ridge
    # Inverse of the symmetric M by cofactors.
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    c11 = a * f - c * c
    c12 = b * c - a * e
    c22 = a * d - b * b
    det_m = a * c00 + b * c01 + c * c02
    count = np.rint(f).astype(int)
    ok = (count >= 3) & (np.abs(det_m) > 0)
    cof = np.stack([c00, c01, c02, c01, c11, c12, c02, c12, c22], axis=1).reshape(L, 3, 3)
    with np.errstate(divide="ignore", invalid="ignore"):
        P = (cof @ R) / det_m[:, None, None]  # rows: x, y coefficients, then translation
    P[~ok] = np.nan
    pred = P[:, 2, :]  # the translation, since the fit is centred on the vertex
    A = P[:, :2, :].transpose(0, 2, 1)  # current = A @ reference + b
    det = det2(A)
    if return_A:
        return pred, det, count, A
    return pred, det, count


def det2(A: np.ndarray) -> np.ndarray:
    """(N,) determinants of (N, 2, 2) matrices (closed form; np.linalg.det is slower)."""
    return A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]


def homography_jacobian(H: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N, 2, 2) Jacobian d H(uv) / d uv of homography ``H`` at (N, 2) pixels."""
    uv = np.asarray(uv, dtype=float)
    w = uv @ H[2, :2] + H[2, 2]
    p = apply_homography(H, uv)
    return (H[None, :2, :2] - p[:, :, None] * H[None, 2, None, :2]) / w[:, None, None]


@dataclass
class Templates:
    """Per-vertex templates (N, p, p) float32 and what every LK step reuses.

    ``big`` has a one-pixel ring (N, p+2, p+2) (for :func:`lk_from_templates` and the
    central-difference gradients); ``T`` (a view) is its inside and :meth:`gradients` its
    gradients along u and v; ``mean``, ``std`` (N,) its statistics. For steps on patches
    inside the image:
    ``G`` (N, 3, p*p) stacks the zero-mean unit-std template Tn and the gradients divided by
    ``std`` (gxn, gyn); ``sg`` (N, 2) the sums of gxn and gyn, ``gT`` (N, 2) those of gxn*Tn
    and gyn*Tn; ``hxx``, ``hxy``, ``hyy`` the Gauss-Newton Hessian and ``inv`` its inverse
    determinant (0 where singular). Assign a subset with ``bank[idx] = other``.
    """

    big: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    G: np.ndarray
    sg: np.ndarray
    gT: np.ndarray
    hxx: np.ndarray
    hxy: np.ndarray
    hyy: np.ndarray
    inv: np.ndarray

    @classmethod
    def from_ringed(cls, big: np.ndarray) -> Templates:
        """Build from ringed templates (N, p+2, p+2) float32."""
        T = big[:, 1:-1, 1:-1]
        n, p = T.shape[0], T.shape[1]
        gx, gy = _gradients(big)
        mean = T.mean(axis=(1, 2))
        Z = T - mean[:, None, None]
        std = np.sqrt(np.einsum("nij,nij->n", Z, Z) / float(p * p)) + 1e-6
        G = np.stack([Z, gx, gy], axis=1).reshape(n, 3, p * p) / std[:, None, None]
        Tn, gxn, gyn = G[:, 0], G[:, 1], G[:, 2]
        sg = np.stack([gxn.sum(axis=1), gyn.sum(axis=1)], axis=1)
        gT = np.stack([np.einsum("ni,ni->n", gxn, Tn), np.einsum("ni,ni->n", gyn, Tn)], axis=1)
        hxx = np.einsum("ni,ni->n", gxn, gxn)
        hxy = np.einsum("ni,ni->n", gxn, gyn)
        hyy = np.einsum("ni,ni->n", gyn, gyn)
        return cls(big, mean, std, G, sg, gT, hxx, hxy, hyy, _inverse_det(hxx, hxy, hyy))

    @property
    def T(self) -> np.ndarray:
        """(N, p, p) the templates (a view of ``big``)."""
        return self.big[:, 1:-1, 1:-1]

    def gradients(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Central-difference gradients (n, p, p) along u and v of templates ``idx``."""
        return _gradients(self.big[idx])

    def __setitem__(self, idx: np.ndarray, other: Templates) -> None:
        for f in fields(self):
            getattr(self, f.name)[idx] = getattr(other, f.name)


def _gradients(big: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences along u and v of the insides of ringed patches (N, p+2, p+2)."""
    return 0.5 * (big[:, 1:-1, 2:] - big[:, 1:-1, :-2]), 0.5 * (
        big[:, 2:, 1:-1] - big[:, :-2, 1:-1]
    )


def affine_templates(ref: np.ndarray, uv0: np.ndarray, A: np.ndarray, half: int) -> Templates:
    """Reference patches warped into the current view by per-vertex affine maps.

    ``T_i(o) = ref(uv0_i + A_i^-1 o)`` for integer offsets ``o`` in [-half, half]^2, so that
    ``T_i`` looks like the current image around vertex i. ``ref`` (H, W) float32, ``uv0``
    (N, 2) reference pixels, ``A`` (N, 2, 2) reference -> current linear maps.
    """
    n = uv0.shape[0]
    q = 2 * half + 3  # one extra ring for the gradients
    o = np.arange(-half - 1, half + 2, dtype=np.float32)
    Ainv = np.stack([A[:, 1, 1], -A[:, 0, 1], -A[:, 1, 0], A[:, 0, 0]], axis=1).reshape(-1, 2, 2)
    Ainv = (Ainv / det2(A)[:, None, None]).astype(np.float32)  # (N, 2, 2) inverse
    c = np.asarray(uv0, np.float32)
    m = np.empty((n, q, q, 2), np.float32)  # one two-channel (u, v) map; o_u along columns
    m[..., 0] = c[:, 0, None, None] + Ainv[:, 0, 0, None, None] * o[None, None, :]
    m[..., 0] += Ainv[:, 0, 1, None, None] * o[None, :, None]
    m[..., 1] = c[:, 1, None, None] + Ainv[:, 1, 0, None, None] * o[None, None, :]
    m[..., 1] += Ainv[:, 1, 1, None, None] * o[None, :, None]
    big = cv2.remap(
        ref, m.reshape(n * q, q, 2), None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    ).reshape(n, q, q)
    return Templates.from_ringed(big.astype(np.float32))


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


def patch_stats(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation (N,) of patches (N, p, p) (or (N, p*p))."""
    P = P.reshape(P.shape[0], -1)
    # float32 sums: with 8-bit data the std is right to ~1e-4 relative, plenty for a gain.
    m = P.sum(axis=1).astype(np.float64) / P.shape[1]
    q = np.einsum("ni,ni->n", P, P).astype(np.float64) / P.shape[1]
    return m, np.sqrt(np.maximum(q - m * m, 0.0))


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
    n, q, _ = big.shape
    p = q - 2
    half = p // 2
    if cur_stats is None:
        mc, sc = np.full(n, np.nan), np.full(n, np.nan)
    else:
        mc, sc = (np.array(x, dtype=float) for x in cur_stats)
    todo = np.flatnonzero(~(np.isfinite(mc) & np.isfinite(sc)))
    if todo.size:
        mc[todo], sc[todo] = patch_stats(sample_patches(img_f32, uv_init[todo], half))
    gain = np.where(st > 1e-3, sc / np.maximum(st, 1e-3), 1.0).astype(np.float32)
    shift = (mc - gain * mt).astype(np.float32)
    tiles = big * gain[:, None, None] + shift[:, None, None]
    # OpenCV wants both images the same size: tile into image-sized atlases, in batches.
    h, w = img.shape
    rows, cols = h // q, w // q
    cap = rows * cols
    if cap == 0:
        raise ValueError(f"image {w}x{h} smaller than one {q}x{q} template tile")
    out = np.empty((n, 2), np.float32)
    status = np.zeros(n, np.uint8)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, iters, eps_px)
    init = np.asarray(uv_init, np.float32)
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
    out = out.reshape(-1, 2).astype(float)
    ok = (status.ravel() == 1) & np.isfinite(out).all(axis=1)
    out[~ok] = np.asarray(uv_init, float)[~ok]
    return out, ok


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
        du, dv = _gn_step(tpl.inv[ix], tpl.hxx[ix], tpl.hxy[ix], tpl.hyy[ix], bx, by)
        uv[act, 0] -= du
        uv[act, 1] -= dv
        step[act] = np.hypot(du, dv)
        mean[act], std[act] = m, sd
        act = act[~(step[act] < step_eps_px)]
    return uv, step, score, mean, std


def _inverse_det(hxx: np.ndarray, hxy: np.ndarray, hyy: np.ndarray) -> np.ndarray:
    """(N,) 1 / det of the 2x2 Gauss-Newton Hessians [[hxx, hxy], [hxy, hyy]]; 0 if singular."""
    det = hxx * hyy - hxy * hxy
    return np.where(det > 1e-9, 1.0 / np.where(det > 1e-9, det, 1.0), 0.0)


def _gn_step(
    inv: np.ndarray,
    hxx: np.ndarray,
    hxy: np.ndarray,
    hyy: np.ndarray,
    bx: np.ndarray,
    by: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton translation step (du, dv) = H^-1 (bx, by), H given by its entries."""
    return inv * (hyy * bx - hxy * by), inv * (hxx * by - hxy * bx)


def _masked_normalise(
    P: np.ndarray, m: np.ndarray, cnt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Zero-mean, unit-std patches (N, p, p) over the pixels of mask ``m`` (``cnt`` of them);
    returns them (zero outside the mask) and the std (N,)."""
    mean = (P * m).sum(axis=(1, 2)) / cnt
    Z = (P - mean[:, None, None]) * m
    sd = np.sqrt((Z * Z).sum(axis=(1, 2)) / cnt) + 1e-6
    return Z / sd[:, None, None], sd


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
    o = np.arange(-half, half + 1, dtype=np.float64)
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
        mu = (c[:, 0, None] + o >= 0) & (c[:, 0, None] + o <= w - 1)
        mv = (c[:, 1, None] + o >= 0) & (c[:, 1, None] + o <= h - 1)
        m = (mv[:, :, None] & mu[:, None, :]).astype(np.float32)
        cnt = m.sum(axis=(1, 2))
        few = cnt < min_inside * full
        dead[act[few]] = True
        cnt = np.maximum(cnt, 1.0)

        ix = sel[act]
        Tn, t_std = _masked_normalise(T[ix], m, cnt)
        gx, gy = tpl.gradients(ix)
        gxn = gx * m / t_std[:, None, None]
        gyn = gy * m / t_std[:, None, None]
        hxx = (gxn * gxn).sum(axis=(1, 2))
        hxy = (gxn * gyn).sum(axis=(1, 2))
        hyy = (gyn * gyn).sum(axis=(1, 2))
        inv = _inverse_det(hxx, hxy, hyy)
        In, _ = _masked_normalise(sample_patches(img, c, half), m, cnt)
        # NCC at the last sampled position: within the last step (<= step_eps_px for a
        # converged vertex) of the result, so no extra sampling pass is needed.
        score[act] = np.einsum("nij,nij->n", Tn, In) / cnt
        e = In - Tn
        bx = np.einsum("nij,nij->n", gxn, e)
        by = np.einsum("nij,nij->n", gyn, e)
        du, dv = _gn_step(inv, hxx, hxy, hyy, bx, by)
        du[few] = 0.0
        dv[few] = 0.0
        uv[act, 0] -= du
        uv[act, 1] -= dv
        step[act] = np.hypot(du, dv)
        act = act[~(step[act] < step_eps_px) & ~few]
    step[dead] = np.inf
    score[dead] = -1.0
    return uv, step, score


class KLTTracker:
    """Image-based vertex tracker (see the module docstring for the algorithm).

    Args:
        config: :class:`KLTConfig`; defaults tuned on the 320x240 liver scenes.
    """

    def __init__(self, config: KLTConfig | None = None) -> None:
        self.config = config or KLTConfig()
        self._registered = False

    # --- public API -------------------------------------------------------------------------
    def register(
        self,
        frame: Any,
        vertex_ids: np.ndarray,
        uv0_px: np.ndarray,
        mesh_faces: np.ndarray | None = None,
        n_mesh_vertices: int | None = None,
    ) -> TrackResult:
        """Start tracking ``vertex_ids`` (N,) seen at ``uv0_px`` (N, 2) in ``frame``.

        ``mesh_faces`` (F, 3) over the full mesh gives the neighbourhoods (graph Voronoi);
        without it a Delaunay graph of ``uv0_px`` is used. Vertices outside the image (border
        included) start invalid. Returns the result for the reference frame itself.
        """
        rgb = frame_rgb(frame)
        ids, uv0, faces = check_registration(vertex_ids, uv0_px, mesh_faces, n_mesh_vertices)
        cfg = self.config
        self._hw = rgb.shape[:2]
        self._ids = ids
        self._uv0 = uv0
        self._ref_gray = to_gray(rgb)
        self._ref_f32 = self._ref_gray.astype(np.float32)
        self._nbrs = tracked_neighbours(ids, uv0, faces, max_neighbours=cfg.max_neighbours)
        self._near_list = _nearest_lists(uv0, 48)
        self._win = (cfg.win_px, cfg.win_px)
        self._criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, cfg.lk_iters, cfg.lk_eps)
        self._prev_gray = self._ref_gray
        self._uv = uv0.copy()
        self._vel = np.zeros_like(uv0)  # px/frame, of vertices valid in the last two frames
        self._valid = self._in_image(uv0)
        self._streak = np.zeros(ids.size, dtype=np.int64)
        self._coast = np.zeros(ids.size, dtype=np.int64)
        self._tpl: Templates | None = None
        self._tpl_A = np.zeros((ids.size, 2, 2))
        self._A_prev = np.full((ids.size, 2, 2), np.nan)
        self._cur_mean = np.full(ids.size, np.nan)  # image patch statistics last frame
        self._cur_std = np.full(ids.size, np.nan)
        self._ncc_prev = np.ones(ids.size)
        self._H = np.eye(3)
        self._half = cfg.patch_px // 2
        self._registered = True
        conf = self._valid.astype(float)
        return TrackResult(uv0.copy(), self._valid.copy(), conf, ids.copy(), _index(frame))

    @property
    def vertex_ids(self) -> np.ndarray:
        self._require()
        return self._ids.copy()

    @property
    def neighbours(self) -> np.ndarray:
        """(N, K) neighbour table used by the coherence check (-1 padded)."""
        self._require()
        return self._nbrs.copy()

    @property
    def homography(self) -> np.ndarray:
        """Last fitted reference -> current homography (3, 3)."""
        self._require()
        return self._H.copy()

    def update(self, frame: Any) -> TrackResult:
        """Track into ``frame``; returns positions, validity and confidence of every vertex."""
        self._require()
        cfg = self.config
        gray = to_gray(frame_rgb(frame, self._hw))
        n = self._ids.size
        uv0 = self._uv0
        was = self._valid

        # 1. Frame-to-frame LK of the valid vertices (initial guesses, and the fallback while
        #    the reference appearance does not match), then the reference -> current homography.
        if cfg.frame_to_frame:
            p_ff, ff_ok = self._frame_to_frame(gray)
        else:
            p_ff, ff_ok = self._uv + self._vel, np.zeros(n, bool)  # constant velocity
            p_ff[~was] = np.nan
        have = ff_ok if cfg.frame_to_frame else was
        if cfg.frame_to_frame and have.sum() >= 8:
            H_ff, _ = cv2.findHomography(uv0[have], p_ff[have], cv2.USAC_FAST, cfg.ransac_px)
            if H_ff is not None and np.isfinite(H_ff).all() and abs(H_ff[2, 2]) > 1e-12:
                self._H = H_ff / H_ff[2, 2]
        H = self._H
        guess = np.where(have[:, None], p_ff, self._uv)
        # Lost vertices: guess from tracked neighbours (local affine), else from the nearest
        # tracked vertices or the homography. A: local affine maps for the templates; a
        # vertex valid last frame and tracked now keeps the map fitted on its neighbours then
        # (step 4). Vertices far outside the image (by the homography) take the homography's:
        # no measurement can be made there and the local fits would be wasted.
        h, w = self._hw
        pred_in = apply_homography(H, uv0)
        A_in = homography_jacobian(H, uv0)
        near = inside_fraction(pred_in, cfg.win_px + cfg.search_px, w, h) > 0
        keep_A = have & np.isfinite(self._A_prev).all(axis=(1, 2))
        A_in[keep_A] = self._A_prev[keep_A]
        i_pred = np.flatnonzero(near & ~keep_A)
        if i_pred.size:
            pred_in[i_pred], A_in[i_pred] = self._predict(p_ff, have, H, rows=i_pred)
        lost_in = ~have
        guess[lost_in] = pred_in[lost_in]
        guess = np.clip(guess, -1e4, 1e4)

        # 2. Drift control: re-track every vertex against its reference appearance.
        if cfg.reference == "affine":
            r, fb, ncc_ref, lk_ok, T_ref, p_mean, p_std = self._refine_affine(
                gray, guess, have, H, A_in
            )
        else:
            r, fb, ncc_ref, lk_ok, T_ref = self._refine_homography(gray, guess, H)
            p_mean = p_std = np.full(n, np.nan)

        # 3. Appearance against the reference (NCC), forward-backward, agreement with the
        #    frame-to-frame track: "anchored" measurements.
        jump = np.linalg.norm(r - guess, axis=1)
        anchored = lk_ok & (fb <= cfg.fb_max_px) & (ncc_ref >= cfg.ncc_min)
        # Tracked vertices: the refinement corrects the frame-to-frame track by a little.
        # Lost ones: within the search window (affine) or near the prediction (homography).
        limit = np.where(
            have,
            cfg.reacquire_max_px,
            cfg.search_px + cfg.reacquire_max_px
            if cfg.reference == "affine"
            else cfg.reacquire_max_px,
        )
        anchored &= jump <= limit
        # Coasting: a valid vertex whose reference match fails (strong view change, specular
        # highlight) keeps its frame-to-frame track while that track looks like the previous
        # frame, for at most max_coast_frames (drift accumulates only meanwhile).
        coasting = (
            cfg.frame_to_frame & was & ff_ok & ~anchored & (self._coast < cfg.max_coast_frames)
        )
        # NCC of the frame-to-frame track (previous vs current patch), only where it decides.
        ncc_ff = np.full(n, np.nan)
        ic = np.flatnonzero(coasting)
        if ic.size:
            ncc_ff[ic] = ncc(
                sample_patches(self._prev_gray, self._uv[ic], self._half),
                sample_patches(gray, p_ff[ic], self._half),
            )
        coasting &= ncc_ff >= cfg.ncc_min
        ncc_coast = np.full(n, -1.0)
        ic = np.flatnonzero(coasting)
        if ic.size:
            # The reference appearance at the coasting position itself: an occluder sliding
            # over the patch drops it within a few frames; a view change, slowly.
            ncc_coast[ic] = ncc(
                T_ref[ic], sample_patches(gray.astype(np.float32), p_ff[ic], T_ref.shape[1] // 2)
            )
        coasting &= (ncc_coast >= cfg.coast_ncc_min) & (
            self._ncc_prev - ncc_coast <= cfg.coast_ncc_drop
        )
        pos = np.where(anchored[:, None], r, np.where(coasting[:, None], p_ff, guess))
        inside = self._in_image(pos)
        cand = (anchored | coasting) & inside

        # 4. Mesh coherence: two passes of leave-one-out local-affine fits (of the candidates).
        i_c = np.flatnonzero(cand)
        nbrs_c = self._nbrs[i_c]
        pred = np.full((n, 2), np.nan)
        det = np.full(n, np.nan)
        cnt = np.zeros(n, int)
        A_fit = np.full((n, 2, 2), np.nan)
        pred[i_c], det[i_c], cnt[i_c], A_fit[i_c] = local_affine(
            uv0, pos, nbrs_c, cand, return_A=True, rows=i_c
        )
        resid = np.linalg.norm(pos - pred, axis=1)
        coh_px = cfg.coherence_max_px * self._hw[1] / cfg.reference_width_px
        coherent = ~(resid > coh_px)  # NaN (too few neighbours) passes here
        if (cand & ~coherent).any():  # refit without the first pass's outliers
            pred[i_c], det[i_c], cnt[i_c], A_fit[i_c] = local_affine(
                uv0, pos, nbrs_c, cand & coherent, return_A=True, rows=i_c
            )
            resid = np.linalg.norm(pos - pred, axis=1)
            coherent = ~(resid > coh_px)
        # Where too few neighbours are valid to judge, compare with the global homography
        # instead, with twice the tolerance (the homography ignores local deformation).
        lone = cand & ~np.isfinite(resid)
        if lone.any():
            r_h = np.linalg.norm(pos[lone] - apply_homography(H, uv0[lone]), axis=1)
            coherent[lone] = r_h <= 2.0 * coh_px
        area_ref = homography_area_ratio(H, uv0)
        flat = (det / area_ref) < cfg.min_area_ratio  # NaN -> False: cannot judge, keep
        # A coasting vertex must be confirmed by enough valid neighbours.
        good = cand & coherent & ~flat & ~(coasting & ~np.isfinite(resid))

        # 5. Hysteresis for re-acquisition of lost vertices (anchored measurements only).
        self._streak = np.where(good & anchored, self._streak + 1, 0)
        valid = good & (was | (self._streak >= cfg.reacquire_frames))
        self._coast = np.where(valid & coasting, self._coast + 1, 0)
        self._A_prev = np.where(valid[:, None, None], A_fit, np.nan)
        self._cur_mean = np.where(valid & anchored, p_mean, np.nan)
        self._cur_std = np.where(valid & anchored, p_std, np.nan)

        # 6. Positions: measurements where valid, neighbour predictions elsewhere.
        # Lost vertices in or near the image (by the homography) are re-predicted from the
        # vertices valid now (the first guess above also trusted frame-to-frame tracks that
        # may follow an occluder); those far outside keep that guess.
        out = np.where(valid[:, None], pos, guess)
        redo = np.flatnonzero(~valid & near)
        if redo.size:
            out[redo] = self._predict(pos, valid, H, rows=redo)[0]
        score = np.where(anchored, ncc_ref, ncc_coast)
        conf = np.clip((score - cfg.ncc_min) / (1.0 - cfg.ncc_min), 0.0, 1.0)
        conf *= np.where(anchored, np.exp(-((fb / cfg.fb_max_px) ** 2)), 0.5)
        conf = np.where(valid, conf, 0.0)

        # 7. Without the frame-to-frame step, the homography for the next frame is fitted on
        #    the accepted measurements (outliers are gone).
        if not cfg.frame_to_frame and valid.sum() >= 8:
            H_new, _ = cv2.findHomography(uv0[valid], out[valid], 0)
            if H_new is not None and np.isfinite(H_new).all() and abs(H_new[2, 2]) > 1e-12:
                self._H = H_new / H_new[2, 2]
        self._vel = np.where((valid & was)[:, None], out - self._uv, 0.0)
        self._uv = out
        self._valid = valid
        self._prev_gray = gray
        self._ncc_prev = np.where(valid, np.where(anchored, ncc_ref, ncc_coast), 1.0)
        self.last_diagnostics = {
            "fb_px": fb,
            "ncc": ncc_ref,
            "ncc_ff": ncc_ff,
            "anchored": anchored,
            "coasting": coasting & valid,
            "ncc_coast": ncc_coast,
            "coherence_resid_px": resid,
            "area_ratio": det / area_ref,
            "neighbours_used": cnt,
            "inside": inside,
            "jump_px": jump,
            "streak": self._streak.copy(),
            "lone": lone,
        }
        return TrackResult(out.copy(), valid.copy(), conf, self._ids.copy(), _index(frame))

    def _frame_to_frame(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pyramidal LK previous -> current of the valid vertices.

        Returns positions (N, 2) (NaN where not tracked) and ok (N,).
        """
        cfg = self.config
        n = self._ids.size
        p = np.full((n, 2), np.nan)
        ok = np.zeros(n, bool)
        iv = np.flatnonzero(self._valid)
        if iv.size == 0:
            return p, ok
        p0 = self._uv[iv]
        # Constant-velocity start: the image motion of the last frame, repeated.
        p_init = (p0 + self._vel[iv]).astype(np.float32).reshape(-1, 1, 2)
        p1, st, _ = cv2.calcOpticalFlowPyrLK(
            self._prev_gray,
            gray,
            p0.astype(np.float32).reshape(-1, 1, 2),
            p_init,
            winSize=(cfg.ff_win_px, cfg.ff_win_px),
            maxLevel=cfg.max_level,
            criteria=self._criteria,
            flags=cv2.OPTFLOW_USE_INITIAL_FLOW,
        )
        p1 = p1.reshape(-1, 2).astype(float)
        good = (st.ravel() == 1) & np.isfinite(p1).all(axis=1)
        p[iv[good]] = p1[good]
        ok[iv[good]] = True
        return p, ok

    def _predict(
        self,
        uv: np.ndarray,
        use: np.ndarray,
        H: np.ndarray,
        rows: np.ndarray | None = None,
        k_nearest: int = 6,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Predicted positions (L, 2) and local affine maps (L, 2, 2) of vertices ``rows``.

        From the mesh neighbours in ``use`` (local affine, leave-one-out); for vertices with
        fewer than 3 such neighbours (e.g. inside a lost cluster), from the ``k_nearest``
        vertices in ``use`` nearest in the reference image; failing that, the homography.
        ``rows`` (L,) indices, default every vertex.
        """
        uv0 = self._uv0
        if rows is None:
            pred, _, _, A = local_affine(uv0, uv, self._nbrs, use, return_A=True)
            rows = np.arange(uv0.shape[0])
        else:
            pred, _, _, A = local_affine(uv0, uv, self._nbrs[rows], use, return_A=True, rows=rows)
        miss = np.flatnonzero(~np.isfinite(pred).all(axis=1))
        iu = np.flatnonzero(use)
        if miss.size and iu.size >= 3:
            near = self._nearest_usable(rows[miss], use, min(k_nearest, iu.size))
            p2, _, _, A2 = local_affine(uv0, uv, near, use, return_A=True, rows=rows[miss])
            pred[miss], A[miss] = p2, A2
        still = ~np.isfinite(pred).all(axis=1)
        if still.any():
            pred[still] = apply_homography(H, uv0[rows[still]])
            A[still] = homography_jacobian(H, uv0[rows[still]])
        return pred, A

    def _nearest_usable(self, rows: np.ndarray, use: np.ndarray, k: int) -> np.ndarray:
        """(L, k) the k vertices in ``use`` nearest in the reference image to each of ``rows``
        (never the vertex itself nor one at the same reference pixel; -1 where fewer).

        From the lists of nearest vertices made at registration; rows whose list holds fewer
        than k usable ones are searched in a k-d tree of all usable vertices.
        """
        cand = self._near_list[rows]  # (L, M)
        ok = (cand >= 0) & use[np.maximum(cand, 0)]
        take = ok & (np.cumsum(ok, axis=1) <= k)
        full = take.sum(axis=1) == k
        near = np.full((rows.size, k), -1)
        near[full] = cand[full][take[full]].reshape(-1, k)
        short = np.flatnonzero(~full)
        if short.size:
            iu = np.flatnonzero(use)
            kq = min(k + 2, iu.size)
            dist, idx = cKDTree(self._uv0[iu]).query(self._uv0[rows[short]], k=kq)
            dist, idx = dist.reshape(short.size, kq), idx.reshape(short.size, kq)
            pos = dist > 0
            first = np.argsort(~pos, axis=1, kind="stable")[:, :k]
            near[short] = np.where(
                np.take_along_axis(pos, first, 1), iu[np.take_along_axis(idx, first, 1)], -1
            )
        return near

    def _refine_homography(
        self, gray: np.ndarray, guess: np.ndarray, H: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """LK from the reference image warped by the global homography H (OpenCV)."""
        cfg = self.config
        n = guess.shape[0]
        h, w = self._hw
        ref_w = cv2.warpPerspective(
            self._ref_gray, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        q = apply_homography(H, self._uv0)
        q32 = q.astype(np.float32).reshape(-1, 1, 2)
        flags = cv2.OPTFLOW_USE_INITIAL_FLOW
        r, st_f, _ = cv2.calcOpticalFlowPyrLK(
            ref_w,
            gray,
            q32,
            guess.astype(np.float32).reshape(-1, 1, 2),
            winSize=self._win,
            maxLevel=cfg.refine_level,
            criteria=self._criteria,
            flags=flags,
        )
        lk_ok = st_f.ravel() == 1
        if cfg.fb_check:
            qb, st_b, _ = cv2.calcOpticalFlowPyrLK(
                gray,
                ref_w,
                r,
                q32.copy(),
                winSize=self._win,
                maxLevel=0,
                criteria=self._criteria,
                flags=flags,
            )
            fb = np.linalg.norm(qb.reshape(-1, 2) - q, axis=1)
            lk_ok &= st_b.ravel() == 1
        else:
            fb = np.zeros(n)
        r = r.reshape(-1, 2).astype(float)
        finite = np.isfinite(r).all(axis=1) & np.isfinite(fb)
        r[~finite] = guess[~finite]
        lk_ok &= finite
        gray_f = gray.astype(np.float32)
        T_ref = sample_patches(ref_w.astype(np.float32), q, self._half)
        scores = ncc(T_ref, sample_patches(gray_f, r, self._half))
        return r, fb, scores, lk_ok, T_ref

    def _refine_affine(
        self, gray: np.ndarray, guess: np.ndarray, have: np.ndarray, H: np.ndarray, A: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """Per-vertex affine-warped reference templates, refined by inverse-compositional LK.

        The affine map of each vertex is fitted on its neighbours' guesses (reference ->
        current); without enough neighbours the homography's Jacobian is used. Returns the
        positions, the last LK step (px, small when converged), the template NCC, ok, the
        templates (N, p, p) and the mean and std (N,) of the matched image patches (NaN where
        none; they set the template gains next frame).
        """
        cfg = self.config
        uv0 = self._uv0
        A = A.copy()
        J = homography_jacobian(H, uv0)
        bad = det2(A) <= 1e-3 * np.abs(det2(J))  # degenerate or mirrored fits
        A[bad] = J[bad]
        # Templates are re-warped only where the affine map changed by more than
        # template_tol (see KLTConfig), and only for vertices whose search window touches
        # the image (the others are not refined).
        if self._tpl is None:
            self._tpl = affine_templates(self._ref_f32, uv0, A, cfg.win_px // 2)
            self._tpl_A = A.copy()
        else:
            h, w = self._hw
            near = inside_fraction(guess, cfg.win_px // 2 + cfg.search_px, w, h) > 0
            changed = np.abs(A - self._tpl_A).max(axis=(1, 2)) > cfg.template_tol
            redo = np.flatnonzero(changed & near)
            if redo.size:
                self._tpl[redo] = affine_templates(
                    self._ref_f32, uv0[redo], A[redo], cfg.win_px // 2
                )
                self._tpl_A[redo] = A[redo]
        tpl = self._tpl
        gray_f = gray.astype(np.float32)
        guess = guess.copy()
        lost = np.flatnonzero(~have & self._in_image(guess))
        if lost.size and cfg.search_px > 0:
            guess[lost] = search_templates(gray_f, tpl.T[lost], guess[lost], cfg.search_px)
        # The gain of a tracked vertex's template comes from its image patch last frame.
        known = (np.where(have, self._cur_mean, np.nan), np.where(have, self._cur_std, np.nan))
        r, step, scores, p_mean, p_std = refine_translation(
            gray_f,
            tpl,
            guess,
            iters=cfg.lk_iters_ref,
            step_eps_px=cfg.ref_eps_px,
            img_u8=gray,
            cur_stats=known,
        )
        finite = np.isfinite(r).all(axis=1) & np.isfinite(step)
        r[~finite] = guess[~finite]
        ok = finite & (step <= cfg.converge_px)
        step = np.where(finite, step, np.inf)
        return r, step, np.where(finite, scores, -1.0), ok, tpl.T, p_mean, p_std

    # --- helpers ----------------------------------------------------------------------------
    def _in_image(self, uv: np.ndarray) -> np.ndarray:
        h, w = self._hw
        b = self.config.border_px
        return (
            np.isfinite(uv).all(axis=1)
            & (uv[:, 0] >= b)
            & (uv[:, 0] <= w - 1 - b)
            & (uv[:, 1] >= b)
            & (uv[:, 1] <= h - 1 - b)
        )

    def _require(self) -> None:
        if not self._registered:
            raise RuntimeError("KLTTracker.update() called before register(frame, ids, uv0_px)")


def _nearest_lists(uv0: np.ndarray, m: int) -> np.ndarray:
    """(N, m) indices of each point's m nearest others (at a positive distance), -1 padded."""
    n = uv0.shape[0]
    kq = min(n, m + 4)
    dist, idx = cKDTree(uv0).query(uv0, k=kq)
    dist, idx = dist.reshape(n, kq), idx.reshape(n, kq)
    pos = dist > 0
    first = np.argsort(~pos, axis=1, kind="stable")[:, :m]
    out = np.where(np.take_along_axis(pos, first, 1), np.take_along_axis(idx, first, 1), -1)
    if out.shape[1] < m:
        out = np.concatenate([out, np.full((n, m - out.shape[1]), -1)], axis=1)
    return out


def _index(frame: Any) -> int:
    return int(getattr(frame, "index", -1))
