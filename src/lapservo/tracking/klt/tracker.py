"""The markerless vertex tracker :class:`KLTTracker`: pyramidal Lucas-Kanade on the liver
texture, with mesh checks. The per-frame stages (``update``) are described in the package
docstring (:mod:`lapservo.tracking.klt`) and in docs/tracking.md."""

from __future__ import annotations

from typing import Any, NamedTuple

import cv2
import numpy as np

from lapservo.tracking.base import TrackResult, check_registration, frame_rgb
from lapservo.tracking.klt.coherence import Coherence, NeighbourModel, coherence_check
from lapservo.tracking.klt.config import KLTConfig
from lapservo.tracking.klt.diagnostics import KLTDiagnostics
from lapservo.tracking.klt.flow import lk_previous
from lapservo.tracking.klt.geometry import (
    apply_homography,
    homography_area_ratio,
    homography_jacobian,
)
from lapservo.tracking.klt.image import (
    in_image,
    inside_fraction,
    ncc,
    sample_patches,
    to_gray,
)
from lapservo.tracking.klt.reference import AffineReference, Match, match_homography
from lapservo.tracking.neighbours import tracked_neighbours


class _Prediction(NamedTuple):
    """Where each vertex is expected this frame, before the reference match."""

    p_ff: np.ndarray  # (N, 2) frame-to-frame track (NaN where none)
    ff_ok: np.ndarray  # (N,) tracked frame to frame by LK
    have: np.ndarray  # (N,) the guess comes from a track (else from the neighbours)
    guess: np.ndarray  # (N, 2) initial positions of the reference match
    near: np.ndarray  # (N,) in or near the image by the homography
    A: np.ndarray  # (N, 2, 2) local affine maps reference -> current for the templates


class _Coast(NamedTuple):
    coasting: np.ndarray  # (N,) valid on the frame-to-frame track alone
    ncc_ff: np.ndarray  # (N,) NCC previous vs current patch along the track (NaN: not needed)
    ncc_coast: np.ndarray  # (N,) NCC of the reference template at the track (-1: none)


class KLTTracker:
    """Image-based vertex tracker (see :mod:`lapservo.tracking.klt` for the algorithm).

    Args:
        config: :class:`KLTConfig`; defaults tuned on the 320x240 liver scenes. With
            ``config.diagnostics``, each :meth:`update` leaves a :class:`KLTDiagnostics` in
            :attr:`last_diagnostics` (None otherwise).
    """

    #: :meth:`update` reads nothing but its frame (``run.pipeline`` may call it on a thread of
    #: its own while the loop steps the scene)
    image_only = True

    def __init__(self, config: KLTConfig | None = None) -> None:
        self.config = config or KLTConfig()
        self._registered = False
        self.last_diagnostics: KLTDiagnostics | None = None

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
        n = ids.size
        self._hw = rgb.shape[:2]
        self._ids = ids
        self._uv0 = uv0
        self._ref_gray = to_gray(rgb)
        self._nbrs = tracked_neighbours(ids, uv0, faces, max_neighbours=cfg.max_neighbours)
        self._model = NeighbourModel(uv0, self._nbrs)
        self._affine = AffineReference(self._ref_gray.astype(np.float32), uv0, cfg)
        self._criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, cfg.lk_iters, cfg.lk_eps)
        self._prev_gray = self._ref_gray
        self._uv = uv0.copy()
        self._vel = np.zeros_like(uv0)  # px/frame, of vertices valid in the last two frames
        self._valid = self._in_image(uv0)
        self._streak = np.zeros(n, dtype=np.int64)
        self._coast_frames = np.zeros(n, dtype=np.int64)  # coasting run lengths
        self._A_prev = np.full((n, 2, 2), np.nan)
        self._A_img = np.zeros(n, bool)  # A_prev was fitted in the image (shape re-fit)
        self._cur_mean = np.full(n, np.nan)  # image patch statistics last frame
        self._cur_std = np.full(n, np.nan)
        self._ncc_prev = np.ones(n)
        self._H = np.eye(3)
        self._half = cfg.patch_px // 2
        self._registered = True
        self.last_diagnostics = None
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
        gray = to_gray(frame_rgb(frame, self._hw))
        gray_f = gray.astype(np.float32)  # one conversion per frame for every float sampler
        p_ff, ff_ok, have = self._frame_to_frame(gray)
        pr = self._predict(p_ff, ff_ok, have)
        m = self._refine(gray, gray_f, pr)
        anchored, jump = self._anchor(pr, m)
        co = self._coast(gray, gray_f, pr, m, anchored)
        pos = np.where(anchored[:, None], m.uv, np.where(co.coasting[:, None], pr.p_ff, pr.guess))
        inside = self._in_image(pos)
        coh, area_ratio, good = self._coherence(pos, (anchored | co.coasting) & inside, co)
        valid = self._accept(good, anchored, co.coasting, coh.A, m)
        out = self._place(pos, valid, pr)
        conf = self._confidence(valid, anchored, m, co)
        self._advance(gray, out, valid, anchored, m, co)
        if self.config.diagnostics:
            self.last_diagnostics = KLTDiagnostics(
                index=_index(frame),
                fb_px=m.fb,
                ncc=m.ncc,
                ncc_ff=co.ncc_ff,
                jump_px=jump,
                anchored=anchored,
                refit=m.refit if m.refit is not None else np.zeros_like(anchored),
                coasting=co.coasting & valid,
                ncc_coast=co.ncc_coast,
                inside=inside,
                coherence_resid_px=coh.resid,
                lone=coh.lone,
                area_ratio=area_ratio,
                neighbours_used=coh.count,
                streak=self._streak.copy(),
            )
        return TrackResult(out.copy(), valid.copy(), conf, self._ids.copy(), _index(frame))

    # --- stages of update() -----------------------------------------------------------------
    def _frame_to_frame(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stage 1: frame-to-frame LK of the valid vertices (or, with ``frame_to_frame`` off,
        their constant-velocity extrapolation), and the robust reference -> current homography
        fitted on the tracks. Returns the tracks (N, 2) (NaN where none), LK ok (N,) and which
        vertices have a track (N,)."""
        cfg = self.config
        if not cfg.frame_to_frame:
            p_ff, ff_ok = self._uv + self._vel, np.zeros(self._ids.size, bool)
            p_ff[~self._valid] = np.nan
            return p_ff, ff_ok, self._valid
        p_ff, ff_ok = self._lk_previous(gray)
        if ff_ok.sum() >= 8:
            H_ff, _ = cv2.findHomography(
                self._uv0[ff_ok], p_ff[ff_ok], cv2.USAC_FAST, cfg.ransac_px
            )
            if H_ff is not None and np.isfinite(H_ff).all() and abs(H_ff[2, 2]) > 1e-12:
                self._H = H_ff / H_ff[2, 2]
        return p_ff, ff_ok, ff_ok

    def _predict(self, p_ff: np.ndarray, ff_ok: np.ndarray, have: np.ndarray) -> _Prediction:
        """Stage 2: guesses and local affine maps of every vertex.

        Lost vertices: guess from tracked neighbours (local affine), else from the nearest
        tracked vertices or the homography. A vertex valid last frame and tracked now keeps
        the map fitted on its neighbours in last frame's coherence check, or the one fitted in
        the image (affine re-fit) if it was anchored with that. Vertices far outside
        the image (by the homography) take the homography's: no measurement can be made there
        and the local fits would be wasted.
        """
        cfg = self.config
        H, uv0 = self._H, self._uv0
        h, w = self._hw
        guess = np.where(have[:, None], p_ff, self._uv)
        pred_in = apply_homography(H, uv0)
        A_in = homography_jacobian(H, uv0)
        near = inside_fraction(pred_in, cfg.win_px + cfg.search_px, w, h) > 0
        keep_A = have & np.isfinite(self._A_prev).all(axis=(1, 2))
        A_in[keep_A] = self._A_prev[keep_A]
        self._A_img &= keep_A
        i_pred = np.flatnonzero(near & ~keep_A)
        if i_pred.size:
            pred_in[i_pred], A_in[i_pred] = self._model.predict(p_ff, have, H, rows=i_pred)
        lost_in = ~have
        guess[lost_in] = pred_in[lost_in]
        guess = np.clip(guess, -1e4, 1e4)
        return _Prediction(p_ff, ff_ok, have, guess, near, A_in)

    def _refine(self, gray: np.ndarray, gray_f: np.ndarray, pr: _Prediction) -> Match:
        """Stage 3 (drift control): re-find every vertex against its reference appearance."""
        if self.config.reference == "affine":
            # The gain of a tracked vertex's template comes from its image patch last frame.
            known = (
                np.where(pr.have, self._cur_mean, np.nan),
                np.where(pr.have, self._cur_std, np.nan),
            )
            return self._affine.match(gray, pr.guess, pr.have, self._H, pr.A, known, gray_f)
        return match_homography(
            self._ref_gray, gray, self._uv0, pr.guess, self._H, self.config, gray_f
        )

    def _anchor(self, pr: _Prediction, m: Match) -> tuple[np.ndarray, np.ndarray]:
        """Stage 4: reference matches that pass convergence / forward-backward, NCC and a
        bounded correction of the guess are "anchored". Returns them and the corrections."""
        cfg = self.config
        jump = np.linalg.norm(m.uv - pr.guess, axis=1)
        anchored = m.ok & (m.fb <= cfg.fb_max_px) & (m.ncc >= cfg.ncc_min)
        # Tracked vertices: the refinement corrects the frame-to-frame track by a little.
        # Lost ones: within the search window (affine) or near the prediction (homography).
        limit = np.where(
            pr.have,
            cfg.reacquire_max_px,
            cfg.search_px + cfg.reacquire_max_px
            if cfg.reference == "affine"
            else cfg.reacquire_max_px,
        )
        anchored &= jump <= limit
        return anchored, jump

    def _coast(
        self,
        gray: np.ndarray,
        gray_f: np.ndarray,
        pr: _Prediction,
        m: Match,
        anchored: np.ndarray,
    ) -> _Coast:
        """Stage 5: coasting. A valid vertex whose reference match fails (strong view change,
        specular highlight) keeps its frame-to-frame track while that track looks like the
        previous frame and the reference NCC there neither falls below ``coast_ncc_min`` nor
        drops fast (an occluder sliding over the patch), for at most ``max_coast_frames``
        (drift accumulates only meanwhile)."""
        cfg = self.config
        n = self._ids.size
        coasting = (
            cfg.frame_to_frame
            & self._valid
            & pr.ff_ok
            & ~anchored
            & (self._coast_frames < cfg.max_coast_frames)
        )
        # NCC of the frame-to-frame track (previous vs current patch), only where it decides.
        ncc_ff = np.full(n, np.nan)
        ic = np.flatnonzero(coasting)
        if ic.size:
            ncc_ff[ic] = ncc(
                sample_patches(self._prev_gray, self._uv[ic], self._half),
                sample_patches(gray, pr.p_ff[ic], self._half),
            )
        coasting &= ncc_ff >= cfg.ncc_min
        ncc_coast = np.full(n, -1.0)
        ic = np.flatnonzero(coasting)
        if ic.size:
            T_ref = m.T_ref
            ncc_coast[ic] = ncc(
                T_ref[ic],
                sample_patches(gray_f, pr.p_ff[ic], T_ref.shape[1] // 2),
            )
        coasting &= (ncc_coast >= cfg.coast_ncc_min) & (
            self._ncc_prev - ncc_coast <= cfg.coast_ncc_drop
        )
        return _Coast(coasting, ncc_ff, ncc_coast)

    def _coherence(
        self, pos: np.ndarray, cand: np.ndarray, co: _Coast
    ) -> tuple[Coherence, np.ndarray, np.ndarray]:
        """Stage 6: mesh coherence and foreshortening of the candidates ``cand`` at ``pos``.

        Returns the coherence fits, the local over the global area ratio (N,) and which
        candidates pass: coherent, not foreshortened, and a coasting vertex confirmed by
        enough valid neighbours.
        """
        cfg = self.config
        coh_px = cfg.coherence_max_px * self._hw[1] / cfg.reference_width_px
        coh = coherence_check(self._uv0, pos, self._nbrs, cand, self._H, coh_px, model=self._model)
        area_ratio = coh.det / homography_area_ratio(self._H, self._uv0)
        flat = area_ratio < cfg.min_area_ratio  # NaN -> False: cannot judge, keep
        good = cand & coh.coherent & ~flat & ~(co.coasting & ~np.isfinite(coh.resid))
        return coh, area_ratio, good

    def _accept(
        self,
        good: np.ndarray,
        anchored: np.ndarray,
        coasting: np.ndarray,
        A_fit: np.ndarray,
        m: Match,
    ) -> np.ndarray:
        """Stage 7: hysteresis. A lost vertex is valid again after ``reacquire_frames``
        consecutive good anchored frames. Updates the streak and coasting counters, the
        local affine maps kept for next frame's templates and the patch statistics kept for
        their gains. Returns the validity (N,)."""
        cfg = self.config
        self._streak = np.where(good & anchored, self._streak + 1, 0)
        valid = good & (self._valid | (self._streak >= cfg.reacquire_frames))
        self._coast_frames = np.where(valid & coasting, self._coast_frames + 1, 0)
        # A template map fitted in the image is kept while the vertex stays anchored with it
        # (the neighbours' fit was what failed); otherwise the neighbours' fit is carried.
        if m.refit is not None:
            self._A_img = valid & anchored & (m.refit | self._A_img)
            A_fit = np.where(self._A_img[:, None, None], m.A, A_fit)
        self._A_prev = np.where(valid[:, None, None], A_fit, np.nan)
        self._cur_mean = np.where(valid & anchored, m.mean, np.nan)
        self._cur_std = np.where(valid & anchored, m.std, np.nan)
        return valid

    def _place(self, pos: np.ndarray, valid: np.ndarray, pr: _Prediction) -> np.ndarray:
        """Stage 8: positions (N, 2): measurements where valid, predictions elsewhere.

        Lost vertices in or near the image (by the homography) are re-predicted from the
        vertices valid now (the first guess also trusted frame-to-frame tracks that may follow
        an occluder); those far outside keep that guess.
        """
        out = np.where(valid[:, None], pos, pr.guess)
        redo = np.flatnonzero(~valid & pr.near)
        if redo.size:
            out[redo] = self._model.predict(pos, valid, self._H, rows=redo)[0]
        return out

    def _confidence(
        self, valid: np.ndarray, anchored: np.ndarray, m: Match, co: _Coast
    ) -> np.ndarray:
        """(N,) confidence in [0, 1]: the NCC margin over ``ncc_min``, weighted by the
        forward-backward error (anchored) or halved (coasting); 0 where invalid."""
        cfg = self.config
        score = np.where(anchored, m.ncc, co.ncc_coast)
        conf = np.clip((score - cfg.ncc_min) / (1.0 - cfg.ncc_min), 0.0, 1.0)
        conf *= np.where(anchored, np.exp(-((m.fb / cfg.fb_max_px) ** 2)), 0.5)
        return np.where(valid, conf, 0.0)

    def _advance(
        self,
        gray: np.ndarray,
        out: np.ndarray,
        valid: np.ndarray,
        anchored: np.ndarray,
        m: Match,
        co: _Coast,
    ) -> None:
        """Stage 9: state for the next frame. Without the frame-to-frame step, the homography
        is fitted on the accepted measurements (outliers are gone)."""
        if not self.config.frame_to_frame and valid.sum() >= 8:
            H_new, _ = cv2.findHomography(self._uv0[valid], out[valid], 0)
            if H_new is not None and np.isfinite(H_new).all() and abs(H_new[2, 2]) > 1e-12:
                self._H = H_new / H_new[2, 2]
        self._vel = np.where((valid & self._valid)[:, None], out - self._uv, 0.0)
        self._uv = out
        self._valid = valid
        self._prev_gray = gray
        self._ncc_prev = np.where(valid, np.where(anchored, m.ncc, co.ncc_coast), 1.0)

    # --- helpers ----------------------------------------------------------------------------
    def _lk_previous(self, gray: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pyramidal LK previous -> current of the valid vertices (:func:`.flow.lk_previous`)."""
        return lk_previous(
            self._prev_gray, gray, self._uv, self._vel, self._valid, self.config, self._criteria
        )

    def _in_image(self, uv: np.ndarray) -> np.ndarray:
        h, w = self._hw
        return in_image(uv, w, h, self.config.border_px)

    def _require(self) -> None:
        if not self._registered:
            raise RuntimeError("KLTTracker.update() called before register(frame, ids, uv0_px)")


def _index(frame: Any) -> int:
    return int(getattr(frame, "index", -1))
