"""Controllers: classic IBVS, multi-primitive fusion, weights, ch. 5 weighted least squares.

Pure numpy. Errors are current minus desired (s - s*); twists are the camera's own velocity in its
OpenCV frame; the control law is ``v = -lambda L^+ (s - s*)`` (docs/method.md conventions).
"""

from lapservo.control.fusion import FusionResult, fuse_averaged, fuse_stacked
from lapservo.control.ibvs import (
    INTERACTION_MODES,
    IBVSResult,
    ibvs_step,
    ibvs_twist,
    select_interaction,
)
from lapservo.control.weighted_ls import (
    RANK_CASES,
    LSCorrection,
    MeshWeightedLS,
    rcm_twist_basis,
    weighted_ls_correction,
    weighted_ls_correction_mesh,
    weighted_ls_correction_points,
)
from lapservo.control.weights import (
    combine_weights,
    deformation_ratio_weights,
    floor_weights,
    roi_weights,
    thesis_weights,
    uniform_weights,
)

__all__ = [
    "INTERACTION_MODES",
    "RANK_CASES",
    "FusionResult",
    "IBVSResult",
    "LSCorrection",
    "MeshWeightedLS",
    "combine_weights",
    "deformation_ratio_weights",
    "floor_weights",
    "fuse_averaged",
    "fuse_stacked",
    "ibvs_step",
    "ibvs_twist",
    "rcm_twist_basis",
    "roi_weights",
    "select_interaction",
    "thesis_weights",
    "uniform_weights",
    "weighted_ls_correction",
    "weighted_ls_correction_mesh",
    "weighted_ls_correction_points",
]
