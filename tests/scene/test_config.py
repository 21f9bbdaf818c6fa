"""Scene TOML -> typed config: the shipped scenes load; bad input names file and key."""

from pathlib import Path

import pytest

from lapservo.config import (
    ConfigError,
    LiverSection,
    SceneConfig,
    load_scene_config,
    load_section,
)

SCENES = Path(__file__).resolve().parents[2] / "scenes"


@pytest.mark.parametrize("name", ["breathing", "retraction", "combined", "free_camera"])
def test_shipped_scenes_load(name):
    cfg = load_scene_config(SCENES / f"{name}.toml")
    assert isinstance(cfg, SceneConfig) and cfg.name == name
    assert isinstance(cfg.liver, LiverSection)
    assert cfg.liver.target_vertices <= 2000  # coarse default for CI


def test_combined_values_typed():
    cfg = load_scene_config(SCENES / "combined.toml")
    assert cfg.breathing.enabled and cfg.retraction.enabled
    assert cfg.retraction.depth_m == pytest.approx(0.022)
    assert cfg.forces[0].force_n == (0.0, 0.0, -0.5)
    assert isinstance(cfg.liver.cellcount, tuple)


def _write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text, key, what",
    [
        ("[liver]\nyoung = 5000.0\n", "liver.young", "unknown key"),
        ("[liver]\nyoung_pa = 'soft'\n", "liver.young_pa", "must be a number"),
        ("[liver]\nyoung_pa = 1e9\n", "liver.young_pa", "out of range"),
        ("[liver]\ntarget_vertices = 1.5\n", "liver.target_vertices", "integer"),
        ("[liver]\ncellcount = [4, 3]\n", "liver.cellcount", "3 elements"),
        ("[arm]\nkind = 'ur5'\n", "arm.kind", "choose one of"),
        ("[retraction]\nregion = 'spleen'\n", "retraction.region", "not a liver region"),
        ("[liver]\nsource = 'nope.obj'\n", "liver.source", "file not found"),
        ("[breathing]\nenabled = 1\n", "breathing.enabled", "true or false"),
        ("bogus = 3\n", "bogus", "unknown key"),
        ("[[forces]]\nregion = 'left_lobe'\nstart_s = 2.0\nend_s = 1.0\n", "forces[0].end_s",
         ">= start_s"),
    ],
)
def test_bad_values_name_file_and_key(tmp_path, text, key, what):
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_scene_config(p)
    msg = str(e.value)
    assert str(p) in msg and key in msg and what in msg


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_scene_config(tmp_path / "absent.toml")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_scene_config(_write(tmp_path, "[liver\n"))


def test_other_sections_are_left_to_their_owners(tmp_path):
    from dataclasses import dataclass

    p = _write(tmp_path, "[controller]\ngain = 0.5\n[breathing]\nenabled = true\n")
    cfg = load_scene_config(p)
    assert cfg.breathing.enabled

    @dataclass(frozen=True)
    class Controller:
        gain: float = 1.0

    assert load_section(p, "controller", Controller).gain == 0.5
    assert load_section(p, "tracker", Controller).gain == 1.0
    with pytest.raises(ConfigError, match="missing section"):
        load_section(p, "tracker", Controller, required=True)
