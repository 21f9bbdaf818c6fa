"""Controllers: classic IBVS, multi-primitive fusion, weights, ch. 5 weighted least squares.

Pure numpy. Errors are current minus desired (s - s*); twists are the camera's own velocity in its
OpenCV frame; the control law is ``v = -lambda L^+ (s - s*)`` (docs/method.md conventions).

One pseudo-inverse and rank rule everywhere (ViSP's): singular values ``<= RANK_RTOL * s_max``
(1e-6) are dropped by :func:`pinv` and do not count in :func:`matrix_rank`, in IBVS, fusion and
the ch. 5 weighted least squares alike (docs/method.md, "Hardened math").

The names load lazily on first use (PEP 562, :mod:`lapservo._lazy`).
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.control.fusion": ["FusionResult", "fuse_averaged", "fuse_stacked"],
    "lapservo.control.ibvs": [
        "IBVSResult", "INTERACTION_MODES", "RANK_RTOL", "ibvs_step", "ibvs_twist", "matrix_rank",
        "pinv", "rank_of_singular_values", "select_interaction",
    ],
    "lapservo.control.weighted_ls": [
        "LSCorrection", "MeshWeightedLS", "RANK_CASES", "rcm_twist_basis", "weighted_ls_correction",
        "weighted_ls_correction_mesh", "weighted_ls_correction_points",
    ],
    "lapservo.control.weights": [
        "combine_weights", "deformation_ratio_weights", "floor_weights", "roi_weights",
        "thesis_weights", "uniform_weights",
    ],
})
