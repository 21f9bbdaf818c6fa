"""Markerless vertex tracker: pyramidal Lucas-Kanade on the liver texture, with mesh checks.

Per frame, :meth:`KLTTracker.update` runs these stages (all OpenCV / numpy, no ground truth;
docs/tracking.md has the details):

1. **frame to frame** (``_frame_to_frame``): pyramidal LK (``cv2.calcOpticalFlowPyrLK``) of
   the valid vertices from a constant-velocity prediction: initial guesses, a robust
   homography reference -> current, and the fallback ("coasting") track.
2. **predict**: lost vertices are predicted from their tracked mesh neighbours (local affine
   maps fitted reference -> current), and every vertex gets the local affine map of its
   neighbourhood.
3. **refine** (drift control; default ``reference="affine"``): each vertex's reference patch,
   warped by its local affine map, is re-found in the current image: OpenCV's LK on an atlas
   of the templates, then inverse-compositional steps with a gain/offset model in numpy, so
   errors do not accumulate over long runs. (``reference="homography"``: OpenCV LK from the
   reference image warped by the global homography instead.)
4. **anchor**: the match counts if the refinement converged, the normalised cross-correlation
   (NCC) of template and current patch is high enough and the correction of the guess small.
5. **coast**: a valid vertex whose match fails keeps its frame-to-frame track for a while if
   that track still looks like the previous frame and like the reference.
6. **coherence**: a vertex must land where the affine map fitted on its neighbours puts it,
   and must not be foreshortened (its local affine area ratio against the global one
   collapses when the surface turns away); image borders.
7. **accept / place**: vertices failing a check are invalid; their position is predicted from
   valid neighbours (local affine from the reference positions) or, lacking neighbours, from
   the homography. An invalid vertex becomes valid again after passing every check on
   ``reacquire_frames`` consecutive frames close to its prediction.

Units: pixels; images are the (H, W, 3) uint8 RGB of :class:`lapservo.render.Frame`.

Modules: :mod:`.config` (:class:`KLTConfig`), :mod:`.image` (grey, patches, NCC), :mod:`.geometry`
(homographies), :mod:`.templates` (the template bank), :mod:`.lk` (LK solvers; the numpy steps
in :mod:`.lk_numpy`, the affine re-fit in :mod:`.lk_affine`), :mod:`.flow` (frame to frame),
:mod:`.reference` (matching against the reference appearance), :mod:`.coherence` (local affine
maps: prediction and coherence), :mod:`.diagnostics` (:class:`KLTDiagnostics`),
:mod:`.tracker` (:class:`KLTTracker`).

The names load lazily on first use (PEP 562, :mod:`lapservo._lazy`).
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.tracking.klt.coherence": ["NeighbourModel", "coherence_check", "local_affine"],
    "lapservo.tracking.klt.config": ["KLTConfig"],
    "lapservo.tracking.klt.diagnostics": ["KLTDiagnostics"],
    "lapservo.tracking.klt.geometry": [
        "apply_homography", "det2", "homography_area_ratio", "homography_jacobian",
    ],
    "lapservo.tracking.klt.image": [
        "in_image", "inside_fraction", "ncc", "patch_stats", "sample_patches", "search_templates",
        "to_gray",
    ],
    "lapservo.tracking.klt.lk": ["lk_from_templates", "refine_translation"],
    "lapservo.tracking.klt.templates": ["Templates", "affine_templates"],
    "lapservo.tracking.klt.tracker": ["KLTTracker"],
})
