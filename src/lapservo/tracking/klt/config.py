"""Parameters of the KLT tracker: the ``[tracker.klt]``-style section :class:`KLTConfig`.

A :mod:`lapservo.schema` section: every field carries its default, inclusive range or allowed
values and a one-line doc; :meth:`KLTConfig.from_dict` fills it from a (TOML) table. Pixels
unless stated. No OpenCV or MuJoCo here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lapservo.schema import ConfigError, check_fields, from_dict, param


@dataclass(frozen=True)
class KLTConfig:
    """Tracker parameters; defaults tuned on the 320x240 liver scenes (docs/tracking.md)."""

    win_px: int = param(11, range=(5, 51), doc="LK window side of the reference refinement (odd)")
    max_level: int = param(
        1,
        range=(0, 6),
        doc="pyramid levels of the frame-to-frame LK (0: none); with the constant-velocity "
        "start one level covers prediction errors up to about 10 px per frame",
    )
    refine_level: int = param(
        2,
        range=(0, 6),
        doc="pyramid levels of the reference LK (homography mode); 2 levels with a 15 px "
        "window capture motions up to about 20 px",
    )
    frame_to_frame: bool = param(
        True,
        doc="run a frame-to-frame LK first (initial guesses, homography, coasting track); off: "
        "one LK call less, a vertex whose reference match fails is invalid at once",
    )
    fb_check: bool = param(
        True, doc="backward LK of the forward-backward check (homography mode only)"
    )
    max_coast_frames: int = param(
        90,
        range=(0, 3000),
        doc="longest run of frames a vertex stays valid on its frame-to-frame track alone "
        "(90: 3 s at 30 Hz)",
    )
    reference: str = param(
        "affine",
        choices=("affine", "homography"),
        doc="reference matching: per-vertex affine-warped templates with gain/offset LK "
        "(robust to view change), or one global homography (cheaper, biased)",
    )
    lk_iters_ref: int = param(10, range=(1, 100), doc="most iterations of the affine refinement")
    ref_eps_px: float = param(
        0.05,
        range=(1e-4, 1.0),
        doc="the affine refinement stops once a step is below this (0.02: same errors, "
        "about 10 % more time)",
    )
    template_tol: float = param(
        0.02,
        range=(0.0, 1.0),
        doc="re-warp a template when an entry of its affine map changed by more than this "
        "(0.02: a corner 5 px out off by at most 0.1 px)",
    )
    affine_fit_iters: int = param(
        10,
        range=(0, 100),
        doc="most iterations of the affine re-fit (patch shape and position in the image) of "
        "vertices whose translation match fails (0: off)",
    )
    affine_fit_max: float = param(
        0.5,
        range=(0.0, 2.0),
        doc="largest change of a template's affine map by the re-fit (entries of M - I, "
        "relative); larger changes are refused",
    )
    affine_fit_ncc_min: float = param(
        0.6,
        range=(-1.0, 1.0),
        doc="the affine re-fit is tried only where the translation match reached at least this "
        "NCC (a wrong shape lowers it; an occluder, a wrong place or weak texture leave "
        "nothing to re-fit)",
    )
    ff_win_px: int = param(
        9, range=(5, 51), doc="window of the frame-to-frame LK (odd; its result is a guess)"
    )
    converge_px: float = param(
        0.1,
        range=(1e-3, 10.0),
        doc="largest last step of the affine refinement counted as converged",
    )
    coast_ncc_min: float = param(
        0.5, range=(-1.0, 1.0), doc="coasting needs the reference NCC to stay at or above this"
    )
    coast_ncc_drop: float = param(
        0.08,
        range=(0.0, 2.0),
        doc="coasting needs the reference NCC to fall by at most this per frame (an occluder "
        "makes it fall fast, a view change slowly)",
    )
    lk_iters: int = param(10, range=(1, 100), doc="OpenCV LK iterations")
    lk_eps: float = param(0.03, range=(1e-4, 1.0), doc="OpenCV LK stopping step (px)")
    fb_max_px: float = param(
        0.8,
        range=(1e-3, 100.0),
        doc="largest forward-backward error of the reference LK (homography mode; affine "
        "mode: the last step must be within converge_px); also the confidence scale",
    )
    patch_px: int = param(11, range=(3, 51), doc="side of the NCC patch (odd)")
    ncc_min: float = param(
        0.9, range=(-1.0, 0.99), doc="least NCC of the current vs the (warped) reference patch"
    )
    coherence_max_px: float = param(
        2.0,
        range=(1e-3, 100.0),
        doc="largest distance of a vertex from its neighbours' local-affine prediction, at "
        "reference_width_px; scales with the image width",
    )
    reference_width_px: int = param(
        320, range=(1, 8192), doc="image width at which coherence_max_px is given"
    )
    min_area_ratio: float = param(
        0.25,
        range=(0.0, 0.99),
        doc="local affine area ratio over the global one below which a vertex is "
        "foreshortened (turned away) and invalid",
    )
    border_px: float = param(
        0.0, range=(0.0, 100.0), doc="vertices closer than this to the image border are invalid"
    )
    reacquire_frames: int = param(
        2, range=(1, 300), doc="consecutive good frames before a lost vertex is valid again"
    )
    reacquire_max_px: float = param(
        3.0,
        range=(1e-3, 100.0),
        doc="largest correction of a frame-to-frame track by the reference refinement "
        "(homography mode: also the largest re-acquisition distance from the prediction)",
    )
    search_px: int = param(
        8,
        range=(0, 64),
        doc="affine mode: NCC template search radius around a lost vertex's prediction",
    )
    max_neighbours: int = param(
        8, range=(3, 64), doc="neighbours per vertex in the coherence check"
    )
    ransac_px: float = param(
        3.0, range=(1e-3, 100.0), doc="reprojection threshold of the robust (USAC) homography fit"
    )
    diagnostics: bool = param(
        False, doc="record per-frame internals as tracker.last_diagnostics (KLTDiagnostics)"
    )

    def __post_init__(self) -> None:
        check_fields(self)
        for name in ("win_px", "ff_win_px", "patch_px"):  # centred windows
            if getattr(self, name) % 2 == 0:
                v = getattr(self, name)
                raise ConfigError(f"KLTConfig: key '{name}' = {v!r} must be an odd integer")

    @classmethod
    def from_dict(cls, d: dict[str, Any], src: str = "KLTConfig") -> KLTConfig:
        """Build from a mapping (e.g. a TOML table); unknown keys and bad values raise
        :class:`lapservo.schema.ConfigError` (a ValueError) naming ``src`` and the key."""
        return from_dict(cls, d, src=src)
