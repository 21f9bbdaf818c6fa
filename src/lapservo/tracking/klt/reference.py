"""Drift control: every vertex is re-found against its reference appearance each frame.

- :class:`AffineReference` (``reference="affine"``): each vertex's reference patch, warped by
  its local affine map (a cached :class:`~lapservo.tracking.klt.templates.Templates` bank,
  re-warped where the map changed), is searched for around lost vertices' predictions and
  refined by :func:`~lapservo.tracking.klt.lk.refine_translation`.
- :func:`match_homography` (``reference="homography"``): OpenCV LK from the reference image
  warped by the global homography, with an optional forward-backward check.

Both return a :class:`Match`.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from lapservo.tracking.klt.config import KLTConfig
from lapservo.tracking.klt.geometry import apply_homography, det2, homography_jacobian
from lapservo.tracking.klt.image import (
    in_image,
    inside_fraction,
    ncc,
    sample_patches,
    search_templates,
)
from lapservo.tracking.klt.lk import polish_translation, refine_affine, refine_translation
from lapservo.tracking.klt.templates import Templates, affine_templates


class Match(NamedTuple):
    """Reference match of every vertex, (N,) rows."""

    uv: np.ndarray  #: (N, 2) matched positions (the guess where the match failed)
    fb: np.ndarray  #: (N,) forward-backward error (homography) or last LK step (affine), px
    ncc: np.ndarray  #: (N,) NCC of reference template and current patch
    ok: np.ndarray  #: (N,) the LK converged
    T_ref: np.ndarray  #: (N, p, p) the reference templates as seen in the current view
    mean: np.ndarray  #: (N,) mean of the matched image patch (NaN where none)
    std: np.ndarray  #: (N,) its standard deviation (NaN where none)
    A: np.ndarray | None = None  #: (N, 2, 2) affine maps of the templates matched (affine mode)
    refit: np.ndarray | None = None  #: (N,) the map was re-fitted in the image this frame


class AffineReference:
    """Per-vertex affine-warped reference templates, refined by inverse-compositional LK.

    Args:
        ref_f32: (H, W) float32 reference image.
        uv0: (N, 2) reference pixels of the vertices.
        cfg: the tracker's configuration.
    """

    def __init__(self, ref_f32: np.ndarray, uv0: np.ndarray, cfg: KLTConfig) -> None:
        self.ref_f32 = ref_f32
        self.uv0 = uv0
        self.cfg = cfg
        self.tpl: Templates | None = None
        self.tpl_A = np.zeros((uv0.shape[0], 2, 2))

    def match(
        self,
        gray: np.ndarray,
        guess: np.ndarray,
        have: np.ndarray,
        H: np.ndarray,
        A: np.ndarray,
        known: tuple[np.ndarray, np.ndarray],
        gray_f: np.ndarray | None = None,
    ) -> Match:
        """Match every vertex in ``gray`` (H, W) uint8, from ``guess`` (N, 2).

        ``have`` (N,): vertices tracked frame to frame (the others are searched for first);
        ``A`` (N, 2, 2): local affine maps reference -> current (degenerate or mirrored ones
        are replaced by the Jacobian of the homography ``H``); ``known``: mean and std (N,) of
        the current patches where known from last frame (NaN elsewhere; they set the
        template gains); ``gray_f``: ``gray`` as float32 if already converted. ``fb`` of the
        result is the last LK step (small when converged).
        """
        cfg = self.cfg
        tpl = self._templates(guess, H, A)
        if gray_f is None:
            gray_f = gray.astype(np.float32)
        guess = guess.copy()
        h, w = gray.shape
        lost = np.flatnonzero(~have & in_image(guess, w, h, cfg.border_px))
        if lost.size and cfg.search_px > 0:
            guess[lost] = search_templates(gray_f, tpl.T[lost], guess[lost], cfg.search_px)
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
        scores = np.where(finite, scores, -1.0)
        step = np.where(finite, step, np.inf)
        refit = np.zeros(r.shape[0], bool)
        if cfg.affine_fit_iters > 0:
            # Where the NCC fell short but not far: a wrong template shape lowers the NCC; an
            # occluder or a wrong place leave nothing to re-fit (far below), and a patch that
            # matches but does not converge (weak texture) has no shape error to correct.
            fail = (scores < cfg.ncc_min) & (scores >= cfg.affine_fit_ncc_min)
            refit = self._refit_shapes(
                gray_f, np.flatnonzero(fail), r, step, scores, p_mean, p_std
            )
        ok = np.isfinite(step) & (step <= cfg.converge_px)
        return Match(r, step, scores, ok, tpl.T, p_mean, p_std, self.tpl_A.copy(), refit)

    def _refit_shapes(
        self,
        gray_f: np.ndarray,
        idx: np.ndarray,
        r: np.ndarray,
        step: np.ndarray,
        scores: np.ndarray,
        p_mean: np.ndarray,
        p_std: np.ndarray,
    ) -> np.ndarray:
        """Affine re-fit of the vertices ``idx`` whose translation match fell short (NCC
        below ``ncc_min`` but at least ``affine_fit_ncc_min``), in place on the match arrays
        ``r``, ``step``, ``scores``, ``p_mean``, ``p_std`` (N,) and the template bank.

        Where the neighbours' local affine map is off (strong local deformation, neighbours
        lost), the template does not look like the current view even at the right place. The
        patch's shape is then fitted in the image (:func:`refine_affine`, from the translation
        result; a fit whose NCC is still below halfway from ``affine_fit_ncc_min`` to
        ``ncc_min`` after 3 steps, or below ``ncc_min`` after 5, is abandoned: those that end
        well are there by then; so is one whose shape goes beyond ``affine_fit_max``); where it converges with NCC >= ``ncc_min`` and
        changes the template's map by at most ``affine_fit_max`` (entries of ``M - I``), the
        template is re-warped with the new map ``M @ A`` and the translation refinement rerun
        with it (the same measurement model as every other vertex). Returns (N,) which vertices were re-fitted (that
        refinement passing: converged, NCC >= ``ncc_min``).
        """
        cfg = self.cfg
        refit = np.zeros(r.shape[0], bool)
        h, w = gray_f.shape
        half = cfg.win_px // 2
        idx = idx[inside_fraction(r[idx], half + 1, w, h) >= 1.0]
        if idx.size == 0:
            return refit
        floor = 0.5 * (cfg.affine_fit_ncc_min + cfg.ncc_min)
        c, M, st, sc, _, _ = refine_affine(
            gray_f,
            self.tpl,
            idx,
            r[idx],
            cfg.affine_fit_iters,
            cfg.ref_eps_px,
            ((3, floor), (5, cfg.ncc_min)),
            cfg.affine_fit_max,
        )
        dev = np.abs(M - np.eye(2)).max(axis=(1, 2))
        good = (
            (st <= cfg.converge_px)
            & (sc >= cfg.ncc_min)
            & (dev <= cfg.affine_fit_max)
            & (inside_fraction(c, half + 1, w, h) >= 1.0)
        )
        sel = idx[good]
        if sel.size == 0:
            return refit
        A_new = M[good] @ self.tpl_A[sel]
        self.tpl[sel] = affine_templates(self.ref_f32, self.uv0[sel], A_new, half)
        self.tpl_A[sel] = A_new
        uv, st2, sc2, m2, s2 = polish_translation(gray_f, self.tpl, sel, c[good], 3, cfg.ref_eps_px)
        r[sel], step[sel], scores[sel], p_mean[sel], p_std[sel] = uv, st2, sc2, m2, s2
        # Re-fitted: where the translation refinement with the new template then passes.
        refit[sel] = (st2 <= cfg.converge_px) & (sc2 >= cfg.ncc_min)
        return refit

    def _templates(self, guess: np.ndarray, H: np.ndarray, A: np.ndarray) -> Templates:
        """The template bank for maps ``A``: re-warped only where the map changed by more than
        ``template_tol``, and only for vertices whose search window touches the image (the
        others are not refined)."""
        cfg = self.cfg
        uv0 = self.uv0
        A = A.copy()
        J = homography_jacobian(H, uv0)
        bad = det2(A) <= 1e-3 * np.abs(det2(J))  # degenerate or mirrored fits
        A[bad] = J[bad]
        half = cfg.win_px // 2
        if self.tpl is None:
            self.tpl = affine_templates(self.ref_f32, uv0, A, half)
            self.tpl_A = A.copy()
            return self.tpl
        h, w = self.ref_f32.shape
        near = inside_fraction(guess, half + cfg.search_px, w, h) > 0
        changed = np.abs(A - self.tpl_A).max(axis=(1, 2)) > cfg.template_tol
        redo = np.flatnonzero(changed & near)
        if redo.size:
            self.tpl[redo] = affine_templates(self.ref_f32, uv0[redo], A[redo], half)
            self.tpl_A[redo] = A[redo]
        return self.tpl


def match_homography(
    ref_gray: np.ndarray,
    gray: np.ndarray,
    uv0: np.ndarray,
    guess: np.ndarray,
    H: np.ndarray,
    cfg: KLTConfig,
    gray_f: np.ndarray | None = None,
) -> Match:
    """LK (OpenCV) of every vertex from the reference image ``ref_gray`` warped by the global
    homography ``H`` into ``gray``, from ``guess`` (N, 2); forward-backward check with
    ``cfg.fb_check``; ``gray_f``: ``gray`` as float32 if already converted. No patch
    statistics (mean, std NaN)."""
    n = guess.shape[0]
    h, w = gray.shape
    win = (cfg.win_px, cfg.win_px)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, cfg.lk_iters, cfg.lk_eps)
    ref_w = cv2.warpPerspective(
        ref_gray, H, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    q = apply_homography(H, uv0)
    q32 = q.astype(np.float32).reshape(-1, 1, 2)
    flags = cv2.OPTFLOW_USE_INITIAL_FLOW
    r, st_f, _ = cv2.calcOpticalFlowPyrLK(
        ref_w,
        gray,
        q32,
        guess.astype(np.float32).reshape(-1, 1, 2),
        winSize=win,
        maxLevel=cfg.refine_level,
        criteria=criteria,
        flags=flags,
    )
    lk_ok = st_f.ravel() == 1
    if cfg.fb_check:
        qb, st_b, _ = cv2.calcOpticalFlowPyrLK(
            gray, ref_w, r, q32.copy(), winSize=win, maxLevel=0, criteria=criteria, flags=flags
        )
        fb = np.linalg.norm(qb.reshape(-1, 2) - q, axis=1)
        lk_ok &= st_b.ravel() == 1
    else:
        fb = np.zeros(n)
    r = r.reshape(-1, 2).astype(float)
    finite = np.isfinite(r).all(axis=1) & np.isfinite(fb)
    r[~finite] = guess[~finite]
    lk_ok &= finite
    half = cfg.patch_px // 2
    T_ref = sample_patches(ref_w.astype(np.float32), q, half)
    if gray_f is None:
        gray_f = gray.astype(np.float32)
    scores = ncc(T_ref, sample_patches(gray_f, r, half))
    none = np.full(n, np.nan)
    return Match(r, fb, scores, lk_ok, T_ref, none, none)
