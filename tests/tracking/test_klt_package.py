"""The KLT package's configuration section and opt-in diagnostics."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest
import synthetic as S

import lapservo.tracking.klt as klt
from lapservo.schema import ConfigError
from lapservo.tracking import KLTConfig, KLTTracker
from lapservo.tracking.klt import KLTDiagnostics


def test_every_config_field_is_declared_with_schema_metadata():
    for f in dataclasses.fields(KLTConfig):
        md = f.metadata
        assert md.get("doc"), f"{f.name} has no doc"
        if f.type in ("bool", bool):
            continue
        assert md.get("range") is not None or md.get("choices") is not None, f.name
        if md.get("range") is not None:
            lo, hi = md["range"]
            assert lo <= f.default <= hi, f.name
        else:
            assert f.default in md["choices"], f.name


@pytest.mark.parametrize(
    "kw, name",
    [
        ({"win_px": 8}, "win_px"),  # even: cross-field check
        ({"win_px": 3}, "win_px"),  # below the range
        ({"ff_win_px": 10}, "ff_win_px"),
        ({"patch_px": 12}, "patch_px"),
        ({"ncc_min": 1.5}, "ncc_min"),
        ({"reference": "projective"}, "reference"),
        ({"reference_width_px": 0}, "reference_width_px"),
        ({"frame_to_frame": "yes"}, "frame_to_frame"),
        ({"lk_iters": 2.5}, "lk_iters"),
        ({"fb_max_px": 0.0}, "fb_max_px"),
    ],
)
def test_config_errors_name_the_field(kw, name):
    with pytest.raises(ValueError, match=name):
        KLTConfig(**kw)


def test_config_from_dict_checks_keys_and_values():
    cfg = KLTConfig.from_dict({"win_px": 15, "reference": "homography", "border_px": 2})
    assert cfg.win_px == 15 and cfg.reference == "homography"
    assert isinstance(cfg.border_px, float)
    with pytest.raises(ConfigError, match="unknown key 'window'"):
        KLTConfig.from_dict({"window": 15})
    with pytest.raises(ConfigError, match="run.toml: .*win_px"):
        KLTConfig.from_dict({"win_px": 14}, src="run.toml")


def test_config_module_imports_no_opencv_or_mujoco():
    path = Path(klt.__file__).with_name("config.py")
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
    assert not names & {"cv2", "mujoco"}, names


def _run(cfg: KLTConfig, n_frames: int = 12):
    tex = S.texture(seed=4)
    pts, faces = S.grid_points(step=20)
    tr = KLTTracker(cfg)
    tr.register(S.frame(tex), np.arange(len(pts)), pts, faces)
    out = []
    for k in range(1, n_frames + 1):
        img, _ = S.paint_bar(S.warp(tex, S.breathing_map(k / 30.0, amp_px=6.0)), 10.0 * k)
        res = tr.update(S.frame(img, k))
        out.append((res, tr.last_diagnostics))
    return tr, out


@pytest.mark.parametrize("reference", ["affine", "homography"])
def test_diagnostics_are_opt_in_and_change_nothing(reference):
    _, off = _run(KLTConfig(reference=reference))
    tr, on = _run(KLTConfig(reference=reference, diagnostics=True))
    n = tr.vertex_ids.size
    for (a, d_off), (b, d) in zip(off, on, strict=True):
        assert d_off is None
        assert np.array_equal(a.uv_px, b.uv_px) and np.array_equal(a.valid, b.valid)
        assert np.array_equal(a.confidence, b.confidence)
        assert isinstance(d, KLTDiagnostics) and d.index == b.index
        for f in dataclasses.fields(d):
            if f.name != "index":
                assert getattr(d, f.name).shape == (n,), f.name
        assert not (d.coasting & ~b.valid).any()
        assert not (b.valid & ~d.anchored & ~d.coasting).any()  # valid: anchored or coasting
        with pytest.raises(dataclasses.FrozenInstanceError):
            d.ncc = None
    assert any(d.coasting.any() or (~d.anchored).any() for _, d in on)


def test_no_diagnostics_before_the_first_update():
    tr = KLTTracker(KLTConfig(diagnostics=True))
    assert tr.last_diagnostics is None
