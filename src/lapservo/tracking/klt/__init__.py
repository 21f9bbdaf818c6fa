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
(homographies), :mod:`.templates` (the template bank), :mod:`.lk` (LK solvers),
:mod:`.reference` (matching against the reference appearance), :mod:`.coherence` (local affine
maps: prediction and coherence), :mod:`.diagnostics` (:class:`KLTDiagnostics`),
:mod:`.tracker` (:class:`KLTTracker`).
"""

from lapservo.tracking.klt.coherence import NeighbourModel, coherence_check, local_affine
from lapservo.tracking.klt.config import KLTConfig
from lapservo.tracking.klt.diagnostics import KLTDiagnostics
from lapservo.tracking.klt.geometry import (
    apply_homography,
    det2,
    homography_area_ratio,
    homography_jacobian,
)
from lapservo.tracking.klt.image import (
    in_image,
    inside_fraction,
    ncc,
    patch_stats,
    sample_patches,
    search_templates,
    to_gray,
)
from lapservo.tracking.klt.lk import lk_from_templates, refine_translation
from lapservo.tracking.klt.templates import Templates, affine_templates
from lapservo.tracking.klt.tracker import KLTTracker

__all__ = [
    "KLTConfig",
    "KLTDiagnostics",
    "KLTTracker",
    "NeighbourModel",
    "Templates",
    "affine_templates",
    "apply_homography",
    "coherence_check",
    "det2",
    "homography_area_ratio",
    "homography_jacobian",
    "in_image",
    "inside_fraction",
    "lk_from_templates",
    "local_affine",
    "ncc",
    "patch_stats",
    "refine_translation",
    "sample_patches",
    "search_templates",
    "to_gray",
]
