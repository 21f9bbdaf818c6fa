"""Procedural liver surface mesh (pure numpy + scipy/trimesh, no MuJoCo).

Liver frame (metres), the frame of :class:`LiverMesh.vertices`:
- x: transverse, +x towards the patient's left. The thick right lobe is at x < 0, the thin
  left lobe tapers towards +x.
- y: cranio-caudal, +y cranial (towards the diaphragm).
- z: antero-posterior, +z anterior (towards the laparoscope).
The origin is the centre of the axis-aligned bounding box.

Shape: the unit sphere is mapped by a triangular (hence injective, orientation-preserving) map
``(a, b, c) -> (x(a), y(a, b), z(a, b, c))``: the cross-section shrinks from the blunt right lobe
to the thin left-lobe tip, the inferior border is a sharp edge, the anterior/superior
(diaphragmatic) surface is a smooth convex dome and the posterior/inferior (visceral) surface is
concave. Default dimensions are those of an adult liver (docs/method.md, parameters: 20-22.5 cm
transverse, 15-17.5 cm cranio-caudal, 10-12.5 cm antero-posterior; PMC6925591).

Resolution: exactly ``target_vertices`` vertices, placed as a Fibonacci lattice on the sphere and
triangulated by its convex hull (a spherical Delaunay triangulation), so any size from a coarse
CI mesh to the thesis's 12k-vertex liver builds in well under a second.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# the mesh normals live with the other ground-truth geometry; importable here as before
from lapservo.scene.ground_truth import VertexNormals, vertex_normals  # noqa: F401
from lapservo.scene.regions import REGION_NAMES  # noqa: F401 - re-exported (config reads it there)

#: Default overall size (transverse, cranio-caudal, antero-posterior) in metres
#: (docs/method.md parameters: 20-22.5 x 15-17.5 x 10-12.5 cm).
DEFAULT_SIZE_M = (0.21, 0.16, 0.11)

@dataclass(frozen=True)
class LiverMesh:
    """A closed, outward-oriented triangle surface of the liver.

    Attributes:
        vertices: (N, 3) float, metres, liver frame (see module docstring) or world frame after
            :meth:`transformed`.
        faces: (F, 3) int, counter-clockwise seen from outside (outward normals).
        uv: (N, 2) float in [0, 1], texture coordinates (planar, seen from anterior: u along +x,
            v along +y).
        regions: name -> (K,) int vertex ids; at least :data:`REGION_NAMES`.
        name: a label (``"generated"`` or the source file name).
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    regions: dict[str, np.ndarray] = field(default_factory=dict)
    name: str = "generated"

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    def vertex_normals(self) -> np.ndarray:
        """(N, 3) unit outward vertex normals (area-weighted face normals)."""
        return vertex_normals(self.vertices, self.faces)

    def transformed(self, T: np.ndarray) -> LiverMesh:
        """Copy with vertices mapped by the 4x4 rigid transform ``T`` (e.g. T_world_liver)."""
        T = np.asarray(T, dtype=float)
        if T.shape != (4, 4):
            raise ValueError(f"expected a 4x4 transform, got shape {T.shape}")
        V = self.vertices @ T[:3, :3].T + T[:3, 3]
        return LiverMesh(V, self.faces.copy(), self.uv.copy(), dict(self.regions), self.name)

    def extent_m(self) -> np.ndarray:
        """(3,) axis-aligned bounding-box size in metres."""
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)


def fibonacci_sphere(n: int) -> np.ndarray:
    """(n, 3) nearly uniform unit vectors (golden-angle spiral), first coordinate = polar axis.

    The polar axis is x so that the lattice poles sit at the lobe ends, where the map squeezes.
    """
    i = np.arange(n, dtype=float) + 0.5
    a = 1.0 - 2.0 * i / n  # x in (-1, 1)
    r = np.sqrt(np.clip(1.0 - a * a, 0.0, 1.0))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([a, r * np.cos(phi), r * np.sin(phi)], axis=1)


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _liver_map(S: np.ndarray, notch: float = 0.18, notch_width: float = 0.1) -> np.ndarray:
    """Map unit-sphere points (a, b, c) to a unit-less liver shape, roughly in [-1, 1]^3.

    ``notch``: depth of the umbilical notch in the inferior border (unit-less; 0.18 is the
    generated liver's shallow notch, up to ~1.5 cuts a deep fissure between the lobes that makes
    the surface non-star-shaped; must stay below 2 * hy = 1.64 at the notch for injectivity);
    ``notch_width``: its half-width in the sphere's polar coordinate.

    Triangular map: x depends on a, y on (a, b) and is increasing in b, z on (a, b, c) and is
    increasing in c, so the surface stays embedded (no self-intersection) and keeps orientation.
    """
    a, b, c = S[:, 0], S[:, 1], S[:, 2]
    # Transverse: stretch the left part slightly so the left lobe is long and thin.
    x = a + 0.12 * (1.0 - a * a) * a
    s = (a + 1.0) / 2.0  # 0 at the right edge, 1 at the left tip
    # Cranio-caudal half-height: full over the right lobe, ~45% at the left tip.
    hy = 1.0 - 0.55 * _smoothstep(0.35, 1.0, s)
    # The left lobe rides high (cranial), the right lobe hangs lower.
    cy = 0.25 * _smoothstep(0.3, 1.0, s)
    y = cy + hy * b
    # Umbilical notch (ligamentum teres) in the inferior border, between the lobes; dy/db stays
    # positive (notch / 2 < hy), so the map stays injective.
    y = y + notch * np.exp(-(((a - 0.2) / notch_width) ** 2)) * (1.0 - b) / 2.0
    # Antero-posterior half-thickness: thick right lobe, thin left lobe.
    hz = 1.0 - 0.8 * _smoothstep(0.25, 0.95, s)
    # Sharp inferior border: thickness falls towards the caudal edge (b -> -1).
    wedge = 0.35 + 0.65 * _smoothstep(-1.0, 0.6, b)
    # Convex dome anteriorly and superiorly, flatter concave visceral face posteriorly.
    ant = c > 0
    z = np.where(ant, hz * wedge * c, 0.75 * hz * wedge * c)
    # Visceral concavity: push the middle of the posterior face forwards (less thickness)
    # while keeping z increasing in c (the push scales with -c, bounded below its 0.75 factor).
    dent = 0.3 * np.exp(-(((a + 0.1) / 0.45) ** 2) - ((b + 0.2) / 0.55) ** 2)
    z = np.where(ant, z, z * (1.0 - dent))
    # Whole-body shift: the anterior dome sits a little cranially.
    z = z + 0.12 * hz * (b + 0.2) * (1.0 - b * b) * 0.5
    return np.stack([x, y, z], axis=1)


def generate_liver_mesh(
    target_vertices: int = 2000,
    seed: int = 0,
    size_m: tuple[float, float, float] = DEFAULT_SIZE_M,
    shape_noise: float = 0.01,
    *,
    notch: float = 0.18,
    notch_width: float = 0.1,
) -> LiverMesh:
    """Generate a closed, outward-oriented liver surface with exactly ``target_vertices`` vertices.

    Args:
        target_vertices: number of vertices N (>= 100; 12_226 for the thesis's mesh scale).
        seed: seed of the small smooth shape perturbation (deterministic given the seed).
        size_m: bounding-box size (transverse, cranio-caudal, antero-posterior) in metres.
        shape_noise: amplitude of a smooth radial perturbation, as a fraction of the size.
        notch, notch_width: depth and width of the umbilical notch in the inferior border (see
            ``_liver_map``); the defaults give the generated liver, ``notch=1.2,
            notch_width=0.2`` a deep fissure that makes the surface concave and not star-shaped
            (:func:`lapservo.scene.organ_shapes.notched_liver_mesh`; it needs ~2000 vertices to
            be resolved without self-intersections).

    Returns:
        LiverMesh in the liver frame (module docstring), bounding box centred on the origin.
    """
    n = int(target_vertices)
    if n < 100:
        raise ValueError(f"target_vertices must be >= 100, got {target_vertices}")
    if n > 200_000:
        raise ValueError(f"target_vertices must be <= 200000, got {target_vertices}")
    size = np.asarray(size_m, dtype=float)
    if size.shape != (3,) or not np.all(size > 0.01) or not np.all(size < 1.0):
        raise ValueError(f"size_m must be 3 sizes in (0.01, 1.0) m, got {size_m}")
    if not 0.0 <= shape_noise <= 0.05:
        raise ValueError(f"shape_noise must be in [0, 0.05], got {shape_noise}")
    if not 0.0 <= notch <= 1.5 or not 0.02 <= notch_width <= 0.5:
        raise ValueError(
            f"notch must be in [0, 1.5] and notch_width in [0.02, 0.5], got {notch}, {notch_width}"
        )

    from scipy.spatial import ConvexHull  # deferred: scipy.spatial (~0.3 s to import)

    S = fibonacci_sphere(n)
    hull = ConvexHull(S)
    faces = np.asarray(hull.simplices, dtype=np.int64)
    # Orient every hull facet outward (on the unit sphere: normal . centroid > 0).
    e1 = S[faces[:, 1]] - S[faces[:, 0]]
    e2 = S[faces[:, 2]] - S[faces[:, 0]]
    flip = np.einsum("ij,ij->i", np.cross(e1, e2), S[faces].mean(axis=1)) < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]

    # Smooth random radial perturbation on the sphere (low-order harmonics), then the map.
    rng = np.random.default_rng(seed)
    k = rng.normal(size=(6, 3))
    k /= np.linalg.norm(k, axis=1, keepdims=True)
    ph = rng.uniform(0, 2 * np.pi, size=6)
    bump = sum(np.sin(3.0 * S @ k[i] + ph[i]) for i in range(6)) / 6.0
    S_pert = S * (1.0 + shape_noise * bump)[:, None]
    P = _liver_map(S_pert, notch, notch_width)
    lo, hi = P.min(axis=0), P.max(axis=0)
    V = (P - (lo + hi) / 2.0) / (hi - lo) * size

    uv = np.empty((n, 2))
    uv[:, 0] = (V[:, 0] + size[0] / 2) / size[0]
    uv[:, 1] = (V[:, 1] + size[1] / 2) / size[1]
    uv = np.clip(uv, 0.0, 1.0)

    regions = liver_regions(V, S, size)
    return LiverMesh(V, faces, uv, regions, "generated")


def liver_regions(V: np.ndarray, S: np.ndarray, size: np.ndarray) -> dict[str, np.ndarray]:
    """Vertex-id regions of a generated liver from positions V (m) and sphere params S.

    - ``left_lobe`` / ``right_lobe``: split at the falciform ligament (x > 0.1 * width is left).
    - ``superior_medial``: anterior-superior vertices next to the falciform ligament on the
      right-lobe side (segment IV-like), about 7% of the vertices (the thesis moved 825 of its
      12,226 vertices there).
    - ``posterior_inferior``: the posterior face below the cranial third, pinned in the soft body.
    - ``anterior``: vertices on the anterior (scope-facing) half.
    """
    xn = V[:, 0] / size[0]  # -0.5 .. 0.5
    yn = V[:, 1] / size[1]
    c = S[:, 2]
    falciform = 0.1
    left = np.flatnonzero(xn > falciform)
    right = np.flatnonzero(xn <= falciform)
    sup_med = np.flatnonzero((xn > -0.16) & (xn <= falciform) & (yn > 0.02) & (c > 0.0))
    post_inf = np.flatnonzero((c < -0.35) & (yn < 0.25))
    anterior = np.flatnonzero(c > 0.0)
    return {
        "superior_medial": sup_med,
        "posterior_inferior": post_inf,
        "right_lobe": right,
        "left_lobe": left,
        "anterior": anterior,
    }
