"""The estimator plug-ins: names, import paths, classes, objects, 'none', configs and errors."""

from __future__ import annotations

import numpy as np
import pytest
from estimation_cases import CAMERA, frame, make_case

from lapservo.errors import (
    ConfigError,
    EstimatorOutputError,
    InputError,
    PluginError,
    ResetNeeded,
)
from lapservo.estimation import (
    BUILTIN_ESTIMATORS,
    ESTIMATORS,
    DeformConfig,
    DeformDepthEstimator,
    DeformEstimator,
    Estimator,
    EstimatorConfig,
    RestEstimator,
    RigidEstimator,
    SurfaceEstimate,
    check_estimate,
    make_estimator,
)
from lapservo.estimation.base import RestSurface
from lapservo.schema import from_dict


class MyEstimator:
    """A user's estimator: the rest surface shifted 1 mm along x."""

    def reset(self, rest, camera):
        self.V = rest.V_world_m + [0.001, 0.0, 0.0]

    def update(self, inp):
        M = len(self.V)
        return SurfaceEstimate(self.V, np.zeros(M), np.zeros((M, 2)), np.zeros(M, bool))


def test_builtins_are_registered_by_name():
    assert set(BUILTIN_ESTIMATORS) == set(ESTIMATORS.names())
    kinds = {"rest": RestEstimator, "rigid": RigidEstimator, "deform": DeformEstimator,
             "deform_depth": DeformDepthEstimator}
    for name, cls in kinds.items():
        est = make_estimator(name)
        assert type(est) is cls and est.name == name and isinstance(est, Estimator)


def test_none_means_no_estimator_stage():
    assert make_estimator("none") is None
    assert make_estimator(None, EstimatorConfig()) is None  # the default section's name


def test_import_path_class_and_object():
    assert type(make_estimator("test_registry:MyEstimator")) is MyEstimator
    assert type(make_estimator(MyEstimator)) is MyEstimator
    obj = MyEstimator()
    assert make_estimator(obj) is obj
    c = make_case("push")
    obj.reset(c.rest, CAMERA)
    assert np.allclose(obj.update(frame(c)).V_world_m[:, 0], c.rest.V_world_m[:, 0] + 0.001)


def test_unknown_names_and_paths_are_plugin_errors():
    with pytest.raises(PluginError, match="unknown estimator 'kalman'"):
        make_estimator("kalman")
    with pytest.raises(PluginError, match="cannot import module"):
        make_estimator("no_such_module_xyz:Est")


def test_the_section_reaches_the_built_in():
    sec = EstimatorConfig(name="deform", deform=DeformConfig(n_modes=7),
                          deform_depth=DeformConfig(n_modes=9))
    assert make_estimator(None, sec).cfg.n_modes == 7
    assert make_estimator("deform_depth", sec).cfg.n_modes == 9
    assert make_estimator("deform", DeformConfig(n_modes=5)).cfg.n_modes == 5
    with pytest.raises(ConfigError, match="estimator.rigid: expected an EstimatorConfig"):
        make_estimator("rigid", DeformConfig())


def test_config_keys_are_validated_with_the_key_named():
    with pytest.raises(ConfigError, match="n_modes"):
        DeformConfig(n_modes=-1)
    with pytest.raises(ConfigError, match="laplacian"):
        DeformConfig(laplacian="graph")
    with pytest.raises(ValueError, match="not an estimator"):
        EstimatorConfig(name="kalman")
    with pytest.raises(ConfigError, match=r"estimator\.deform\.amplitude_m"):
        from_dict(EstimatorConfig, {"deform": {"amplitude_m": -1.0}}, "scene.toml", "estimator")
    with pytest.raises(ConfigError, match="unknown key 'estimator.deform.modes'"):
        from_dict(EstimatorConfig, {"deform": {"modes": 3}}, "scene.toml", "estimator")
    sec = from_dict(EstimatorConfig, {"name": "deform_depth", "deform_depth": {"n_modes": 12}},
                    "scene.toml", "estimator")
    assert sec.deform_depth.n_modes == 12 and sec.deform.n_modes == DeformConfig().n_modes


def test_update_before_reset_and_bad_input_are_clear_errors():
    c = make_case("push")
    for name in BUILTIN_ESTIMATORS:
        with pytest.raises(ResetNeeded):
            make_estimator(name).update(frame(c))
    est = make_estimator("deform")
    est.reset(c.rest, CAMERA)
    from dataclasses import replace

    with pytest.raises(InputError, match="vertex_ids"):
        est.update(replace(frame(c), uv_px=np.zeros((3, 2))))
    with pytest.raises(InputError, match=r"in \[0, 1500\)"):
        est.update(replace(frame(c), vertex_ids=c.ids + 5000))
    with pytest.raises(InputError, match="RestSurface.faces"):
        RestSurface(c.rest.V_world_m, c.rest.faces + 10_000, c.rest.roi_mask)


def test_check_estimate_names_the_plugin():
    M = 10
    good = SurfaceEstimate(np.zeros((M, 3)), np.zeros(M), np.zeros((M, 2)), np.zeros(M, bool))
    assert check_estimate(good, M, "mine") is good
    bad = SurfaceEstimate(np.full((M, 3), np.nan), np.zeros(M), np.zeros((M, 2)), np.zeros(M, bool))
    with pytest.raises(EstimatorOutputError, match="estimator mine"):
        check_estimate(bad, M, "mine")
    with pytest.raises(EstimatorOutputError):
        check_estimate(good, M + 1, "mine")
