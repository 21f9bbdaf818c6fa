"""Vertex tracking: rendered images in, 2-D positions of known liver mesh vertices out.

- :class:`KLTTracker` (markerless, OpenCV pyramidal Lucas-Kanade with mesh checks),
- :class:`OracleTracker` (ground-truth projection, same interface),
- :func:`select_vertices` (a well-spread visible subset to track),
- :class:`NoisyTracker` / :func:`inject_noise` (noise, dropout and outliers for studies).
"""

from lapservo.tracking.base import TrackResult, VertexTracker
from lapservo.tracking.klt import KLTConfig, KLTTracker
from lapservo.tracking.noise import NoiseConfig, NoisyTracker, inject_noise
from lapservo.tracking.oracle import OracleTracker
from lapservo.tracking.selection import farthest_point_subset, select_vertices

__all__ = [
    "KLTConfig",
    "KLTTracker",
    "NoiseConfig",
    "NoisyTracker",
    "OracleTracker",
    "TrackResult",
    "VertexTracker",
    "farthest_point_subset",
    "inject_noise",
    "select_vertices",
]
