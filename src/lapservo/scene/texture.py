"""Procedural liver texture: vessels, blotches and speckle (numpy + OpenCV, deterministic).

The texture is what the KLT tracker follows, so it must carry texture at every scale: smooth
blotches (capsule colour variation, a few centimetres), branching vessels (millimetres), and a
fine speckle (sub-millimetre, a few texels). Colours are a glossy liver red-brown.

Seen at the default 100 mm working distance (docs/method.md parameters) with fovy 45 deg at 320x240,
1 mm is about 2.9 px; a 1024^2 texture over the 21 cm liver gives 0.2 mm per texel.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

import cv2
import numpy as np

from lapservo.metrics import atomic_target

#: Base liver colour (RGB, 0-255): a dark red-brown.
BASE_RGB = np.array([120.0, 42.0, 34.0])


def _noise(rng: np.random.Generator, size: int, sigma_px: float) -> np.ndarray:
    """Gaussian-blurred white noise, normalised to zero mean and unit std, shape (size, size)."""
    n = rng.standard_normal((size, size)).astype(np.float32)
    k = int(6 * sigma_px) | 1
    n = cv2.GaussianBlur(n, (k, k), sigma_px, borderType=cv2.BORDER_REFLECT)
    n -= n.mean()
    return n / max(float(n.std()), 1e-9)


def _draw_vessels(
    rng: np.random.Generator, mask: np.ndarray, n_roots: int, width_px: float, depth: int
) -> None:
    """Draw a branching vessel tree (random walk with bifurcations) into the float mask."""
    size = mask.shape[0]
    stack = []
    for _ in range(n_roots):
        p = rng.uniform(0, size, 2)
        stack.append((p, rng.uniform(0, 2 * np.pi), width_px, depth))
    while stack:
        p, ang, w, d = stack.pop()
        length = rng.uniform(0.08, 0.2) * size * (0.6 + 0.4 * d / max(depth, 1))
        n_seg = 12
        for _ in range(n_seg):
            ang += rng.normal(0, 0.25)
            q = p + (length / n_seg) * np.array([np.cos(ang), np.sin(ang)])
            cv2.line(
                mask,
                (int(p[0] * 16), int(p[1] * 16)),
                (int(q[0] * 16), int(q[1] * 16)),
                1.0,
                max(1, int(round(w))),
                lineType=cv2.LINE_AA,
                shift=4,
            )
            p = q
        if d > 0 and w > 1.0:
            for sgn in (-1.0, 1.0):
                stack.append((p.copy(), ang + sgn * rng.uniform(0.3, 0.9), w * 0.7, d - 1))


def make_liver_texture(size: int = 1024, seed: int = 0) -> np.ndarray:
    """(size, size, 3) uint8 RGB liver texture, deterministic given ``seed``.

    Args:
        size: side in texels (64-4096).
        seed: random seed.
    """
    size = int(size)
    if not 64 <= size <= 4096:
        raise ValueError(f"texture size must be in [64, 4096] texels, got {size}")
    rng = np.random.default_rng(seed)
    s = size / 1024.0
    blotch = 0.6 * _noise(rng, size, 40 * s) + 0.4 * _noise(rng, size, 12 * s)
    mottle = _noise(rng, size, 3.0 * s)
    speckle = _noise(rng, size, 0.8)
    img = np.empty((size, size, 3), np.float32)
    img[:] = BASE_RGB
    img *= (1.0 + 0.22 * blotch)[..., None]
    img += (14.0 * mottle)[..., None] * np.array([1.0, 0.5, 0.4])
    img += (12.0 * speckle)[..., None]
    # Vessels: dark purple major vessels, finer reddish capillaries, pale fibrous lines.
    major = np.zeros((size, size), np.float32)
    _draw_vessels(rng, major, n_roots=10, width_px=7 * s, depth=4)
    fine = np.zeros((size, size), np.float32)
    _draw_vessels(rng, fine, n_roots=60, width_px=2.5 * s, depth=3)
    pale = np.zeros((size, size), np.float32)
    _draw_vessels(rng, pale, n_roots=25, width_px=1.5 * s, depth=2)
    for m, rgb, a in (
        (major, (60.0, 18.0, 45.0), 0.75),
        (fine, (150.0, 30.0, 40.0), 0.6),
        (pale, (200.0, 150.0, 130.0), 0.45),
    ):
        m = cv2.GaussianBlur(m, (3, 3), 0.7)[..., None] * a
        img = img * (1 - m) + np.array(rgb, np.float32) * m
    return np.clip(img, 0, 255).astype(np.uint8)


def texture_png_bytes(texture_rgb: np.ndarray) -> bytes:
    """Encode an (H, W, 3) uint8 RGB texture as PNG bytes (for MuJoCo assets)."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(texture_rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("OpenCV failed to encode the liver texture as PNG")
    return buf.tobytes()


#: Where drawn textures are kept between processes: ``$LAPSERVO_CACHE_DIR``, else
#: ``$XDG_CACHE_HOME/lapservo``, else ``~/.cache/lapservo``; ``LAPSERVO_CACHE_DIR=off`` keeps none.
CACHE_ENV = "LAPSERVO_CACHE_DIR"


def cache_dir() -> Path | None:
    """The texture cache folder (None: caching is off)."""
    own = os.environ.get(CACHE_ENV)
    if own is not None:
        return None if own.strip().lower() in ("", "off") else Path(own)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lapservo"


@functools.lru_cache(maxsize=1)
def _code_key() -> str:
    """What the drawn bytes depend on besides (size, seed): this module's source, the OpenCV
    and numpy versions and the CPU features OpenCV dispatches on (16 hex digits)."""
    h = hashlib.sha256(Path(__file__).read_bytes())
    for part in (cv2.__version__, np.__version__, cv2.getCPUFeaturesLine()):
        h.update(b"\0" + part.encode())
    return h.hexdigest()[:16]


def _cache_prefix(size: int, seed: int) -> str:
    return f"liver_texture_{size}_{seed}_{_code_key()}_"


def _read_cached(folder: Path, size: int, seed: int) -> bytes | None:
    """A cached PNG whose name's digest matches its bytes (a damaged file is ignored)."""
    try:
        for path in sorted(folder.glob(_cache_prefix(size, seed) + "*.png")):
            data = path.read_bytes()
            if hashlib.sha256(data).hexdigest()[:16] == path.stem.rsplit("_", 1)[-1]:
                return data
    except OSError:
        pass
    return None


def _write_cached(folder: Path, size: int, seed: int, png: bytes) -> None:
    """Keep ``png`` for later processes (written whole, then renamed, with the user's umask);
    never raises: a cache that cannot be written (read-only, full disk) only costs the next
    process the drawing."""
    try:
        name = _cache_prefix(size, seed) + hashlib.sha256(png).hexdigest()[:16] + ".png"
        folder.mkdir(parents=True, exist_ok=True)
        with atomic_target(folder / name) as tmp:
            Path(tmp).write_bytes(png)
    except OSError:
        pass


@functools.lru_cache(maxsize=4)
def liver_texture_png(size: int = 1024, seed: int = 0) -> bytes:
    """The PNG bytes of :func:`make_liver_texture` ``(size, seed)``, kept for the process and in
    :func:`cache_dir` for later processes: drawing a 1024^2 texture takes about 0.5 s, most of a
    scene build, and every run, sweep worker, env process and test builds the same one. The
    cached file is named by what the bytes depend on and by their digest, so a file of another
    version, machine or a damaged one is never used. Bytes are immutable: a cached copy is
    safe."""
    folder = cache_dir()
    if folder is not None:
        png = _read_cached(folder, size, seed)
        if png is not None:
            return png
    png = texture_png_bytes(make_liver_texture(size, seed))
    if folder is not None:
        _write_cached(folder, size, seed, png)
    return png
