"""Ch. 5 Algorithm 1 (weighted LS correction along a reference path)."""

import numpy as np
import pytest

from lapservo.replicate import ch5


@pytest.fixture(scope="module")
def bump():
    return ch5.bump_scene(), ch5.straight_path(0.4, 1.5, 5)


def test_rigid_translation_is_compensated_exactly(bump):
    scene, path = bump
    r = ch5.exp_rigid_translation(scene, path)
    assert r["max_position_error_m"] < 1e-9
    assert r["max_rotation_error_deg"] < 1e-7


def test_a47_weights_with_floor_keep_rigid_drift_observable(bump):
    """No deformation: eq. A.47 is zero everywhere; the floor still lets the camera follow."""
    scene, path = bump
    d = np.array([0.004, 0.002, -0.003])
    r = ch5.algorithm1(scene, path, "a47", V_current=scene.V + d)
    np.testing.assert_allclose(r["corrected"][:, :3, 3], path[:, :3, 3] + d, atol=1e-9)


def test_weight_4_on_hill_top_reduces_hill_top_error(bump):
    scene, path = bump
    r1 = ch5.algorithm1(scene, path, "uniform")
    r4 = ch5.algorithm1(scene, path, "roi4")
    assert r1["converged"].all() and r4["converged"].all()
    assert (r4["roi_after_px"] < r1["roi_after_px"]).all()
    assert (r1["roi_after_px"] < r1["roi_before_px"]).all()


def test_reference_jacobian_of_algorithm1_diverges_with_hill_weights(bump):
    """Documented difference: L fixed at gamma(s) (Algorithm 1 line 11) fails off-centre."""
    scene, path = bump
    r = ch5.algorithm1(scene, path, "roi4", jacobian="reference")
    assert r["diverged"].any() or not r["converged"].all()


def test_liver_graded_weights_reduce_region_error_and_converge_fast():
    scene = ch5.liver_scene("nonlinear", 2000)
    assert 1000 * np.linalg.norm(scene.V_def - scene.V, axis=1).max() == pytest.approx(22, abs=1)
    path = ch5.straight_path(ch5.LIVER_STRAIGHT_HALF_M, ch5.LIVER_HEIGHT_M, 5)
    r1 = ch5.algorithm1(scene, path, "uniform")
    r5 = ch5.algorithm1(scene, path, "graded")
    assert r5["iterations"].max() <= 10  # thesis: converges within ~10 iterations
    assert r5["roi_after_px"].mean() < r1["roi_after_px"].mean() < r1["roi_before_px"].mean()


def test_liver_linear_deformation_is_6mm_and_pins_posterior():
    scene = ch5.liver_scene("linear", 2000)
    disp = np.linalg.norm(scene.V_def - scene.V, axis=1)
    assert disp.max() == pytest.approx(0.006)
    from lapservo.scene.liver import generate_liver_mesh

    pinned = generate_liver_mesh(2000, seed=0).regions["posterior_inferior"]
    assert (disp[pinned] == 0).all()
