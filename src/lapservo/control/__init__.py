"""Controllers: classic IBVS, multi-primitive fusion, weights, ch. 5 weighted least squares.

Pure numpy. Errors are current minus desired (s - s*); twists are the camera's own velocity in its
OpenCV frame; the control law is ``v = -lambda L^+ (s - s*)`` (docs/method.md conventions).

One pseudo-inverse and rank rule everywhere (ViSP's): singular values ``<= RANK_RTOL * s_max``
(1e-6) are dropped by :func:`pinv` and do not count in :func:`matrix_rank`, in IBVS, fusion and
the ch. 5 weighted least squares alike (docs/method.md, "Hardened math").
"""

from lapservo.control.fusion import FusionResult, fuse_averaged, fuse_stacked
from lapservo.control.ibvs import (
    INTERACTION_MODES,
    RANK_RTOL,
    IBVSResult,
    ibvs_step,
    ibvs_twist,
    matrix_rank,
    pinv,
    rank_of_singular_values,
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
    "RANK_RTOL",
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
    "matrix_rank",
    "pinv",
    "rank_of_singular_values",
    "rcm_twist_basis",
    "roi_weights",
    "select_interaction",
    "thesis_weights",
    "uniform_weights",
    "weighted_ls_correction",
    "weighted_ls_correction_mesh",
    "weighted_ls_correction_points",
]
