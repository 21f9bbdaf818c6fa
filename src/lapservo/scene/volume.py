"""The volume a closed organ surface encloses: inside tests, star-shapedness, self-intersections,
contact tetrahedra, and where the surface sits in the trilinear cell grid (numpy/scipy only).

Used by :mod:`lapservo.scene.liver_flex` (the contact tetrahedra of the liver) and by the loader
checks of :mod:`lapservo.scene.organ_mesh` (what the soft-body build needs).
"""

from __future__ import annotations

from collections import deque

import numpy as np

#: MuJoCo's test for keeping a ``flexcomp type="mesh" dim="3"`` tetrahedron (triangle + origin):
#: ``cross(e1, e2) . e3 >= mjMINVAL``.
MJ_MINVAL = 1e-15


def winding_number(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                   chunk: int = 256) -> np.ndarray:
    """(P,) generalised winding number of each point w.r.t. a closed, outward triangle surface.

    1 inside, 0 outside, 2 where two parts of a self-overlapping surface enclose the point
    (van Oosterom and Strackee's solid angle, summed over the faces / 4 pi). Cost P x F.
    """
    P = np.asarray(points, float).reshape(-1, 3)
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    out = np.empty(len(P))
    step = max(1, int(chunk * 4096 // max(len(F), 1)))
    for s in range(0, len(P), step):
        p = P[s : s + step, None, :]
        a, b, c = A[None] - p, B[None] - p, C[None] - p
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        det = np.einsum("ijk,ijk->ij", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("ijk,ijk->ij", a, b) * lc
            + np.einsum("ijk,ijk->ij", b, c) * la
            + np.einsum("ijk,ijk->ij", c, a) * lb
        )
        out[s : s + step] = np.arctan2(det, den).sum(axis=1) / (2.0 * np.pi)
    return out


def star_volumes(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(F,) 6x the signed volume of each tetrahedron (origin, face): MuJoCo's ``dim="3"`` test."""
    V = np.asarray(vertices, float) - np.asarray(origin, float)
    F = np.asarray(faces, np.int64)
    return np.einsum("ij,ij->i", np.cross(V[F[:, 0]], V[F[:, 1]]), V[F[:, 2]])


def is_star_shaped_from(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray,
                        rel_margin: float = 1e-9) -> bool:
    """True when every ray from ``origin`` meets the closed surface exactly once.

    Exact test: every tetrahedron (origin, face) is positive and the surface winds once around
    the origin. Then the radial projection of the surface onto a sphere about the origin is a
    local homeomorphism of degree one, hence one-to-one, and the tetrahedra tile the volume.
    ``rel_margin`` (times the bounding-box diagonal cubed) keeps nearly flat tetrahedra out,
    which MuJoCo might drop after rounding (the generated liver's smallest is 3e-7 at 50,000
    vertices).
    """
    V = np.asarray(vertices, float)
    tol = max(MJ_MINVAL, rel_margin * float(np.linalg.norm(np.ptp(V, axis=0))) ** 3)
    if (star_volumes(V, faces, origin) <= tol).any():
        return False
    return abs(float(winding_number(origin, V, faces)[0]) - 1.0) < 1e-6


def hidden_vertices(vertices: np.ndarray, faces: np.ndarray, point: np.ndarray,
                    eps: float = 1e-9) -> np.ndarray:
    """Ids of the vertices whose segment from ``point`` crosses the surface (not visible from it).

    A surface with hidden vertices is not star-shaped from the point: MuJoCo's one-origin
    tetrahedra lose those vertices. Moller-Trumbore on every (vertex, face) pair, cost N x F.
    """
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    p = np.asarray(point, float)
    T0 = V[F[:, 0]]
    e1, e2 = V[F[:, 1]] - T0, V[F[:, 2]] - T0
    s = p - T0
    q = np.cross(s, e1)  # (F, 3), independent of the ray direction
    hidden = np.zeros(len(V), bool)
    step = max(1, 2_000_000 // max(len(F), 1))
    for i0 in range(0, len(V), step):
        d = V[i0 : i0 + step] - p  # (k, 3) segment directions, t in (0, 1) reaches the vertex
        h = np.cross(d[:, None, :], e2[None])  # (k, F, 3)
        a = np.einsum("fj,kfj->kf", e1, h)
        ok = np.abs(a) > 1e-30
        inv = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
        u = inv * np.einsum("fj,kfj->kf", s, h)
        w = inv * (d @ q.T)
        t = inv * np.einsum("fj,fj->f", e2, q)[None]
        ids = np.arange(i0, i0 + len(d))[:, None]
        incident = (F[None, :, :] == ids[:, :, None]).any(axis=2)
        hit = ok & (u > eps) & (w > eps) & (u + w < 1 - eps) & (t > eps) & (t < 1 - 1e-7)
        hidden[i0 : i0 + len(d)] = (hit & ~incident).any(axis=1)
    return np.flatnonzero(hidden)


def interior_origin(vertices: np.ndarray) -> np.ndarray:
    """(3,) the point the generated liver's tetrahedra share: the vertex mean, moved to the
    middle of the inside chord along z (the liver's thickest part, the right lobe, holds it)."""
    V = np.asarray(vertices, float)
    c = V.mean(axis=0)
    near = np.linalg.norm(V[:, :2] - c[:2], axis=1) < 0.15 * np.ptp(V[:, 0])
    if near.sum() >= 2:
        c[2] = 0.5 * (V[near, 2].min() + V[near, 2].max())
    return c


#: Face sampling of :func:`segment_hits`, in median longest-edge lengths (0.4: fastest measured).
_SAMPLE_SPACING = 0.4


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product (numpy's np.cross is several times slower on (n, 3) arrays)."""
    return np.stack(
        [a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
         a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
         a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]],
        axis=1,
    )


def _face_samples(tri: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points on every face no farther than ``spacing`` from any point of it, and their face."""
    e = np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2).max(axis=1)
    k = np.maximum(1, np.ceil(e / spacing)).astype(int)
    pts, owner = [tri.mean(axis=1)], [np.arange(len(tri))]
    for kk in np.unique(k[k > 1]):
        ids = np.flatnonzero(k == kk)
        ij = np.array([(i, j) for i in range(kk + 1) for j in range(kk + 1 - i)], float) / kk
        w = np.column_stack([1.0 - ij.sum(axis=1), ij])  # (m, 3) barycentric
        pts.append(np.einsum("mk,fkd->fmd", w, tri[ids]).reshape(-1, 3))
        owner.append(np.repeat(ids, len(w)))
    return np.vstack(pts), np.concatenate(owner)


def segment_hits(
    A: np.ndarray, B: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
    exclude: np.ndarray | None = None, skip_face: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Crossings of segments A[i] -> B[i] with the faces: ``(segment ids, face ids, t in (0, 1))``.

    ``exclude`` (S, k) vertex ids per segment: faces using any of them are ignored (an edge's
    own fan); ``skip_face`` (S,) one face id per segment to ignore (a ray's own face). Each
    segment is tested only against the faces near it (a k-d tree of points sampled on the faces,
    at 0.4 of the median longest edge), so the cost is about S x (faces within reach), not S x F.
    """
    from scipy.spatial import cKDTree  # deferred: scipy.spatial (~0.3 s to import)

    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    A = np.asarray(A, float).reshape(-1, 3)
    B = np.asarray(B, float).reshape(-1, 3)
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    if len(F) == 0 or len(A) == 0:
        return empty
    tri = V[F]
    e_max = np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2).max(axis=1)
    spacing = max(_SAMPLE_SPACING * float(np.median(e_max)), 1e-12)
    # Long segments are cut into pieces of at most 4 spacings, so each query stays local.
    L = np.linalg.norm(B - A, axis=1)
    n_piece = np.maximum(1, np.ceil(L / (4.0 * spacing))).astype(int)
    if (n_piece > 1).any():
        seg_of = np.repeat(np.arange(len(A)), n_piece)
        j = np.arange(len(seg_of)) - np.repeat(np.cumsum(n_piece) - n_piece, n_piece)
        f0 = (j / n_piece[seg_of])[:, None]
        f1 = ((j + 1) / n_piece[seg_of])[:, None]
        d = (B - A)[seg_of]
        s, f, t = segment_hits(
            A[seg_of] + f0 * d, A[seg_of] + f1 * d, V, F,
            None if exclude is None else np.asarray(exclude)[seg_of],
            None if skip_face is None else np.asarray(skip_face)[seg_of],
        )
        return seg_of[s], f, (j[s] + t) / n_piece[seg_of[s]]
    samples, owner = _face_samples(tri, spacing)
    T0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    tree = cKDTree(samples)
    out_s, out_f, out_t = [], [], []
    step = 4096
    for i0 in range(0, len(A), step):
        ids = np.arange(i0, min(i0 + step, len(A)))
        mid = 0.5 * (A[ids] + B[ids])
        rad = 0.5 * np.linalg.norm(B[ids] - A[ids], axis=1) + 1.0001 * spacing
        near = tree.query_ball_point(mid, rad)
        seg = np.repeat(ids, [len(x) for x in near])
        if seg.size == 0:
            continue
        fac = owner[np.concatenate([np.asarray(x, np.int64) for x in near])]
        if len(samples) > len(F):  # a face sampled more than once: one test per pair
            pair = np.unique(seg * len(F) + fac)
            seg, fac = pair // len(F), pair % len(F)
        if exclude is not None:
            ex = np.asarray(exclude, np.int64)[seg]  # (P, k)
            own = (F[fac][:, :, None] == ex[:, None, :]).any(axis=(1, 2))
            seg, fac = seg[~own], fac[~own]
        if skip_face is not None:
            own = np.asarray(skip_face, np.int64)[seg] == fac
            seg, fac = seg[~own], fac[~own]
        d = B[seg] - A[seg]
        h = _cross(d, e2[fac])
        a = np.einsum("ij,ij->i", e1[fac], h)
        ok = np.abs(a) > 1e-30
        inv = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
        sv = A[seg] - T0[fac]
        u = inv * np.einsum("ij,ij->i", sv, h)
        q = _cross(sv, e1[fac])
        w = inv * np.einsum("ij,ij->i", d, q)
        t = inv * np.einsum("ij,ij->i", e2[fac], q)
        hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 1e-9) & (t < 1 - 1e-9)
        out_s.append(seg[hit])
        out_f.append(fac[hit])
        out_t.append(t[hit])
    if not out_s:
        return empty
    return np.concatenate(out_s), np.concatenate(out_f), np.concatenate(out_t)


def self_intersections(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(K, 2) pairs (edge's face, crossed face): an edge of the surface passes through a face it
    does not touch. Empty for an embedded surface; a fold or two overlapping parts otherwise
    (their inside is then undefined: the volume and the soft body would be wrong)."""
    F = np.asarray(faces, np.int64)
    E = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    owner = np.repeat(np.arange(len(F)), 3)
    key = np.sort(E, axis=1)
    _, first = np.unique(key, axis=0, return_index=True)
    E, owner = E[first], owner[first]
    V = np.asarray(vertices, float)
    s, f, _ = segment_hits(V[E[:, 0]], V[E[:, 1]], V, F, exclude=E)
    return np.column_stack([owner[s], f])


def face_centres_normals(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """((F, 3) centroids, (F, 3) unit outward normals) of the faces (counter-clockwise)."""
    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return tri.mean(axis=1), n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)


def inward_depth(vertices: np.ndarray, faces: np.ndarray, max_depth: float) -> np.ndarray:
    """(F,) distance from each face centroid along its inward normal to the next surface
    crossing, capped at ``max_depth`` (the local thickness of the organ under the face)."""
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    c, n = face_centres_normals(V, F)
    s, _, t = segment_hits(c, c - max_depth * n, V, F, skip_face=np.arange(len(F)))
    out = np.full(len(F), float(max_depth))
    np.minimum.at(out, s, t * max_depth)
    return out


def contact_tetrahedra(vertices: np.ndarray, faces: np.ndarray,
                       depth_fraction: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Solid tetrahedra under a surface that is not star-shaped, for contacts:
    ``(apexes (F, 3), tets (F, 4))``.

    The flex vertices of the contact body are ``vstack([apexes, vertices])``: tetrahedron ``f``
    is ``(f, F + a, F + b, F + c)`` for face ``(a, b, c)``. Each face's apex is on its inward
    normal, ``depth_fraction`` of the bounding-box diagonal deep, or 0.45 of the organ's
    thickness under the face (:func:`inward_depth`) where that is less (thin lobes, the far wall
    of a notch), so it stays inside. A solid layer under every face: a retractor pushed a few mm
    into the surface keeps the surface normal (a bare 2 mm thick triangle can flip it). Contacts
    only; the elastic model is the cell grid (:mod:`lapservo.scene.liver_flex`).
    """
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    c, n = face_centres_normals(V, F)
    h_max = depth_fraction * float(np.linalg.norm(np.ptp(V, axis=0)))
    h = np.minimum(h_max, 0.45 * inward_depth(V, F, h_max / 0.45))
    apex = c - h[:, None] * n
    return apex, np.column_stack([np.arange(len(F)), F + len(F)])


def cell_grid(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi): the trilinear grid MuJoCo spans, the vertices' bounding box."""
    V = np.asarray(vertices, float)
    return V.min(axis=0), V.max(axis=0)


def occupied_cells(vertices: np.ndarray, faces: np.ndarray, cellcount) -> np.ndarray:
    """(cx, cy, cz) bool: cells holding part of the organ (MuJoCo's rule for a dim 2 volume flex:
    cells a face's bounding box touches, plus cells enclosed by those; the rest are empty, their
    nodes carry nothing)."""
    V = np.asarray(vertices, float)
    F = np.asarray(faces, np.int64)
    cc = np.asarray(cellcount, int)
    lo, hi = cell_grid(V)
    span = np.where(hi > lo, hi - lo, 1.0)
    tri = V[F]
    c0 = np.clip(((tri.min(axis=1) - lo) / span * cc).astype(int), 0, cc - 1)
    c1 = np.clip(((tri.max(axis=1) - lo) / span * cc).astype(int), 0, cc - 1)
    has = np.zeros(tuple(cc), bool)
    for a, b in {(tuple(x), tuple(y)) for x, y in zip(c0, c1, strict=True)}:
        has[a[0] : b[0] + 1, a[1] : b[1] + 1, a[2] : b[2] + 1] = True
    outside = np.zeros_like(has)
    q = deque()
    for idx in np.ndindex(*cc):
        on_boundary = any(i == 0 or i == n - 1 for i, n in zip(idx, cc, strict=True))
        if on_boundary and not has[idx]:
            outside[idx] = True
            q.append(idx)
    while q:
        i = q.popleft()
        for ax in range(3):
            for s in (-1, 1):
                j = list(i)
                j[ax] += s
                j = tuple(j)
                if 0 <= j[ax] < cc[ax] and not has[j] and not outside[j]:
                    outside[j] = True
                    q.append(j)
    return ~outside


def trilinear_weights(points: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                      cellcount) -> tuple[np.ndarray, np.ndarray]:
    """Trilinear interpolation of points in a node grid spanning the box [lo, hi]:
    ``(node ids (P, 8), weights (P, 8))``, node ids linear, z fastest, then y, then x (MuJoCo's
    ``dof="trilinear"`` layout, ``cellcount + 1`` nodes per axis); the weights sum to 1 and
    reproduce the points from the rest nodes. Points outside the box extrapolate from the
    nearest cell."""
    P = np.asarray(points, float).reshape(-1, 3)
    cc = np.asarray(cellcount, int)
    span = np.where(hi > lo, np.asarray(hi, float) - lo, 1.0)
    t = (P - lo) / span * cc
    c = np.clip(np.floor(t).astype(int), 0, cc - 1)
    f = t - c
    ny, nz = cc[1] + 1, cc[2] + 1
    ids, w = [], []
    for i in (0, 1):
        for j in (0, 1):
            for k in (0, 1):
                ids.append(((c[:, 0] + i) * ny + (c[:, 1] + j)) * nz + (c[:, 2] + k))
                w.append((f[:, 0] if i else 1 - f[:, 0]) * (f[:, 1] if j else 1 - f[:, 1])
                         * (f[:, 2] if k else 1 - f[:, 2]))
    return np.stack(ids, axis=1), np.stack(w, axis=1)
