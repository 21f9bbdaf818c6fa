"""The per-vertex template bank of the affine reference refinement: reference patches warped
into the current view by local affine maps, with everything the Lucas-Kanade steps reuse."""

from __future__ import annotations

from dataclasses import dataclass, fields

import cv2
import numpy as np

from lapservo.tracking.klt.geometry import det2
from lapservo.tracking.klt.lk import inverse_det


@dataclass
class Templates:
    """Per-vertex templates (N, p, p) float32 and what every LK step reuses.

    ``big`` has a one-pixel ring (N, p+2, p+2) (for :func:`lk_from_templates` and the
    central-difference gradients); ``T`` (a view) is its inside and :meth:`gradients` its
    gradients along u and v; ``mean``, ``std`` (N,) its statistics. For steps on patches
    inside the image:
    ``G`` (N, 3, p*p) stacks the zero-mean unit-std template Tn and the gradients divided by
    ``std`` (gxn, gyn); ``sg`` (N, 2) the sums of gxn and gyn, ``gT`` (N, 2) those of gxn*Tn
    and gyn*Tn; ``hxx``, ``hxy``, ``hyy`` the Gauss-Newton Hessian and ``inv`` its inverse
    determinant (0 where singular). Assign a subset with ``bank[idx] = other``.
    """

    big: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    G: np.ndarray
    sg: np.ndarray
    gT: np.ndarray
    hxx: np.ndarray
    hxy: np.ndarray
    hyy: np.ndarray
    inv: np.ndarray

    @classmethod
    def from_ringed(cls, big: np.ndarray) -> Templates:
        """Build from ringed templates (N, p+2, p+2) float32."""
        T = big[:, 1:-1, 1:-1]
        n, p = T.shape[0], T.shape[1]
        gx, gy = _gradients(big)
        mean = T.mean(axis=(1, 2))
        Z = T - mean[:, None, None]
        std = np.sqrt(np.einsum("nij,nij->n", Z, Z) / float(p * p)) + 1e-6
        G = np.stack([Z, gx, gy], axis=1).reshape(n, 3, p * p) / std[:, None, None]
        Tn, gxn, gyn = G[:, 0], G[:, 1], G[:, 2]
        sg = np.stack([gxn.sum(axis=1), gyn.sum(axis=1)], axis=1)
        gT = np.stack([np.einsum("ni,ni->n", gxn, Tn), np.einsum("ni,ni->n", gyn, Tn)], axis=1)
        hxx = np.einsum("ni,ni->n", gxn, gxn)
        hxy = np.einsum("ni,ni->n", gxn, gyn)
        hyy = np.einsum("ni,ni->n", gyn, gyn)
        return cls(big, mean, std, G, sg, gT, hxx, hxy, hyy, inverse_det(hxx, hxy, hyy))

    @property
    def T(self) -> np.ndarray:
        """(N, p, p) the templates (a view of ``big``)."""
        return self.big[:, 1:-1, 1:-1]

    def gradients(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Central-difference gradients (n, p, p) along u and v of templates ``idx``."""
        return _gradients(self.big[idx])

    def __setitem__(self, idx: np.ndarray, other: Templates) -> None:
        for f in fields(self):
            getattr(self, f.name)[idx] = getattr(other, f.name)


def _gradients(big: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences along u and v of the insides of ringed patches (N, p+2, p+2)."""
    return 0.5 * (big[:, 1:-1, 2:] - big[:, 1:-1, :-2]), 0.5 * (
        big[:, 2:, 1:-1] - big[:, :-2, 1:-1]
    )


def affine_templates(ref: np.ndarray, uv0: np.ndarray, A: np.ndarray, half: int) -> Templates:
    """Reference patches warped into the current view by per-vertex affine maps.

    ``T_i(o) = ref(uv0_i + A_i^-1 o)`` for integer offsets ``o`` in [-half, half]^2, so that
    ``T_i`` looks like the current image around vertex i. ``ref`` (H, W) float32, ``uv0``
    (N, 2) reference pixels, ``A`` (N, 2, 2) reference -> current linear maps.
    """
    n = uv0.shape[0]
    q = 2 * half + 3  # one extra ring for the gradients
    o = np.arange(-half - 1, half + 2, dtype=np.float32)
    Ainv = np.stack([A[:, 1, 1], -A[:, 0, 1], -A[:, 1, 0], A[:, 0, 0]], axis=1).reshape(-1, 2, 2)
    Ainv = (Ainv / det2(A)[:, None, None]).astype(np.float32)  # (N, 2, 2) inverse
    c = np.asarray(uv0, np.float32)
    m = np.empty((n, q, q, 2), np.float32)  # one two-channel (u, v) map; o_u along columns
    m[..., 0] = c[:, 0, None, None] + Ainv[:, 0, 0, None, None] * o[None, None, :]
    m[..., 0] += Ainv[:, 0, 1, None, None] * o[None, :, None]
    m[..., 1] = c[:, 1, None, None] + Ainv[:, 1, 0, None, None] * o[None, None, :]
    m[..., 1] += Ainv[:, 1, 1, None, None] * o[None, :, None]
    big = cv2.remap(
        ref, m.reshape(n * q, q, 2), None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    ).reshape(n, q, q)
    return Templates.from_ringed(big.astype(np.float32))
