"""KLT tracker on real rendered frames of the liver scene, against the ground-truth oracle."""

from __future__ import annotations

import numpy as np
import pytest
from scene_helpers import SceneRun

from lapservo.tracking import KLTConfig, KLTTracker, OracleTracker, select_vertices


def _register(run: SceneRun, count: int = 150):
    sc = run.scene
    f0 = run.render()
    ids, uv0 = select_vertices(
        sc.liver_surface_vertices_world(), sc.liver.faces, f0, count, sc.liver_surface_offset_m
    )
    klt = KLTTracker()
    klt.register(f0, ids, uv0, sc.liver.faces)
    oracle = OracleTracker(sc.liver_surface_vertices_world, sc.liver_surface_offset_m)
    oracle.register(f0, ids, uv0, sc.liver.faces)
    hidden = OracleTracker(
        sc.liver_surface_vertices_world, sc.liver_surface_offset_m, use_depth=False
    )
    hidden.register(f0, ids, uv0, sc.liver.faces)
    return f0, ids, uv0, klt, oracle, hidden


@pytest.fixture(scope="module")
def static_run():
    return SceneRun(breathing=False)


def test_selection_and_oracle_agree_on_the_reference(static_run):
    f0, ids, uv0, _, oracle, _ = _register(static_run)
    assert 100 <= len(ids) <= 150
    gt = oracle.update(f0)
    assert gt.valid.all()
    np.testing.assert_allclose(gt.uv_px, uv0, atol=1e-9)
    d = np.linalg.norm(uv0[:, None] - uv0[None], axis=2)
    np.fill_diagonal(d, np.inf)
    assert d.min() > 3.0  # no two on top of each other


def test_static_scene_stays_within_0p2_px(static_run):
    _, _, _, klt, oracle, _ = _register(static_run)
    for _ in range(15):
        f = static_run.advance()
        res, gt = klt.update(f), oracle.update(f)
        assert (res.valid | ~gt.valid).mean() > 0.97
        err = np.linalg.norm(res.uv_px - gt.uv_px, axis=1)[res.valid]
        assert err.max() < 0.2


def test_instrument_occlusion_flags_then_recovers(static_run):
    run = static_run
    _, _, _, klt, oracle, nodepth = _register(run)
    n_hidden = n_flagged = 0
    errs = []
    # Sweep the instrument across the view (60 mm ahead of the scope), then take it away.
    for lat in np.linspace(-0.045, 0.045, 46):
        run.instrument_at(float(lat))
        f = run.advance()
        res, gt, gt_nd = klt.update(f), oracle.update(f), nodepth.update(f)
        hidden = gt_nd.valid & ~gt.valid
        n_hidden += int(hidden.sum())
        n_flagged += int((hidden & ~res.valid).sum())
        errs.append(np.linalg.norm(res.uv_px - gt.uv_px, axis=1)[res.valid])
    run.probe_T = None
    run.instrument_at(0.5)  # far out of view
    for _ in range(6):
        f = run.advance()
        res, gt = klt.update(f), oracle.update(f)
    err = np.concatenate(errs)
    assert n_hidden > 300, "the instrument should hide many vertex-frames"
    assert n_flagged / n_hidden > 0.97
    # Valid points were never followed into the instrument.
    assert np.percentile(err, 99) < 1.0 and (err > 3.0).mean() < 0.002
    # All come back once it has gone.
    assert (res.valid & gt.valid).sum() >= 0.97 * gt.valid.sum()
    err_back = np.linalg.norm(res.uv_px - gt.uv_px, axis=1)[res.valid]
    assert err_back.max() < 0.5


@pytest.mark.slow
def test_breathing_and_moving_camera_within_goals():
    run = SceneRun(breathing=True, circle_m=0.01, circle_s=8.0)
    _, _, _, klt, oracle, _ = _register(run)
    errs, n_vis, n_vis_valid = [], 0, 0
    for _ in range(75):
        f = run.advance()
        res, gt = klt.update(f), oracle.update(f)
        errs.append(np.linalg.norm(res.uv_px - gt.uv_px, axis=1)[res.valid])
        n_vis += int(gt.valid.sum())
        n_vis_valid += int((gt.valid & res.valid).sum())
    err = np.concatenate(errs)
    assert np.median(err) < 0.5
    assert np.percentile(err, 95) < 2.0
    assert (err > 3.0).mean() < 0.01
    assert n_vis_valid / n_vis >= 0.95


def test_ids_not_in_the_liver_mesh(static_run):
    sc = static_run.scene
    f0 = static_run.render()
    n = sc.liver.n_vertices
    with pytest.raises(ValueError, match=f"not in the mesh .*{n}"):
        KLTTracker().register(
            f0, np.array([0, n]), np.zeros((2, 2)), sc.liver.faces, n_mesh_vertices=n
        )
    oracle = OracleTracker(sc.liver_surface_vertices_world, sc.liver_surface_offset_m)
    with pytest.raises(ValueError, match="not in the mesh"):
        oracle.register(f0, np.array([n + 5]), None, sc.liver.faces)


@pytest.fixture(scope="module")
def dimple_640():
    """640x480 frames of the combined scene while the probe pushes its 22 mm dimple (ramp
    1 s, hold 1 s) with breathing and the camera circling: the part of the benchmark where
    the vertices are lost. The benchmark's liver (20k vertices) and 300 tracked vertices."""
    run = SceneRun(
        breathing=True,
        liver_vertices=20000,
        width=640,
        height=480,
        circle_m=0.01,
        circle_s=8.0,
        retraction={"start_s": 0.0, "ramp_s": 1.0, "hold_s": 1.0, "release_s": 1.0},
    )
    f0, ids, uv0, _, oracle, nodepth = _register(run, count=300)
    frames, truth = [], []
    for _ in range(60):
        f = run.advance()
        gt, gt_nd = oracle.update(f), nodepth.update(f)
        frames.append(f)
        truth.append((gt, gt_nd.valid & ~gt.valid))
    return run.scene, f0, ids, uv0, frames, truth


def _score(dimple, cfg):
    sc, f0, ids, uv0, frames, truth = dimple
    klt = KLTTracker(cfg)
    klt.register(f0, ids, uv0, sc.liver.faces)
    errs, n_vis, n_vis_valid, hidden_valid, n_hidden = [], 0, 0, 0, 0
    for f, (gt, hidden) in zip(frames, truth, strict=True):
        res = klt.update(f)
        errs.append(np.linalg.norm(res.uv_px - gt.uv_px, axis=1)[res.valid])
        n_vis += int(gt.valid.sum())
        n_vis_valid += int((gt.valid & res.valid).sum())
        n_hidden += int(hidden.sum())
        hidden_valid += int((hidden & res.valid).sum())
    return np.concatenate(errs), n_vis_valid / n_vis, n_hidden, hidden_valid


@pytest.mark.slow
def test_retraction_dimple_at_640x480_stays_tracked_and_accurate(dimple_640):
    err, valid, n_hidden, hidden_valid = _score(dimple_640, KLTConfig())
    # The hardest 2 s of the benchmark (the whole 20 s run reaches >= 97 %): in the dimple the
    # neighbours' affine maps are off, and the affine re-fit of the templates keeps them.
    assert valid >= 0.955
    assert np.median(err) < 0.1 and np.percentile(err, 95) < 2.0
    assert (err > 3.0).mean() < 0.01
    assert n_hidden > 100 and hidden_valid == 0  # the paddle hides vertices; none reported
    # Without the re-fit clearly fewer stay valid, at the same accuracy.
    err0, valid0, _, hidden_valid0 = _score(dimple_640, KLTConfig(affine_fit_iters=0))
    assert valid0 <= valid - 0.01
    assert np.median(err) < np.median(err0) + 0.01 and hidden_valid0 == 0
