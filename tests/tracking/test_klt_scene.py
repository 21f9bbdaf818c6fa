"""KLT tracker on real rendered frames of the liver scene, against the ground-truth oracle."""

from __future__ import annotations

import numpy as np
import pytest
from scene_helpers import SceneRun

from lapservo.tracking import KLTTracker, OracleTracker, select_vertices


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
