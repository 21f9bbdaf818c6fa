"""Remeshing an organ surface that crosses itself or is not manifold: a voxel re-wrap.

:func:`remesh` turns a closed but broken triangle surface (a fold through itself, edges shared
by more than two faces, e.g. two parts touching along an edge) into a closed, edge-manifold,
embedded surface of about the same number of faces, and says how far it moved from the original:

1. inside or outside at every voxel centre of a grid around the surface (``voxels`` cells along
   its longest side): the winding number along rays through the voxel columns, each face
   adding +-1 where a column passes through it; nonzero is inside (a folded-through part
   counts as solid, a doubly covered one too), and each voxel takes the majority of the rays
   along x, y and z, so a few faces that do not close up spoil only their neighbourhood;
2. the occupancy smoothed (Gaussian, ``sigma_vox``) and contoured at 0.5 with marching cubes
   (scikit-image, Lewiner): a closed, manifold surface that cannot cross itself;
3. its largest piece decimated back to ``target_faces`` (fast-simplification) and the winding
   made outward;
4. the distance between the two surfaces, both ways (area-uniform points and the vertices of
   each, exactly to the other's triangles): :class:`Remeshed` ``max_m``, ``rms_m``.

Also here, for the loader (:mod:`lapservo.scene.organ_mesh`): the edge counts, the largest
connected part, :func:`fill_small_holes` and :func:`decimate`. Pure numpy / scipy / trimesh (+ scikit-image and fast-simplification);
no MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from lapservo.scene.volume import self_intersections

#: Voxels along the longest side of the surface's bounding box for the re-wrap (1.7 mm at
#: an adult liver's 21 cm; a 128 x 98 x 67 grid).
REMESH_VOXELS = 128
#: Gaussian smoothing of the occupancy before contouring (voxels).
REMESH_SIGMA_VOX = 0.7
#: Area-uniform points per surface for the distance between the original and the re-wrap.
DISTANCE_SAMPLES = 10_000


@dataclass(frozen=True)
class Remeshed:
    """A re-wrapped surface and how far it is from the original (metres, if the input was).

    vertices (V, 3), faces (F, 3) outward; pitch: the voxel size; max_m / rms_m: the largest and
    the root-mean-square distance between the surfaces, over the vertices of both, each to the
    other surface."""

    vertices: np.ndarray
    faces: np.ndarray
    pitch: float
    max_m: float
    rms_m: float


def edge_counts(faces: np.ndarray) -> tuple[bool, int, int]:
    """(every edge in exactly two faces, #boundary edges, #edges in more than two faces)."""
    e = np.sort(np.asarray(faces)[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return bool((counts == 2).all()), int((counts == 1).sum()), int((counts > 2).sum())


def largest_component(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int]:
    """The connected component (faces sharing vertices) with the most faces, and the count."""
    from scipy.sparse import coo_matrix  # deferred: scipy.sparse's import cost
    from scipy.sparse.csgraph import connected_components

    F = np.asarray(mesh.faces)
    nv = len(mesh.vertices)
    rows = np.concatenate([F[:, 0], F[:, 1], F[:, 2]])
    cols = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(nv, nv))
    n, label = connected_components(g, directed=False)
    face_label = label[F[:, 0]]
    counts = np.bincount(face_label, minlength=n)
    n_parts = int((counts > 0).sum())
    if n_parts <= 1:
        return mesh, 1
    keep = face_label == np.argmax(counts)
    m = trimesh.Trimesh(mesh.vertices, F[keep], process=False)
    m.remove_unreferenced_vertices()
    return m, n_parts


def fill_small_holes(mesh: trimesh.Trimesh, max_edges: int) -> trimesh.Trimesh:
    """Close each boundary loop of at most ``max_edges`` edges with a fan around its centroid.

    The fan triangles follow the loop's orientation so the winding stays consistent.
    """
    F = np.asarray(mesh.faces)
    directed = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    und = np.sort(directed, axis=1)
    _, inv, counts = np.unique(und, axis=0, return_inverse=True, return_counts=True)
    boundary = directed[counts[inv.reshape(-1)] == 1]
    if len(boundary) == 0:
        return mesh
    nxt: dict[int, int] = {}
    for a, b in boundary:
        if a in nxt:  # a vertex on two boundary loops: leave it to the checks
            return mesh
        nxt[int(a)] = int(b)
    V = [np.asarray(mesh.vertices, float)]
    new_faces = []
    n_v = len(V[0])
    seen: set[int] = set()
    for start in list(nxt):
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        while nxt.get(loop[-1]) is not None and nxt[loop[-1]] != start:
            loop.append(nxt[loop[-1]])
            if loop[-1] in seen or len(loop) > max_edges:
                break
            seen.add(loop[-1])
        if nxt.get(loop[-1]) != start or len(loop) > max_edges or len(loop) < 3:
            continue
        c = V[0][loop].mean(axis=0)
        V.append(c[None])
        for k in range(len(loop)):
            a, b = loop[k], loop[(k + 1) % len(loop)]
            new_faces.append([b, a, n_v])  # boundary edge a->b is used b->a by the fan
        n_v += 1
    if not new_faces:
        return mesh
    return trimesh.Trimesh(np.vstack(V), np.vstack([F, np.asarray(new_faces)]), process=False)


def decimate(mesh: trimesh.Trimesh, target_faces: int) -> trimesh.Trimesh:
    """Quadric edge-collapse decimation to about ``target_faces`` (fast-simplification).

    Raises ImportError naming the package when it is missing (it is a declared dependency).
    """
    try:
        import fast_simplification  # deferred (fast_simplification): only a mesh over budget
    except ImportError as e:  # declared in pyproject.toml; a broken install
        raise ImportError(
            "decimating an organ mesh needs the fast-simplification package "
            "(pip install fast-simplification)"
        ) from e
    V2, F2 = fast_simplification.simplify(
        np.asarray(mesh.vertices, np.float64),
        np.asarray(mesh.faces, np.int32),
        target_count=int(target_faces),
    )
    out = trimesh.Trimesh(V2, F2, process=False)
    out.merge_vertices()
    out.update_faces(out.nondegenerate_faces())
    out.remove_unreferenced_vertices()
    trimesh.repair.fix_winding(out)
    trimesh.repair.fix_inversion(out)
    return out


def _winding_along(V: np.ndarray, F: np.ndarray, lo: np.ndarray, pitch: float,
                   shape: tuple[int, int, int], axis: int) -> np.ndarray:
    """(shape) integer winding numbers at the voxel centres ``lo + (i + 1/2) pitch``, counted
    along rays parallel to ``axis`` (one per voxel column)."""
    a, b = {0: (1, 2), 1: (2, 0), 2: (0, 1)}[axis]  # (a, b, axis) right-handed
    # column positions in index units; a tiny irrational shift keeps rays off edges and vertices
    P = (V - lo) / pitch - 0.5
    P[:, a] -= 1.3e-4 * np.sqrt(2.0)
    P[:, b] -= 1.1e-4 * np.sqrt(3.0)
    T = P[F]  # (F, 3, 3)
    ua, ub, t = T[:, :, a], T[:, :, b], T[:, :, axis]
    area2 = (ua[:, 1] - ua[:, 0]) * (ub[:, 2] - ub[:, 0]) - (ua[:, 2] - ua[:, 0]) * (ub[:, 1] - ub[:, 0])
    ok = np.abs(area2) > 1e-12
    i0 = np.clip(np.ceil(ua.min(1)), 0, shape[a]).astype(np.int64)
    i1 = np.clip(np.floor(ua.max(1)), -1, shape[a] - 1).astype(np.int64)
    j0 = np.clip(np.ceil(ub.min(1)), 0, shape[b]).astype(np.int64)
    j1 = np.clip(np.floor(ub.max(1)), -1, shape[b] - 1).astype(np.int64)
    ni, nj = np.maximum(i1 - i0 + 1, 0), np.maximum(j1 - j0 + 1, 0)
    n = np.where(ok, ni * nj, 0)
    f = np.repeat(np.arange(len(F)), n)  # one candidate (face, column) per covered column
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    ci, cj = i0[f] + k // np.maximum(nj[f], 1), j0[f] + k % np.maximum(nj[f], 1)
    # barycentric coordinates of the column in the face's projection
    w1 = ((ci - ua[f, 0]) * (ub[f, 2] - ub[f, 0]) - (ua[f, 2] - ua[f, 0]) * (cj - ub[f, 0])) / area2[f]
    w2 = ((ua[f, 1] - ua[f, 0]) * (cj - ub[f, 0]) - (ci - ua[f, 0]) * (ub[f, 1] - ub[f, 0])) / area2[f]
    hit = (w1 >= 0) & (w2 >= 0) & (w1 + w2 <= 1)
    f, ci, cj, w1, w2 = f[hit], ci[hit], cj[hit], w1[hit], w2[hit]
    tz = t[f, 0] + w1 * (t[f, 1] - t[f, 0]) + w2 * (t[f, 2] - t[f, 0])
    kz = np.clip(np.floor(tz).astype(np.int64) + 1, 0, shape[axis])  # first centre past it
    sign = np.where(area2[f] < 0, 1, -1)  # normal against the ray: entering the inside
    dims = (shape[a], shape[b], shape[axis] + 1)
    delta = np.zeros(dims, np.int32)
    np.add.at(delta, (ci, cj, kz), sign)
    w = np.cumsum(delta[:, :, :-1], axis=2)
    order = np.argsort([a, b, axis])
    return np.transpose(w, order)


def occupancy(V: np.ndarray, F: np.ndarray, voxels: int = REMESH_VOXELS
              ) -> tuple[np.ndarray, np.ndarray, float]:
    """(occupancy grid (bool), its lower corner (3,), pitch): inside by the nonzero winding
    rule, the majority of the rays along x, y and z, two empty voxels of margin."""
    V = np.asarray(V, float)
    ext = V.max(0) - V.min(0)
    pitch = float(ext.max() / voxels)
    lo = V.min(0) - 2.5 * pitch
    shape = tuple(int(np.ceil(e / pitch)) + 5 for e in ext)
    votes = sum((_winding_along(V, np.asarray(F), lo, pitch, shape, ax) != 0).astype(np.int8)
                for ax in range(3))
    return votes >= 2, lo, pitch


def surface_distances(P: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(N,) distance of each point of ``P`` (N, 3) to the triangles ``V[F]``, exact: the 99 %
    of faces with the smallest radius are measured where they can beat the nearest of 8
    candidates, the largest 1 % (stretched faces) against every point."""
    from scipy.spatial import cKDTree  # deferred: scipy.spatial's import cost

    P = np.asarray(P, float)
    T = np.asarray(V, float)[np.asarray(F)]
    c = T.mean(1)
    r = np.linalg.norm(T - c[:, None], axis=2).max(1)  # a face's points are within r of c
    big = r > np.quantile(r, 0.99)
    small = np.flatnonzero(~big)
    tree = cKDTree(c[small])
    k = min(8, len(small))
    _, idx = tree.query(P, k=k)
    idx = small[np.asarray(idx).reshape(len(P), k)]
    out = _point_triangle(np.repeat(P, k, 0), T[idx.reshape(-1)]).reshape(len(P), k).min(1)
    for f in np.flatnonzero(big):
        out = np.minimum(out, _point_triangle(P, np.broadcast_to(T[f], (len(P), 3, 3))))
    cand = tree.query_ball_point(P, out + r[small].max())
    n = np.fromiter((len(x) for x in cand), np.int64, len(P))
    f = small[np.concatenate([np.asarray(x, np.int64) for x in cand])]
    i = np.repeat(np.arange(len(P)), n)
    np.minimum.at(out, i, _point_triangle(P[i], T[f]))
    return out


def _point_triangle(p: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(N,) distances of points p (N, 3) to triangles T (N, 3, 3): the closest point by
    projecting onto the plane, else onto the nearest edge."""
    a, b, c = T[:, 0], T[:, 1], T[:, 2]
    n = np.cross(b - a, c - a)
    nn = np.maximum((n * n).sum(1), 1e-300)
    q = p - ((p - a) * n).sum(1)[:, None] * n / nn[:, None]
    inside = np.ones(len(p), bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= (np.cross(v - u, q - u) * n).sum(1) >= 0
    d = np.where(inside, np.linalg.norm(p - q, axis=1), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        e = v - u
        s = np.clip(((p - u) * e).sum(1) / np.maximum((e * e).sum(1), 1e-300), 0.0, 1.0)
        d = np.minimum(d, np.linalg.norm(p - (u + s[:, None] * e), axis=1))
    return d


def _clean(mesh: trimesh.Trimesh) -> bool:
    """Closed, edge-manifold, outward and embedded."""
    manifold, n_boundary, _ = edge_counts(mesh.faces)
    return (manifold and n_boundary == 0 and mesh.is_winding_consistent and mesh.volume > 0
            and not len(self_intersections(mesh.vertices, mesh.faces)))


def _decimated_clean(mesh: trimesh.Trimesh, target_faces: int) -> trimesh.Trimesh:
    """``mesh`` decimated to about ``target_faces`` and clean (:func:`_clean`). An edge collapse
    now and then pinches the surface (an edge in four faces); the target is then nudged up
    (x1.05, x1.1, x1.25, x1.5, x2, x3), and the contour itself is kept if none is clean."""
    centre = mesh.bounds.mean(axis=0)
    centred = trimesh.Trimesh(mesh.vertices - centre, mesh.faces, process=False)
    for factor in (1.0, 1.05, 1.1, 1.25, 1.5, 2.0, 3.0):
        target = int(target_faces * factor)
        if target >= len(mesh.faces):
            break
        out = decimate(centred, target)
        if _clean(out):
            out.apply_translation(centre)
            return out
    return mesh


def remesh(V: np.ndarray, F: np.ndarray, target_faces: int, voxels: int = REMESH_VOXELS,
           sigma_vox: float = REMESH_SIGMA_VOX) -> Remeshed:
    """The voxel re-wrap of the surface (V, F), decimated to about ``target_faces`` (module
    docstring). Raises ValueError when nothing is inside (an open or inside-out surface)."""
    from scipy.ndimage import binary_closing, binary_opening, gaussian_filter  # scipy: deferred
    from skimage.measure import marching_cubes  # deferred: scikit-image, only for a repair

    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    occ, lo, pitch = occupancy(V, F, voxels)
    if not occ.any():
        raise ValueError("the surface encloses no volume (nothing inside it)")
    # parts thinner than about two voxels (a folded-through sliver, a pinched tube) would be
    # pinched by the decimation: open, then close the occupancy with one voxel
    occ = binary_closing(binary_opening(occ, iterations=1), iterations=1)
    field = gaussian_filter(occ.astype(np.float32), sigma_vox, mode="constant")
    Vm, Fm, _, _ = marching_cubes(field, 0.5, spacing=(pitch,) * 3, allow_degenerate=False)
    mesh = trimesh.Trimesh(Vm + lo + 0.5 * pitch, Fm, process=False)
    mesh.merge_vertices()
    mesh, _ = largest_component(mesh)
    if mesh.volume < 0:
        mesh.invert()
    mesh = _decimated_clean(mesh, target_faces)
    Vr, Fr = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
    max_m, rms_m = surface_distance(V, F, Vr, Fr)
    return Remeshed(Vr, Fr, pitch, max_m, rms_m)


def surface_distance(V: np.ndarray, F: np.ndarray, V2: np.ndarray, F2: np.ndarray,
                     samples: int = DISTANCE_SAMPLES) -> tuple[float, float]:
    """(max, RMS) distance between two surfaces, both ways: the vertices and ``samples``
    area-uniform points (fixed seed) of each, exactly to the other's triangles. Area-weighted,
    so a large removed or added sheet counts by its area, not by its few vertices."""
    def points(Vx, Fx, seed):
        m = trimesh.Trimesh(Vx, Fx, process=False)
        return np.vstack([Vx, trimesh.sample.sample_surface(m, samples, seed=seed)[0]]), len(Vx)

    P, nv = points(V, F, 1)
    Q, nv2 = points(V2, F2, 2)
    d1 = surface_distances(P, V2, F2)
    d2 = surface_distances(Q, V, F)
    mx = float(max(d1.max(), d2.max()))
    rms = float(np.sqrt((np.mean(d1[nv:] ** 2) + np.mean(d2[nv2:] ** 2)) / 2))
    return mx, rms
