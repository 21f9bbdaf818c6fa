"""KLT coasting (stage 5): a vertex whose reference match fails keeps its frame-to-frame track
while that track is good, for at most ``max_coast_frames``; a bad frame-to-frame track drops it.

The scene: the procedural texture, still, slowly blended into another texture (40 % over 10
frames). The reference NCC then falls to about 0.8, under ``ncc_min`` (0.9), so most anchors
fail, but slowly (under ``coast_ncc_drop`` a frame) and stays above ``coast_ncc_min`` (0.5):
exactly the "strong view change" coasting is for. The true position of every vertex is where
it was registered.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import synthetic as S

from lapservo.tracking import KLTConfig, KLTTracker

N_FRAMES = 30


@pytest.fixture(scope="module")
def scene():
    return S.texture(seed=3), S.texture(seed=11), S.grid_points(step=16)


def _run(scene, cfg: KLTConfig, noise_from: int | None = None, noise_px: float = 10.0):
    """Per frame: (valid (N,), error (N,) px, coasting (N,)) of the tracker on the blend."""
    tex, tex2, (pts, faces) = scene
    tr = KLTTracker(dataclasses.replace(cfg, diagnostics=True))
    tr.register(S.frame(tex), np.arange(len(pts)), pts, faces)
    rng = np.random.default_rng(0)
    out = []
    for k in range(1, N_FRAMES + 1):
        a = min(0.4, 0.04 * k)
        img = (1.0 - a) * tex.astype(float) + a * tex2.astype(float)
        if noise_from is not None and k >= noise_from:  # fresh noise: frame-to-frame NCC falls
            img = img + rng.normal(0.0, noise_px, img.shape)
        res = tr.update(S.frame(np.clip(img, 0, 255).astype(np.uint8), k))
        err = np.linalg.norm(res.uv_px - pts, axis=1)
        out.append((res.valid.copy(), err, tr.last_diagnostics.coasting.copy()))
    return out


def _valid_fraction(out, frames) -> float:
    return float(np.mean([out[k][0].mean() for k in frames]))


def test_a_failed_reference_match_with_a_good_track_keeps_the_vertex(scene):
    late = range(15, N_FRAMES)
    coast = _run(scene, KLTConfig())
    off = _run(scene, KLTConfig(max_coast_frames=0))
    assert _valid_fraction(off, late) < 0.55  # the reference match alone loses about 6 in 10
    assert _valid_fraction(coast, late) > 0.75  # coasting keeps most of them
    n_coasting = np.mean([c.sum() for _, _, c in (coast[k] for k in late)])
    assert n_coasting > 0.2 * len(coast[0][0])
    for valid, err, coasting in coast:  # and where it keeps them, they are right
        assert err[valid].max() < 2.0
        assert not (coasting & ~valid).any()


def test_coasting_ends_after_max_coast_frames(scene):
    off = _run(scene, KLTConfig(max_coast_frames=0))
    short = _run(scene, KLTConfig(max_coast_frames=8))
    # 8 frames after the anchors started failing (frame ~5), the coasting vertices are dropped
    assert _valid_fraction(short, range(22, N_FRAMES)) < _valid_fraction(off, range(22, N_FRAMES)) + 0.05
    assert _valid_fraction(short, range(6, 10)) > _valid_fraction(off, range(6, 10)) + 0.05


def test_a_bad_frame_to_frame_track_drops_the_vertex(scene):
    good = _run(scene, KLTConfig())
    bad = _run(scene, KLTConfig(), noise_from=12)
    late = range(15, N_FRAMES)
    n_good = np.mean([good[k][2].sum() for k in late])
    n_bad = np.mean([bad[k][2].sum() for k in late])
    assert n_good > 20 and n_bad < 0.2 * n_good  # a noisy track does not coast
    err_valid = np.concatenate([err[valid] for valid, err, _ in bad])
    assert np.median(err_valid) < 1.0 and err_valid.max() < 4.0  # what stays valid is right
