"""Per-frame internals of the KLT tracker, recorded only when asked for
(``KLTConfig(diagnostics=True)``; then ``KLTTracker.last_diagnostics``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class KLTDiagnostics:
    """What :meth:`KLTTracker.update` decided for each of the N vertices in one frame.

    All arrays are (N,), in registration order; pixels unless stated; NaN where a quantity
    was not computed for a vertex.
    """

    #: Frame index (``frame.index``; -1 if the frame has none).
    index: int
    #: Forward-backward error of the reference LK (homography mode) or its last step (affine).
    fb_px: np.ndarray
    #: NCC of the reference template and the current patch at the refined position.
    ncc: np.ndarray
    #: NCC of last frame's and this frame's patch along the frame-to-frame track (only where
    #: coasting was considered).
    ncc_ff: np.ndarray
    #: Distance of the refined position from the guess (frame-to-frame track or prediction).
    jump_px: np.ndarray
    #: The reference match passed its checks (convergence, NCC, jump).
    anchored: np.ndarray
    #: The template's affine map was re-fitted in the image this frame (affine mode).
    refit: np.ndarray
    #: Valid on the frame-to-frame track alone this frame.
    coasting: np.ndarray
    #: NCC of the reference template at the coasting position (-1 where not coasting).
    ncc_coast: np.ndarray
    #: The measured position is inside the image (border included).
    inside: np.ndarray
    #: Distance of the measurement from its neighbours' local-affine prediction.
    coherence_resid_px: np.ndarray
    #: Candidates with too few valid neighbours, judged against the homography instead.
    lone: np.ndarray
    #: Local affine area ratio over the homography's (foreshortening).
    area_ratio: np.ndarray
    #: Neighbours used in the local affine fit.
    neighbours_used: np.ndarray
    #: Consecutive frames anchored and coherent (re-acquisition hysteresis), after this frame.
    streak: np.ndarray
