"""Bad input, noise injection, vertex selection and neighbourhoods."""

from __future__ import annotations

import numpy as np
import pytest
import synthetic as S

from lapservo.geometry import grid_mesh
from lapservo.tracking import (
    KLTTracker,
    NoiseConfig,
    NoisyTracker,
    TrackResult,
    farthest_point_subset,
    inject_noise,
)
from lapservo.tracking.neighbours import tracked_neighbours, voronoi_neighbours


@pytest.fixture(scope="module")
def tex():
    return S.texture(seed=1)


def _registered(tex):
    pts, faces = S.grid_points(step=32)
    tr = KLTTracker()
    tr.register(S.frame(tex), np.arange(len(pts)), pts, faces)
    return tr, pts, faces


def test_bad_images_give_clear_errors(tex):
    tr, _, _ = _registered(tex)
    with pytest.raises(ValueError, match="empty"):
        tr.update(S.frame(np.zeros((0, 0, 3), np.uint8)))
    with pytest.raises(TypeError, match="uint8"):
        tr.update(S.frame(tex.astype(np.float32)))
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        tr.update(S.frame(tex[..., 0]))
    with pytest.raises(ValueError, match="registered on 320x240"):
        tr.update(S.frame(np.zeros((480, 640, 3), np.uint8)))
    with pytest.raises(TypeError, match="numpy array"):
        tr.update(S.frame([[1, 2, 3]]))


def test_bad_registration_gives_clear_errors(tex):
    pts, faces = S.grid_points(step=32)
    n = len(pts)
    tr = KLTTracker()
    with pytest.raises(RuntimeError, match="before register"):
        tr.update(S.frame(tex))
    with pytest.raises(ValueError, match=r"vertex_ids not in the mesh .* \[999\]"):
        tr.register(S.frame(tex), np.r_[np.arange(n - 1), 999], pts, faces)
    with pytest.raises(ValueError, match=r"vertex_ids not in the mesh"):
        tr.register(S.frame(tex), np.arange(n), pts, faces, n_mesh_vertices=n - 1)
    with pytest.raises(ValueError, match="unique"):
        tr.register(S.frame(tex), np.zeros(n, int), pts, faces)
    with pytest.raises(ValueError, match="integers"):
        tr.register(S.frame(tex), np.arange(n) + 0.5, pts, faces)
    with pytest.raises(ValueError, match=r"uv0_px must have shape"):
        tr.register(S.frame(tex), np.arange(n), pts[:-1], faces)
    with pytest.raises(ValueError, match="non-finite"):
        bad = pts.copy()
        bad[3] = np.nan
        tr.register(S.frame(tex), np.arange(n), bad, faces)
    with pytest.raises(ValueError, match="mesh_faces must have shape"):
        tr.register(S.frame(tex), np.arange(n), pts, faces[:, :2])
    with pytest.raises(ValueError, match="empty"):
        tr.register(S.frame(np.zeros((0, 5, 3), np.uint8)), np.arange(n), pts, faces)


def test_track_result_checks_shapes():
    with pytest.raises(ValueError, match="uv_px"):
        TrackResult(np.zeros((3, 3)), np.ones(3, bool), np.ones(3), np.arange(3))


def test_noise_statistics_and_determinism():
    n = 20000
    res = TrackResult(np.zeros((n, 2)), np.ones(n, bool), np.ones(n), np.arange(n))
    cfg = NoiseConfig(sigma_px=0.7, dropout_prob=0.1, outlier_prob=0.02, outlier_px=12.0, seed=4)
    a = inject_noise(res, cfg, np.random.default_rng(cfg.seed))
    b = inject_noise(res, cfg, np.random.default_rng(cfg.seed))
    np.testing.assert_array_equal(a.uv_px, b.uv_px)
    np.testing.assert_array_equal(a.valid, b.valid)
    assert a.valid.mean() == pytest.approx(0.9, abs=0.01)
    assert (a.confidence[~a.valid] == 0).all()
    d = np.linalg.norm(a.uv_px, axis=1)
    assert (d > 8.0).mean() == pytest.approx(0.02, abs=0.005)
    core = a.uv_px[d < 8.0]
    assert core.std(axis=0) == pytest.approx([0.7, 0.7], rel=0.05)
    # Invalid points are untouched.
    res2 = TrackResult(np.zeros((4, 2)), np.zeros(4, bool), np.zeros(4), np.arange(4))
    c = inject_noise(res2, cfg, np.random.default_rng(0))
    assert (c.uv_px == 0).all() and not c.valid.any()
    with pytest.raises(ValueError, match="dropout_prob"):
        NoiseConfig(dropout_prob=1.5)
    with pytest.raises(ValueError, match="sigma_px"):
        NoiseConfig(sigma_px=-1.0)


def test_noisy_tracker_wraps_klt(tex):
    pts, faces = S.grid_points(step=24)
    tr = NoisyTracker(KLTTracker(), NoiseConfig(sigma_px=0.5, seed=2))
    tr.register(S.frame(tex), np.arange(len(pts)), pts, faces)
    errs = [np.linalg.norm(tr.update(S.frame(tex, k)).uv_px - pts, axis=1) for k in range(5)]
    rms = np.sqrt(np.mean(np.concatenate(errs) ** 2))
    assert rms == pytest.approx(0.5 * np.sqrt(2), rel=0.15)


def test_farthest_point_subset_is_well_spread():
    rng = np.random.default_rng(0)
    uv = rng.uniform(0, [320, 240], size=(3000, 2))
    sel = farthest_point_subset(uv, 100, start_px=np.array([160.0, 120.0]))
    assert len(np.unique(sel)) == 100
    d = np.linalg.norm(uv[sel, None] - uv[None, sel], axis=2)
    np.fill_diagonal(d, np.inf)
    rnd = rng.choice(3000, 100, replace=False)
    d_r = np.linalg.norm(uv[rnd, None] - uv[None, rnd], axis=2)
    np.fill_diagonal(d_r, np.inf)
    # A regular packing of 100 points in 320x240 is ~28 px apart; FPS gets close, random not.
    assert d.min() > 18.0
    assert d.min() > 4 * d_r.min()
    np.testing.assert_array_equal(sel, farthest_point_subset(uv, 100, np.array([160.0, 120.0])))
    assert len(farthest_point_subset(uv[:5], 10)) == 5


def test_voronoi_neighbours_on_a_grid_mesh():
    V, F = grid_mesh(9, 1.0)  # 9x9 vertices, row-major
    # Track every other vertex: a 5x5 sub-grid.
    ij = [(i, j) for i in range(0, 9, 2) for j in range(0, 9, 2)]
    ids = np.array([i * 9 + j for i, j in ij])
    nb = voronoi_neighbours(ids, F)
    k_centre = ij.index((4, 4))
    expect = {ij.index(p) for p in [(2, 4), (6, 4), (4, 2), (4, 6)]}
    assert expect <= nb[k_centre]
    # No neighbour is more than one sub-grid step (diagonal included) away.
    for k, s in enumerate(nb):
        for m in s:
            assert max(abs(ij[k][0] - ij[m][0]), abs(ij[k][1] - ij[m][1])) <= 2
    table = tracked_neighbours(ids, V[ids, :2] * 100.0, F)
    assert ((table >= 0).sum(axis=1) >= 3).all()
    assert not (table == np.arange(len(ids))[:, None]).any()


def test_delaunay_neighbours_without_faces():
    pts, _ = S.grid_points(step=40)
    table = tracked_neighbours(np.arange(len(pts)), pts, None)
    assert ((table >= 0).sum(axis=1) >= 3).all()
    used = table >= 0
    d = np.linalg.norm(pts[np.where(used, table, 0)] - pts[:, None], axis=2)[used]
    assert d.max() <= 2 * 40 + 1e-6  # no long-range links (border slivers span 2 steps)


def test_oracle_visibility_backfacing_and_depth_occlusion():
    from types import SimpleNamespace

    from lapservo.camera import PinholeCamera
    from lapservo.geometry import look_at
    from lapservo.tracking import OracleTracker

    V, F = grid_mesh(11, 0.05)  # 5 cm square in z = 0, faces counter-clockwise from +z
    cam = PinholeCamera(320, 240, 45.0)
    T = look_at(np.array([0.0, 0.0, 0.1]), np.zeros(3), up=(0.0, 1.0, 0.0))
    depth = np.full((240, 320), 0.1, np.float32)
    frame = SimpleNamespace(T_world_cam=T, camera=cam, depth_m=depth, index=0)
    ids = np.arange(len(V))
    oracle = OracleTracker(lambda: V, surface_offset_m=0.001)
    res = oracle.register(frame, ids, None, F)
    assert res.valid.all() and (res.confidence == 1.0).all()
    # The projected point is the surface point 1 mm in front along +z (towards the camera).
    from lapservo.camera import world_to_camera

    uv_surf = cam.project(world_to_camera(T, V + [0.0, 0.0, 0.001]))
    np.testing.assert_allclose(res.uv_px, uv_surf, atol=1e-9)
    # Something 5 cm in front of the left half hides those vertices.
    depth_occ = depth.copy()
    depth_occ[:, :160] = 0.05
    res = oracle.update(SimpleNamespace(T_world_cam=T, camera=cam, depth_m=depth_occ, index=1))
    left = res.uv_px[:, 0] < 159
    assert not res.valid[left].any() and res.valid[res.uv_px[:, 0] > 161].all()
    # Flipped faces: the surface faces away from the camera.
    flipped = OracleTracker(lambda: V, surface_offset_m=0.001)
    assert not flipped.register(frame, ids, None, F[:, ::-1]).valid.any()


def test_klt_homography_mode_tracks_breathing():
    from lapservo.tracking import KLTConfig

    tex = S.texture(seed=5)
    pts, faces = S.grid_points(step=20)
    tr = KLTTracker(KLTConfig(reference="homography"))
    tr.register(S.frame(tex), np.arange(len(pts)), pts, faces)
    errs, vf = [], []
    for k in range(1, 46):
        g = S.breathing_map(k / 30.0, amp_px=6.0)
        res = tr.update(S.frame(S.warp(tex, g), k))
        errs.append(np.linalg.norm(res.uv_px - S.forward(g, pts), axis=1)[res.valid])
        vf.append(res.valid.mean())
    err = np.concatenate(errs)
    assert np.median(err) < 0.5 and np.percentile(err, 95) < 2.0 and np.mean(vf) > 0.95


def test_inside_fraction_counts_patch_pixels_in_the_image():
    from lapservo.tracking.klt import inside_fraction

    rng = np.random.default_rng(3)
    uv = rng.uniform(-12, 60, (200, 2))
    uv[:3] = [[np.nan, 5.0], [10.0, 10.0], [-6.0, -6.0]]
    half, w, h = 5, 50, 40
    o = np.arange(-half, half + 1)
    for c, f in zip(uv, inside_fraction(uv, half, w, h), strict=True):
        if not np.isfinite(c).all():
            assert f == 0.0
            continue
        pu, pv = c[0] + o[None, :], c[1] + o[:, None]
        brute = ((pu >= 0) & (pu <= w - 1) & (pv >= 0) & (pv <= h - 1)).mean()
        assert f == pytest.approx(brute)


@pytest.mark.parametrize("n_points", [150, 700])  # 700 > one 320x240 atlas: two batches
def test_opencv_template_lk_matches_numpy_lk_under_gain_change(tex, n_points):
    """lk_from_templates + the numpy polish find a known shift despite gain and offset, as
    well as the all-numpy inverse-compositional LK does."""
    import cv2

    from lapservo.tracking.klt import affine_templates, refine_translation, to_gray

    ref = to_gray(tex).astype(np.float32)
    shift = np.array([1.37, -0.62])  # current(x) = 1.3 * ref(x - shift) - 20
    M = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
    cur = cv2.warpAffine(ref, M, (320, 240), flags=cv2.INTER_LINEAR) * 1.3 - 20.0
    cur_u8 = np.clip(np.rint(cur), 0, 255).astype(np.uint8)
    rng = np.random.default_rng(0)
    uv0 = rng.uniform(20, [300, 220], (n_points, 2))
    tpl = affine_templates(ref, uv0, np.tile(np.eye(2), (n_points, 1, 1)), 5)
    # Guesses as good as the tracker's (frame-to-frame LK, or an integer template search).
    guess = uv0 + shift + rng.uniform(-0.5, 0.5, uv0.shape)
    out = {}
    for use_cv in (True, False):
        kw = {"img_u8": cur_u8} if use_cv else {}
        uv, step, score, _, _ = refine_translation(cur_u8.astype(np.float32), tpl, guess, 10, **kw)
        err = np.linalg.norm(uv - (uv0 + shift), axis=1)
        ok = step <= 0.1
        # The floor (~0.04 px) is warpAffine's 1/32 px interpolation grid, not the tracker.
        assert ok.mean() > 0.98
        assert np.median(err[ok]) < 0.06 and np.percentile(err[ok], 95) < 0.2
        assert np.median(score[ok]) > 0.98
        out[use_cv] = uv
    assert np.median(np.linalg.norm(out[True] - out[False], axis=1)) < 0.02
