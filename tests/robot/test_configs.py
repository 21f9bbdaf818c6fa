"""ArmConfig and IKConfig as configuration sections: schema fields, light imports, caps source."""

from __future__ import annotations

import subprocess
import sys

import pytest

from lapservo.ik import IKConfig
from lapservo.scene.arm import ArmConfig
from lapservo.scene.arm_config import ArmConfig as ArmConfigLight
from lapservo.schema import ConfigError, from_dict, walk_params
from lapservo.trocar import ScopeSpeedCaps


def test_config_modules_do_not_load_the_simulator():
    code = (
        "import sys\n"
        "from lapservo.scene.arm_config import ArmConfig\n"
        "from lapservo.ik import IKConfig\n"
        "ArmConfig(); IKConfig()\n"
        "print(sorted(m for m in ('mujoco', 'mink', 'dm_control') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_arm_config_is_reexported_and_has_a_kind():
    assert ArmConfig is ArmConfigLight
    assert ArmConfig().kind == "jaco" and ArmConfig(kind="free").kind == "free"
    assert next(iter(walk_params(ArmConfig)))[0] == "kind"
    with pytest.raises(ConfigError, match="kind"):
        ArmConfig(kind="ur5")


def test_every_field_has_a_doc():
    for cls in (ArmConfig, IKConfig):
        for key, f, _ in walk_params(cls):
            assert f.metadata.get("doc"), f"{cls.__name__}.{key} has no doc"


def test_sections_from_toml_tables_name_file_and_key():
    arm = from_dict(ArmConfig, {"scope_type": "0deg", "kp_large": 8000}, "s.toml", "arm")
    assert arm.scope_type == "0deg" and arm.kp_large == 8000.0
    with pytest.raises(ConfigError, match=r"s\.toml: key 'arm\.scope_length_m' = 0\.6"):
        from_dict(ArmConfig, {"scope_length_m": 0.6}, "s.toml", "arm")
    with pytest.raises(ConfigError, match=r"s\.toml: \[ik\] key 'joint_range_override'"):
        from_dict(IKConfig, {"joint_range_override": {"joint_7": [0.0, 1.0]}}, "s.toml", "ik")
    with pytest.raises(ConfigError, match=r"s\.toml: \[ik\] key 'insertion_range_m'"):
        from_dict(IKConfig, {"insertion_range_m": [0.1, 0.05]}, "s.toml", "ik")
    with pytest.raises(ConfigError, match=r"key 'ik\.rcm_cost' = 0\.0 is out of range"):
        from_dict(IKConfig, {"rcm_cost": 0.0}, "s.toml", "ik")
    ik = from_dict(IKConfig, {"insertion_range_m": [0.02, 0.1]}, "s.toml", "ik")
    assert ik.insertion_range_m == (0.02, 0.1)


def test_ik_speed_caps_come_from_the_trocar_module():
    caps = ScopeSpeedCaps()
    cfg = IKConfig()
    assert cfg.speed_caps == caps
    assert (cfg.pan_tilt_speed_max_deg_s, cfg.roll_speed_max_deg_s) == (20.0, 30.0)
    assert cfg.insertion_speed_max_m_s == 0.035
