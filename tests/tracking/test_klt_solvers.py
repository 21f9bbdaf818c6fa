"""The KLT tracker's solvers on exact synthetic data: the affine re-fit, the lone-vertex
coherence check and the image windows handed to OpenCV's LK."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import synthetic as S

from lapservo.geometry import grid_mesh
from lapservo.tracking.klt.coherence import NeighbourModel, coherence_check
from lapservo.tracking.klt.image import roi_around
from lapservo.tracking.klt.lk import refine_affine
from lapservo.tracking.klt.templates import affine_templates
from lapservo.tracking.neighbours import tracked_neighbours


@pytest.fixture(scope="module")
def gray():
    return cv2.cvtColor(S.texture(seed=5), cv2.COLOR_RGB2GRAY).astype(np.float32)


def _affine_view(img, A, t, x0):
    """``img`` moved by x -> A (x - x0) + x0 + t, and the map itself."""
    Ainv = np.linalg.inv(A)
    M = np.hstack([Ainv, (x0 - Ainv @ (x0 + t))[:, None]])
    h, w = img.shape
    out = cv2.warpAffine(img, M, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    return out, lambda p: (p - x0) @ A.T + x0 + t


def test_affine_refit_recovers_shape_position_and_ignores_gain(gray):
    rng = np.random.default_rng(0)
    A = np.array([[1.2, 0.15], [-0.1, 0.85]])  # stretch and shear a translation LK cannot follow
    x0 = np.array([160.0, 120.0])
    cur, move = _affine_view(gray, A, np.array([2.3, -1.6]), x0)
    cur = 0.8 * cur + 20.0  # the scope's light: gain and offset
    uv0 = x0 + rng.uniform(-60, 60, (40, 2))
    truth = move(uv0)
    tpl = affine_templates(gray, uv0, np.tile(np.eye(2), (40, 1, 1)), 5)  # unknown shape
    start = truth + rng.uniform(-1.5, 1.5, (40, 2))
    c, M, step, score, _, std = refine_affine(cur, tpl, np.arange(40), start, 20, 0.01)
    err = np.linalg.norm(c - truth, axis=1)
    assert np.median(err) < 0.05 and np.percentile(err, 90) < 0.1
    assert np.median(np.abs(M - A).max(axis=(1, 2))) < 0.05  # M @ I: the new template map
    assert np.median(score) > 0.98 and np.all(np.isfinite(std))
    assert np.median(step) < 0.01
    # Elsewhere in the image the same templates never reach the tracker's NCC threshold.
    wrong = rng.uniform([30, 30], [290, 210], (40, 2))
    far = np.linalg.norm(wrong - truth, axis=1) > 15
    _, _, _, sc_w, _, _ = refine_affine(cur, tpl, np.arange(40), wrong, 10, 0.05)
    assert (sc_w[far] < 0.9).all()


def _bump_scene(shift_px=0.0):
    """A grid whose centre is pushed 8 px to the right by a local bump (the homography, the
    identity, is off there by far more than twice the coherence tolerance); the vertex at
    the centre has no candidate among its mesh neighbours (a lost cluster's rim)."""
    pts, faces = grid_mesh(13, 240.0)  # 20 px spacing
    pts = pts[:, :2] + 160.0
    c = pts.mean(axis=0)
    d2 = ((pts - c) ** 2).sum(axis=1)
    pos = pts + np.outer(8.0 * np.exp(-d2 / (2 * 40.0**2)), [1.0, 0.0])
    i = int(np.argmin(d2))
    pos[i, 0] += shift_px
    ids = np.arange(len(pts))
    nbrs = tracked_neighbours(ids, pts, faces, max_neighbours=8)
    cand = np.ones(len(pts), bool)
    cand[nbrs[i][nbrs[i] >= 0]] = False
    return pts, pos, nbrs, cand, i


@pytest.mark.parametrize("shift_px, coherent", [(0.0, True), (6.0, False)])
def test_lone_vertex_is_judged_by_its_nearest_candidates(shift_px, coherent):
    uv0, pos, nbrs, cand, i = _bump_scene(shift_px)
    coh = coherence_check(uv0, pos, nbrs, cand, np.eye(3), 2.0, model=NeighbourModel(uv0, nbrs))
    assert coh.lone[i]
    assert bool(coh.coherent[i]) is coherent
    # The homography alone refuses it (the bump is 8 px, twice the tolerance 4 px).
    assert not coherence_check(uv0, pos, nbrs, cand, np.eye(3), 2.0).coherent[i]


def test_roi_holds_the_points_with_margin_and_is_pyramid_aligned():
    pts = np.array([[100.3, 50.2], [180.9, 121.7], [np.nan, 3.0]])
    u0, v0, u1, v1 = roi_around(pts, 10.0, 320, 240, align=4)
    assert u0 % 4 == 0 and v0 % 4 == 0
    assert u0 <= 90.3 and v0 <= 40.2 and u1 >= 191.9 and v1 >= 132.7
    assert (u1 - u0) * (v1 - v0) < 0.5 * 320 * 240
    assert roi_around(pts, 500.0, 320, 240) == (0, 0, 320, 240)  # clipped
    assert roi_around(np.full((2, 2), np.nan), 5.0, 320, 240) == (0, 0, 320, 240)


def test_lk_on_the_roi_gives_the_full_image_tracks(gray):
    rng = np.random.default_rng(1)
    prev = np.clip(gray, 0, 255).astype(np.uint8)
    A = np.array([[1.02, 0.01], [0.0, 0.99]])
    cur_f, move = _affine_view(gray, A, np.array([3.0, 2.0]), np.array([160.0, 120.0]))
    cur = np.clip(cur_f, 0, 255).astype(np.uint8)
    p0 = rng.uniform([100, 80], [220, 160], (30, 2)).astype(np.float32)
    init = (p0 + [2.0, 1.0]).astype(np.float32)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 10, 0.03)
    kw = dict(winSize=(9, 9), maxLevel=1, criteria=crit, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    col = lambda a: np.ascontiguousarray(a, np.float32).reshape(-1, 1, 2)  # noqa: E731
    full, st_f, _ = cv2.calcOpticalFlowPyrLK(prev, cur, col(p0), col(init), **kw)
    u0, v0, u1, v1 = roi_around(np.concatenate([p0, init]), (9 + 4) * 2, 320, 240, align=2)
    o = np.array([u0, v0], np.float32)
    part, st_p, _ = cv2.calcOpticalFlowPyrLK(
        prev[v0:v1, u0:u1], cur[v0:v1, u0:u1], col(p0 - o), col(init - o), **kw
    )
    assert (st_f == 1).all() and (st_p == 1).all()
    # Same up to float rounding of the shifted coordinates, which can end the iterations a step
    # earlier or later: within the stopping step (0.03 px), mostly far closer.
    diff = np.abs(part.reshape(-1, 2) + o - full.reshape(-1, 2))
    assert diff.max() < 0.03 and np.median(diff) < 1e-3
    assert np.abs(full.reshape(-1, 2) - move(p0)).max() < 0.2
