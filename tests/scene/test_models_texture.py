"""models/ pieces compile on their own; the texture is rich enough for KLT; 12k liver builds."""

from dataclasses import replace
from pathlib import Path

import cv2
import mujoco
import numpy as np
import pytest

from lapservo.scene.texture import make_liver_texture

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.mark.parametrize("name", ["arena.xml", "liver_flex.xml"])
def test_model_pieces_compile_and_step(name):
    model = mujoco.MjModel.from_xml_path(str(MODELS / name))
    data = mujoco.MjData(model)
    for _ in range(100):
        mujoco.mj_step(model, data)
    assert np.isfinite(data.qpos).all()
    if name == "liver_flex.xml":
        assert model.nflex == 1 and model.flex_dim[0] == 3


def test_texture_deterministic_and_trackable():
    a = make_liver_texture(512, seed=1)
    assert a.shape == (512, 512, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, make_liver_texture(512, seed=1))
    assert not np.array_equal(a, make_liver_texture(512, seed=2))
    # reddish-brown on average
    mean = a.reshape(-1, 3).mean(axis=0)
    assert mean[0] > 1.5 * mean[1] and mean[0] > 1.5 * mean[2]
    # Shi-Tomasi corners everywhere: at least 40 in every 128x128 tile
    gray = cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)
    for i in range(0, 512, 128):
        for j in range(0, 512, 128):
            c = cv2.goodFeaturesToTrack(gray[i:i + 128, j:j + 128], 500, 0.01, 3)
            assert c is not None and len(c) >= 40
    with pytest.raises(ValueError, match="texture size"):
        make_liver_texture(10)


def test_the_kept_png_is_the_textures_and_is_kept_per_size_and_seed():
    from lapservo.scene.texture import liver_texture_png, texture_png_bytes

    png = liver_texture_png(256, 3)
    assert png == texture_png_bytes(make_liver_texture(256, seed=3))
    assert liver_texture_png(256, 3) is png  # built once per process
    assert liver_texture_png(256, 4) != png and liver_texture_png(128, 3) != png
    rgb = cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR),
                       cv2.COLOR_BGR2RGB)
    np.testing.assert_array_equal(rgb, make_liver_texture(256, seed=3))


def _umask() -> int:
    import os

    old = os.umask(0)
    os.umask(old)
    return old


def test_the_texture_is_kept_on_disk_for_later_processes_and_a_bad_file_is_never_used(
        tmp_path, monkeypatch):
    from lapservo.scene import texture as tx

    monkeypatch.setenv(tx.CACHE_ENV, str(tmp_path / "cache"))
    tx.liver_texture_png.cache_clear()
    drawn = tx.texture_png_bytes(make_liver_texture(128, seed=5))
    assert tx.liver_texture_png(128, 5) == drawn  # drawn, then written
    (kept,) = (tmp_path / "cache").glob("liver_texture_128_5_*.png")
    assert kept.read_bytes() == drawn and len(list((tmp_path / "cache").iterdir())) == 1
    assert kept.stat().st_mode & 0o777 == 0o666 & ~_umask()  # as open() creates files

    def no_drawing(*a, **k):
        raise AssertionError("drawn again")

    tx.liver_texture_png.cache_clear()  # a later process: read from disk, not drawn
    with monkeypatch.context() as m:
        m.setattr(tx, "make_liver_texture", no_drawing)
        assert tx.liver_texture_png(128, 5) == drawn
    # a damaged file (its bytes no longer match the digest in its name) is drawn again
    kept.write_bytes(drawn[:-1] + b"x")
    tx.liver_texture_png.cache_clear()
    assert tx.liver_texture_png(128, 5) == drawn
    # "off" keeps nothing; an unwritable folder costs only the drawing
    monkeypatch.setenv(tx.CACHE_ENV, "off")
    assert tx.cache_dir() is None
    tx.liver_texture_png.cache_clear()
    assert tx.liver_texture_png(64, 1) == tx.texture_png_bytes(make_liver_texture(64, seed=1))
    (tmp_path / "file").write_text("not a folder")
    monkeypatch.setenv(tx.CACHE_ENV, str(tmp_path / "file" / "sub"))
    tx.liver_texture_png.cache_clear()
    assert tx.liver_texture_png(64, 1) == tx.texture_png_bytes(make_liver_texture(64, seed=1))
    tx.liver_texture_png.cache_clear()


@pytest.mark.slow
def test_thesis_scale_12k_liver_builds_and_steps():
    from lapservo.config import ArmSection, LiverSection, SceneConfig
    from lapservo.scene import build_scene

    cfg = replace(SceneConfig(), arm=ArmSection(kind="free"),
                  liver=LiverSection(target_vertices=12226, texture_size=256))
    sc = build_scene(cfg)
    assert sc.liver.n_vertices == 12226
    np.testing.assert_allclose(sc.liver_surface_vertices_world(), sc.liver.vertices, atol=1e-6)
    for _ in range(100):
        sc.step()
    assert np.isfinite(sc.liver_surface_vertices_world()).all()
