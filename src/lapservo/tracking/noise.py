"""Gaussian pixel noise, dropout and gross-outlier injection for robustness studies.

Wrap any tracker: ``NoisyTracker(KLTTracker(), NoiseConfig(sigma_px=0.5, dropout_prob=0.05))``
has the same ``register``/``update`` interface and perturbs each result. Deterministic given
``seed``. Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from lapservo.tracking.base import TrackResult, VertexTracker, is_image_only, seed_tracker


@dataclass(frozen=True)
class NoiseConfig:
    """Perturbations applied to valid points of a :class:`TrackResult`.

    Attributes:
        sigma_px: std of isotropic Gaussian noise added to valid positions (pixels).
        dropout_prob: probability that a valid point is reported invalid (per point, per frame).
        outlier_prob: probability that a valid point, still reported valid, is displaced by
            ``outlier_px`` in a uniformly random direction (a gross tracking error).
        outlier_px: displacement of such outliers (pixels).
        seed: seed of the random generator.
    """

    sigma_px: float = 0.0
    dropout_prob: float = 0.0
    outlier_prob: float = 0.0
    outlier_px: float = 10.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.sigma_px) and self.sigma_px >= 0):
            raise ValueError(f"NoiseConfig.sigma_px = {self.sigma_px}; allowed: finite >= 0 px")
        for name in ("dropout_prob", "outlier_prob"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"NoiseConfig.{name} = {p}; allowed: [0, 1]")
        if not self.outlier_px >= 0:
            raise ValueError(f"NoiseConfig.outlier_px = {self.outlier_px}; allowed: >= 0 px")


def inject_noise(result: TrackResult, cfg: NoiseConfig, rng: np.random.Generator) -> TrackResult:
    """Return a perturbed copy of ``result`` (invalid points are left untouched)."""
    uv = np.array(result.uv_px, dtype=float)
    valid = np.array(result.valid, dtype=bool)
    conf = np.array(result.confidence, dtype=float)
    n = uv.shape[0]
    # Draw every random number every call so the stream does not depend on the validity pattern.
    noise = rng.standard_normal((n, 2)) * cfg.sigma_px
    drop = rng.random(n) < cfg.dropout_prob
    out = rng.random(n) < cfg.outlier_prob
    ang = rng.random(n) * 2.0 * np.pi
    uv[valid] += noise[valid]
    sel = valid & out
    uv[sel] += cfg.outlier_px * np.column_stack([np.cos(ang[sel]), np.sin(ang[sel])])
    gone = valid & drop
    valid[gone] = False
    conf[gone] = 0.0
    return replace(result, uv_px=uv, valid=valid, confidence=conf)


class NoisyTracker:
    """A tracker whose every result is perturbed by :func:`inject_noise`."""

    def __init__(self, inner: VertexTracker, config: NoiseConfig | None = None) -> None:
        self.inner = inner
        self.config = config or NoiseConfig()
        self._rng = np.random.default_rng(self.config.seed)

    @property
    def image_only(self) -> bool:
        """The inner tracker's ``image_only`` (the noise reads only its own stream)."""
        return is_image_only(self.inner)

    def set_seed(self, seed: int) -> None:
        """Seed of the noise stream from the next :meth:`register` on (one per episode)."""
        self.config = replace(self.config, seed=int(seed))
        seed_tracker(self.inner, seed)

    def register(
        self,
        frame: Any,
        vertex_ids: np.ndarray,
        uv0_px: np.ndarray,
        mesh_faces: np.ndarray | None = None,
        **kwargs: Any,
    ) -> TrackResult:
        """Register the inner tracker; the reference result is returned unperturbed."""
        self._rng = np.random.default_rng(self.config.seed)
        return self.inner.register(frame, vertex_ids, uv0_px, mesh_faces, **kwargs)

    def update(self, frame: Any) -> TrackResult:
        return inject_noise(self.inner.update(frame), self.config, self._rng)
