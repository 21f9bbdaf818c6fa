"""KLT tracker on procedural images warped by known motion fields (exact ground truth)."""

from __future__ import annotations

import numpy as np
import pytest
import synthetic as S

from lapservo.tracking import KLTConfig, KLTTracker
from lapservo.tracking.klt import local_affine


@pytest.fixture(scope="module")
def tex():
    return S.texture(seed=3)


@pytest.fixture(scope="module")
def grid():
    return S.grid_points(step=16)


def _track(tex, pts, faces, maps, cfg=None, paint=None):
    tr = KLTTracker(cfg)
    tr.register(S.frame(tex), np.arange(len(pts)), pts, faces)
    out = []
    for k, g in enumerate(maps, start=1):
        img = S.warp(tex, g)
        extra = None
        if paint is not None:
            img, extra = paint(img, k)
        res = tr.update(S.frame(img, k))
        out.append((res, S.forward(g, pts), extra))
    return tr, out


def test_static_image_stays_put(tex, grid):
    pts, faces = grid
    ident = lambda x, y: (x, y)  # noqa: E731
    _, out = _track(tex, pts, faces, [ident] * 20)
    for res, gt, _ in out:
        assert res.valid.all()
        assert np.abs(res.uv_px - gt).max() < 0.05
        assert (res.confidence > 0.9).all()


def test_breathing_motion_within_goals(tex, grid):
    pts, faces = grid
    maps = [S.breathing_map(k / 30.0, amp_px=8.0) for k in range(1, 91)]
    _, out = _track(tex, pts, faces, maps)
    err = np.concatenate([np.linalg.norm(r.uv_px - gt, axis=1)[r.valid] for r, gt, _ in out])
    valid_frac = np.mean([r.valid.mean() for r, _, _ in out])
    assert np.median(err) < 0.5
    assert np.percentile(err, 95) < 2.0
    assert (err > 3.0).mean() < 0.01
    assert valid_frac >= 0.95


@pytest.mark.parametrize(
    "cfg",
    [KLTConfig(frame_to_frame=False), KLTConfig(reference="homography")],
    ids=["no-frame-to-frame", "homography-reference"],
)
def test_cheaper_modes_track_breathing(tex, grid, cfg):
    """The documented cheaper settings still track the breathing motion within the goals."""
    pts, faces = grid
    maps = [S.breathing_map(k / 30.0, amp_px=8.0) for k in range(1, 61)]
    _, out = _track(tex, pts, faces, maps, cfg=cfg)
    err = np.concatenate([np.linalg.norm(r.uv_px - gt, axis=1)[r.valid] for r, gt, _ in out])
    assert np.median(err) < 0.5 and (err > 3.0).mean() < 0.01
    assert np.mean([r.valid.mean() for r, _, _ in out]) >= 0.9


def test_same_input_gives_the_same_output(tex, grid):
    """Deterministic: two trackers on the same frames agree bit for bit (robust homography
    fits included)."""
    pts, faces = grid
    maps = [S.breathing_map(k / 30.0, amp_px=8.0) for k in range(1, 31)]
    paint = lambda img, k: S.paint_bar(img, x0_px=-40.0 + 6.0 * k, width_px=30.0)  # noqa: E731
    runs = [_track(tex, pts, faces, maps, paint=paint)[1] for _ in range(2)]
    for (a, _, _), (b, _, _) in zip(*runs, strict=True):
        assert np.array_equal(a.uv_px, b.uv_px) and np.array_equal(a.valid, b.valid)
        assert np.array_equal(a.confidence, b.confidence)


@pytest.mark.slow
def test_no_drift_over_a_long_run(tex, grid):
    """Periodic motion for 20 s at 30 Hz: the error at the end is as small as at the start."""
    pts, faces = grid
    maps = [S.breathing_map(k / 30.0, amp_px=10.0, freq_hz=0.25) for k in range(1, 601)]
    _, out = _track(tex, pts, faces, maps)
    last = [np.linalg.norm(r.uv_px - gt, axis=1)[r.valid] for r, gt, _ in out[-30:]]
    assert np.mean([r.valid.mean() for r, _, _ in out[-30:]]) > 0.98
    assert np.max(np.concatenate(last)) < 0.3


def test_occluder_invalidates_then_recovers(tex, grid):
    pts, faces = grid
    n_frames = 150
    maps = [S.breathing_map(k / 30.0, amp_px=5.0) for k in range(1, n_frames + 1)]

    def paint(img, k):
        return S.paint_bar(img, x0_px=-40.0 + 3.0 * k, width_px=30.0)

    _, out = _track(tex, pts, faces, maps, paint=paint)
    ever_covered = np.zeros(len(pts), bool)
    n_hidden = n_flagged = 0
    for res, gt, covered in out:
        c = covered(gt)
        ever_covered |= c
        err = np.linalg.norm(res.uv_px - gt, axis=1)
        # Never follow a vertex into the occluder: valid points stay right, and no vertex
        # 3 px or more under the shaft is valid. (Right at the edge, the tracker may still
        # see the vertex's patch and report it, a pixel or two off.)
        assert err[res.valid].max() < 3.0
        assert not (res.valid & covered(gt, inset_px=3.0)).any()
        n_hidden += int(c.sum())
        n_flagged += int((c & ~res.valid).sum())
        # Lost vertices are predicted from their neighbours, a few pixels at most off.
        assert err.max() < 4.0
    assert n_flagged / n_hidden > 0.97
    assert ever_covered.sum() > 40
    final, gt, _ = out[-1]
    assert final.valid.all(), "occluded vertices were not re-acquired after the bar left"
    assert np.abs(final.uv_px - gt).max() < 0.2


def test_leaving_and_reentering_the_image(tex, grid):
    pts, faces = grid

    def shift(dx):
        return lambda x, y: (x - dx, y)

    # Slide right by 60 px (points near the right border leave), then back.
    dxs = list(np.linspace(0, 60, 31)[1:]) + list(np.linspace(60, 0, 31)[1:]) + [0.0] * 5
    _, out = _track(tex, pts, faces, [shift(d) for d in dxs])
    res_far, gt_far, _ = out[29]
    outside = gt_far[:, 0] > 320 - 1 - 4.0
    assert outside.sum() > 10
    assert not res_far.valid[outside].any()
    err = np.linalg.norm(res_far.uv_px - gt_far, axis=1)
    assert err[res_far.valid].max() < 0.3
    final, gt, _ = out[-1]
    assert final.valid.all()
    assert np.abs(final.uv_px - gt).max() < 0.2


def test_foreshortened_region_is_flagged(tex, grid):
    """A band squeezed to 15% of its width (surface turning away) is reported invalid."""
    pts, faces = grid

    def squeeze(s):
        def g(x, y):
            # Columns 200..260 shrink to 200..200+60*s; the rest of the image shifts left.
            inside = 200 + (x - 200) / s
            x_src = np.where(x < 200, x, np.where(x < 200 + 60 * s, inside, x + 60 * (1 - s)))
            return x_src, y

        return g

    scales = list(np.linspace(1.0, 0.15, 40)[1:]) + [0.15] * 5
    _, out = _track(tex, pts, faces, [squeeze(s) for s in scales])
    res, gt, _ = out[-1]
    band = (pts[:, 0] > 205) & (pts[:, 0] < 255)
    assert band.sum() >= 6
    assert res.valid[band].mean() < 0.2
    # Left of the fold the motion is rigid. (Right of it, within ~2 grid steps, the global
    # homography that aligns the reference appearance misfits this discontinuous field and
    # some vertices are conservatively dropped: see docs/tracking.md.)
    away = pts[:, 0] < 180
    assert res.valid[away].mean() > 0.95


def test_local_affine_predicts_affine_motion_exactly():
    rng = np.random.default_rng(0)
    uv0 = rng.uniform(0, 300, size=(40, 2))
    A = np.array([[1.1, 0.2], [-0.1, 0.9]])
    b = np.array([5.0, -3.0])
    uv = uv0 @ A.T + b
    nbrs = np.array([np.argsort(np.linalg.norm(uv0 - p, axis=1))[1:7] for p in uv0])
    use = np.ones(40, bool)
    uv_bad = uv.copy()
    uv_bad[7] += [6.0, 0.0]  # one outlier: its own fit excludes it, so it shows a 6 px residual
    pred, det, count = local_affine(uv0, uv_bad, nbrs, use & (np.arange(40) != 7))
    assert np.allclose(pred[7], uv[7], atol=1e-2)
    np.testing.assert_allclose(det[7], np.linalg.det(A), rtol=1e-3)
    assert np.linalg.norm(uv_bad[7] - pred[7]) == pytest.approx(6.0, abs=1e-2)
    assert (count <= 6).all()


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="win_px"):
        KLTConfig(win_px=8)
    with pytest.raises(ValueError, match="ncc_min"):
        KLTConfig(ncc_min=1.5)
    with pytest.raises(ValueError, match="reference_width_px"):
        KLTConfig(reference_width_px=0)
    with pytest.raises(ValueError, match="unknown key 'window'"):
        KLTConfig.from_dict({"window": 15})
