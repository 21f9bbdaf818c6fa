"""A user's own organ surface mesh (OBJ, STL or PLY, e.g. from a CT segmentation).

``load_organ_mesh(path) -> LiverMesh``, usable everywhere the generated liver is:

1. read with trimesh (a multi-body file keeps its largest connected component);
2. repair where that is safe: merge duplicate vertices, drop degenerate/duplicate faces and
   unreferenced vertices, fill small holes, make the winding consistent and outward;
3. check: watertight, edge-manifold (every edge in exactly two faces), positive volume, a
   plausible organ size; units are metres, centimetres or millimetres (guessed from the size
   unless ``unit_m`` is given);
4. optionally decimate (trimesh's quadric decimation when ``fast_simplification`` is installed,
   else a manifold-preserving shortest-edge collapse; kept only if still a closed manifold);
5. centre on the bounding box, add planar UVs (anterior view) and the liver regions.

Frame: the file's axes are taken as the liver frame of :mod:`lapservo.scene.liver` (x towards
the patient's left, y cranial, z anterior). Every failure raises :class:`OrganMeshError` naming the
file and what is wrong.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from lapservo.scene.liver import LiverMesh, liver_regions, vertex_normals

#: Plausible organ bounding-box diagonal range (m) after unit conversion.
SIZE_RANGE_M = (0.03, 0.6)
#: Units tried when guessing (metres per file unit), in order.
UNIT_GUESSES = ((1.0, "m"), (0.01, "cm"), (0.001, "mm"))


#: Holes with at most this many boundary edges are filled (a fan around their centroid).
MAX_HOLE_EDGES = 24


class OrganMeshError(ValueError):
    """A user mesh that cannot be used; the message names the file and the problem."""


def _largest_component(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int]:
    """The connected component (faces sharing vertices) with the most faces, and the count."""
    from scipy.sparse import coo_matrix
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


def _edge_manifold(mesh: trimesh.Trimesh) -> tuple[bool, int, int]:
    """(every edge in exactly two faces, #boundary edges, #edges in more than two faces)."""
    e = np.sort(mesh.faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return bool((counts == 2).all()), int((counts == 1).sum()), int((counts > 2).sum())


def _repair(mesh: trimesh.Trimesh, notes: list[str]) -> trimesh.Trimesh:
    n0v, n0f = len(mesh.vertices), len(mesh.faces)
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if (len(mesh.vertices), len(mesh.faces)) != (n0v, n0f):
        notes.append(
            f"cleaned {n0v}->{len(mesh.vertices)} vertices, {n0f}->{len(mesh.faces)} faces"
        )
    if not mesh.is_watertight:
        before = _edge_manifold(mesh)[1]
        mesh = fill_small_holes(mesh, MAX_HOLE_EDGES)
        after = _edge_manifold(mesh)[1]
        if after < before:
            notes.append(f"filled holes: boundary edges {before}->{after}")
    trimesh.repair.fix_winding(mesh)
    trimesh.repair.fix_inversion(mesh)
    return mesh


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


def decimate_edge_collapse(
    V: np.ndarray, F: np.ndarray, target_faces: int, max_normal_turn_deg: float = 60.0
) -> tuple[np.ndarray, np.ndarray]:
    """Shortest-edge-first collapse to the edge midpoint, keeping a closed 2-manifold.

    An edge (a, b) is collapsed only if the link condition holds (a and b share exactly the two
    opposite vertices of their two faces) and no surrounding face turns by more than
    ``max_normal_turn_deg``. Returns compacted (V, F). Pure numpy/python; used when trimesh's
    quadric decimation (``fast_simplification``) is not installed.
    """
    import heapq

    V = np.asarray(V, float).copy()
    F = np.asarray(F, np.int64).copy()
    alive = np.ones(len(F), bool)
    vf: list[set[int]] = [set() for _ in range(len(V))]
    for fi, f in enumerate(F):
        for v in f:
            vf[v].add(fi)
    cos_max = np.cos(np.radians(max_normal_turn_deg))

    def nbrs(v: int) -> set[int]:
        return {int(u) for fi in vf[v] for u in F[fi]} - {v}

    def normal(f):
        return np.cross(V[f[1]] - V[f[0]], V[f[2]] - V[f[0]])

    heap = []
    for f in F:
        for a, b in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])):
            if a < b:
                heap.append((float(np.linalg.norm(V[a] - V[b])), int(a), int(b)))
    heapq.heapify(heap)
    n_alive = len(F)
    while n_alive > target_faces and heap:
        length, a, b = heapq.heappop(heap)
        if not vf[a] or not vf[b]:
            continue
        if abs(np.linalg.norm(V[a] - V[b]) - length) > 1e-12:
            continue
        shared = vf[a] & vf[b]
        if len(shared) != 2:
            continue
        opp = {int(u) for fi in shared for u in F[fi]} - {a, b}
        if nbrs(a) & nbrs(b) != opp:
            continue
        mid = 0.5 * (V[a] + V[b])
        ok = True
        for v in (a, b):
            for fi in vf[v] - shared:
                f = F[fi].copy()
                n0 = normal(f)
                f[f == b] = a
                old = V[a].copy()
                V[a] = mid
                n1 = normal(f)
                V[a] = old
                den = np.linalg.norm(n0) * np.linalg.norm(n1)
                if den <= 0 or n0 @ n1 / den < cos_max:
                    ok = False
                    break
            if not ok:
                break
        if not ok:
            continue
        for fi in shared:
            alive[fi] = False
            for v in F[fi]:
                vf[v].discard(fi)
        n_alive -= 2
        for fi in vf[b]:
            F[fi][F[fi] == b] = a
            vf[a].add(fi)
        vf[b] = set()
        V[a] = mid
        for u in nbrs(a):
            heapq.heappush(heap, (float(np.linalg.norm(V[a] - V[u])), min(a, u), max(a, u)))
    F = F[alive]
    used = np.unique(F)
    remap = -np.ones(len(V), np.int64)
    remap[used] = np.arange(len(used))
    return V[used], remap[F]


def _decimate(mesh: trimesh.Trimesh, target_faces: int) -> trimesh.Trimesh | None:
    """Decimate to about ``target_faces``; None when the result is not a closed manifold."""
    try:
        out = mesh.simplify_quadric_decimation(face_count=int(target_faces))
    except Exception:  # fast_simplification missing: our own edge collapse
        V, F = decimate_edge_collapse(mesh.vertices, mesh.faces, target_faces)
        out = trimesh.Trimesh(V, F, process=False)
    if not (_edge_manifold(out)[0] and out.is_winding_consistent and out.volume > 0):
        return None
    return out


def load_organ_mesh(
    path: str | Path,
    unit_m: float | None = None,
    decimate_to_faces: int | None = None,
    notes: list | None = None,
) -> LiverMesh:
    """Load, check, repair, (decimate), centre and UV-map a user organ surface mesh.

    Args:
        path: .obj, .stl or .ply file.
        unit_m: metres per file unit (e.g. 0.001 for millimetres); None guesses m/cm/mm.
        decimate_to_faces: reduce to about this many faces where that keeps a closed manifold.
        notes: if given, a list that receives one line per repair/decision.
    Returns:
        LiverMesh (metres, liver frame, bounding box centred at the origin).
    Raises:
        OrganMeshError naming the file and the problem.
    """
    p = Path(path)
    notes = [] if notes is None else notes
    if p.suffix.lower() not in (".obj", ".stl", ".ply"):
        raise OrganMeshError(f"{p}: unsupported mesh format {p.suffix!r}; use .obj, .stl or .ply")
    if not p.is_file():
        raise OrganMeshError(f"{p}: file not found")
    try:
        loaded = trimesh.load(str(p), force="mesh", process=False)
    except Exception as e:  # trimesh raises many types
        raise OrganMeshError(f"{p}: cannot read the mesh ({type(e).__name__}: {e})") from e
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise OrganMeshError(f"{p}: no triangle faces found")
    mesh = trimesh.Trimesh(
        np.asarray(loaded.vertices, float), np.asarray(loaded.faces), process=False
    )
    if not np.isfinite(mesh.vertices).all():
        raise OrganMeshError(f"{p}: vertex coordinates contain NaN or infinity")
    mesh.merge_vertices()  # STL stores every triangle on its own: connect before splitting
    mesh, n_parts = _largest_component(mesh)
    if n_parts > 1:
        notes.append(f"{n_parts} separate bodies: kept the largest ({len(mesh.faces)} faces)")
    mesh = _repair(mesh, notes)
    manifold, n_boundary, n_over = _edge_manifold(mesh)
    if n_over:
        raise OrganMeshError(
            f"{p}: not manifold: {n_over} edges are shared by more than two faces "
            "(repair the segmentation surface, e.g. remesh it, before using it)"
        )
    if not mesh.is_watertight or not manifold:
        raise OrganMeshError(
            f"{p}: not watertight: {n_boundary} boundary edges remain after filling small "
            "holes (the soft body needs a closed surface)"
        )
    if not mesh.is_winding_consistent or mesh.volume <= 0:
        raise OrganMeshError(f"{p}: face winding cannot be made consistent and outward")

    diag = float(np.linalg.norm(mesh.extents))
    if unit_m is None:
        for u, name in UNIT_GUESSES:
            if SIZE_RANGE_M[0] <= diag * u <= SIZE_RANGE_M[1]:
                unit_m = u
                notes.append(f"units guessed as {name} (bounding-box diagonal {diag:.4g} {name})")
                break
        else:
            raise OrganMeshError(
                f"{p}: bounding-box diagonal {diag:.4g} file units is not a plausible organ size "
                f"in m, cm or mm ({SIZE_RANGE_M[0]}-{SIZE_RANGE_M[1]} m); set liver.mesh_unit_m"
            )
    size = diag * unit_m
    if not SIZE_RANGE_M[0] <= size <= SIZE_RANGE_M[1]:
        raise OrganMeshError(
            f"{p}: size {size:.4g} m (diagonal, with mesh_unit_m = {unit_m}) is outside the "
            f"plausible organ range {SIZE_RANGE_M} m"
        )
    mesh.apply_scale(unit_m)

    if decimate_to_faces is not None and decimate_to_faces < len(mesh.faces):
        dec = _decimate(mesh, int(decimate_to_faces))
        if dec is None:
            notes.append(
                f"decimation to {decimate_to_faces} faces would break the surface: kept "
                f"{len(mesh.faces)} faces"
            )
        else:
            notes.append(f"decimated {len(mesh.faces)} -> {len(dec.faces)} faces")
            mesh = dec

    V = np.asarray(mesh.vertices, float)
    V = V - (V.min(axis=0) + V.max(axis=0)) / 2.0
    F = np.asarray(mesh.faces, np.int64)
    ext = V.max(axis=0) - V.min(axis=0)
    uv = np.clip((V[:, :2] + ext[:2] / 2) / ext[:2], 0.0, 1.0)
    # Region rules of the generated liver, with the normal's z as the anterior/posterior cue.
    n = vertex_normals(V, F)
    S_proxy = np.column_stack([np.zeros(len(V)), np.zeros(len(V)), n[:, 2]])
    regions = liver_regions(V, S_proxy, ext)
    for name, ids in regions.items():
        if ids.size == 0:
            raise OrganMeshError(
                f"{p}: liver region {name!r} is empty for this mesh; check the "
                "axes (x left, y cranial, z anterior)"
            )
    return LiverMesh(V, F, uv, regions, name=p.name)
