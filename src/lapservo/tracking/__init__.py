"""Vertex tracking: rendered images in, 2-D positions of known liver mesh vertices out.

- :class:`KLTTracker` (markerless, OpenCV pyramidal Lucas-Kanade with mesh checks),
- :class:`OracleTracker` (ground-truth projection, same interface),
- :func:`select_vertices` (a well-spread visible subset to track),
- :class:`NoisyTracker` / :func:`inject_noise` (noise, dropout and outliers for studies).

The names load lazily (PEP 562, :mod:`lapservo._lazy`): ``import lapservo.tracking.config``
does not load OpenCV or SciPy; ``from lapservo.tracking import KLTTracker`` loads them.
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.tracking.base": ["TrackResult", "VertexTracker"],
    "lapservo.tracking.klt": ["KLTConfig", "KLTTracker"],  # OpenCV, SciPy
    "lapservo.tracking.noise": ["NoiseConfig", "NoisyTracker", "inject_noise"],
    "lapservo.tracking.oracle": ["OracleTracker"],  # SciPy (scene.liver)
    "lapservo.tracking.selection": ["farthest_point_subset", "select_vertices"],
})
