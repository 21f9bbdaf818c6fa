"""A user's own organ surface mesh (OBJ, STL or PLY, e.g. from a CT segmentation).

``load_organ_mesh(path) -> LiverMesh``, usable everywhere the generated liver is. Everything the
soft-body build needs is checked here, before anything is built; a mesh that cannot work raises
:class:`OrganMeshError` with the file, what is wrong and what is allowed:

1. read with trimesh (a multi-body file keeps its largest connected component);
2. repair where that is safe: merge duplicate vertices, drop degenerate/duplicate faces and
   unreferenced vertices, fill small holes, make the winding consistent and outward (each a
   note);
3. check: watertight, edge-manifold (every edge in exactly two faces), positive volume;
4. units: metres, centimetres or millimetres, guessed from the size (the guess is a note) unless
   ``unit_m`` (``liver.mesh_unit_m``) is given; an organ size outside 3-60 cm is refused, a size
   implausible for an adult liver is a warning;
5. face budget: above :data:`MAX_FACES` faces (or ``decimate_to_faces``) the mesh is decimated
   with fast-simplification (quadric edge collapse), with a progress note, and checked again;
6. no self-intersections (the enclosed volume, hence the mass and the stiffness of the cells,
   would be undefined);
7. a surface that is not manifold (3) or crosses itself (6): with ``repair="auto"``
   (``liver.repair``, the default) it is remeshed by a voxel re-wrap decimated back to the face
   target (:func:`lapservo.scene.mesh_repair.remesh`), with a note giving its distance from the
   original (max and RMS, mm); with ``"off"`` it is refused;
8. centre on the bounding box, add planar UVs (anterior view) and the liver regions, which must
   all be non-empty.

Concave surfaces that are not star-shaped (real livers) are fine: the soft body embeds the
surface in a trilinear volume grid (:mod:`lapservo.scene.liver_flex`), every vertex kept. The
last check needs the compiled stiffness: the scene builder refuses a soft body the explicit step
cannot integrate (:func:`lapservo.scene.liver_flex.check_stability`) before any step.

Frame: the file's axes are taken as the liver frame of :mod:`lapservo.scene.liver` (x towards
the patient's left, y cranial, z anterior). Notes (one line per repair or decision) go to
``notes`` and, as they happen, to ``log`` (the scene builder prints them on stderr).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from lapservo.errors import OrganMeshError  # noqa: F401 - re-exported here
from lapservo.scene import mesh_repair, volume
from lapservo.scene.liver import LiverMesh, liver_regions, vertex_normals
from lapservo.scene.mesh_repair import decimate, fill_small_holes  # noqa: F401 - re-exported
from lapservo.scene.mesh_repair import edge_counts as _edge_counts
from lapservo.scene.mesh_repair import largest_component as _largest_component

#: ``liver.repair`` values: ``auto`` remeshes a self-intersecting or non-manifold surface
#: (:func:`lapservo.scene.mesh_repair.remesh`), ``off`` refuses it.
REPAIR_MODES = ("auto", "off")

#: Plausible organ bounding-box diagonal range (m) after unit conversion; outside it the mesh is
#: refused (the units are wrong).
SIZE_RANGE_M = (0.03, 0.6)
#: Bounding-box diagonal range (m) of an adult liver (the generated one: 21 x 16 x 11 cm, 0.29 m;
#: docs/method.md parameters: 20-22.5 x 15-17.5 x 10-12.5 cm); outside it a warning.
LIVER_DIAG_RANGE_M = (0.18, 0.42)
#: Units tried when guessing (metres per file unit), in order.
UNIT_GUESSES = ((1.0, "m"), (0.01, "cm"), (0.001, "mm"))
#: Face budget: a mesh with more faces is decimated to this many (fast-simplification). About
#: the thesis-scale liver (12,226 vertices, 24,448 faces: build 1.0 s, step 1.9 ms on 2 cores);
#: 50,000 faces step at 5.3 ms, 200,000 exhaust MuJoCo's arena (docs/scene.md, "User organ
#: meshes").
MAX_FACES = 25_000
#: The most faces an explicit ``liver.decimate_to_faces`` may keep (100,000 faces: build 3.9 s,
#: step 12 ms; MuJoCo's default arena runs out at 200,000).
MAX_FACES_HARD = 100_000
#: Fewer vertices than this (the generated liver's minimum) is a warning: KLT tracking picks
#: ~120 vertices in view.
MIN_VERTICES = 100


#: Holes with at most this many boundary edges are filled (a fan around their centroid).
MAX_HOLE_EDGES = 24


def stderr_log(line: str) -> None:
    """The scene builder's ``log``: one ``lapservo: organ mesh: ...`` line on stderr."""
    print(f"lapservo: organ mesh: {line}", file=sys.stderr, flush=True)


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
        before = _edge_counts(mesh.faces)[1]
        mesh = fill_small_holes(mesh, MAX_HOLE_EDGES)
        after = _edge_counts(mesh.faces)[1]
        if after < before:
            notes.append(f"filled holes: boundary edges {before}->{after}")
    F0 = _rotated(np.asarray(mesh.faces))
    trimesh.repair.fix_winding(mesh)
    trimesh.repair.fix_inversion(mesh)
    flipped = int((_rotated(np.asarray(mesh.faces)) != F0).any(axis=1).sum())
    if flipped:
        notes.append(f"fixed the face winding: {flipped} of {len(mesh.faces)} faces flipped to "
                     "one consistent, outward orientation")
    return mesh


def _rotated(F: np.ndarray) -> np.ndarray:
    """Each face's vertex cycle started at its smallest index (the same orientation compares
    equal, a flipped face does not)."""
    k = np.argmin(F, axis=1)[:, None]
    return np.take_along_axis(F, (k + np.arange(3)) % 3, axis=1)


def _closed_manifold(mesh: trimesh.Trimesh) -> str | None:
    """None for a closed, edge-manifold, consistently outward surface, else what is wrong."""
    manifold, n_boundary, n_over = _edge_counts(mesh.faces)
    if n_over:
        return (f"not manifold: {n_over} edges are shared by more than two faces (every edge "
                "must be in exactly two faces)")
    if not mesh.is_watertight or not manifold:
        return f"not watertight: {n_boundary} boundary edges (the soft body needs a closed surface)"
    if not mesh.is_winding_consistent or mesh.volume <= 0:
        return "face winding cannot be made consistent and outward"
    return None


def load_organ_mesh(
    path: str | Path,
    unit_m: float | None = None,
    decimate_to_faces: int | None = None,
    notes: list | None = None,
    cellcount: tuple[int, int, int] = (3, 3, 2),
    log=None,
    max_faces: int = MAX_FACES,
    repair: str = "auto",
) -> LiverMesh:
    """Load, check, repair, (decimate), centre and UV-map a user organ surface mesh.

    Args:
        path: .obj, .stl or .ply file.
        unit_m: metres per file unit (e.g. 0.001 for millimetres; ``liver.mesh_unit_m``); None
            guesses m/cm/mm from the size.
        decimate_to_faces: reduce to about this many faces (``liver.decimate_to_faces``, at most
            :data:`MAX_FACES_HARD`); None decimates only above ``max_faces``, to ``max_faces``.
        notes: if given, a list that receives one line per repair/decision; warnings start
            with ``"warning: "``.
        cellcount: the soft body's trilinear cells (``liver.cellcount``), for the embedding note.
        log: callable receiving each note as it happens (progress), e.g. :func:`stderr_log`.
        max_faces: the face budget (:data:`MAX_FACES`).
        repair: ``liver.repair``: ``"auto"`` remeshes a self-intersecting or non-manifold
            surface (a note gives its distance from the original), ``"off"`` refuses it.
    Returns:
        LiverMesh (metres, liver frame, bounding box centred at the origin).
    Raises:
        OrganMeshError naming the file, the problem and what is allowed.
    """
    p = Path(path)
    notes = [] if notes is None else notes

    def note(line: str) -> None:
        notes.append(line)
        if log is not None:
            log(f"{p.name}: {line}")

    if repair not in REPAIR_MODES:
        raise OrganMeshError(f"{p}: liver.repair = {repair!r}; allowed: {' | '.join(REPAIR_MODES)}")
    mesh = _read(p, note)
    broken = _closed_manifold(mesh)
    if broken and not (broken.startswith("not manifold") and repair == "auto"):
        hint = (" after filling holes of up to "
                f"{MAX_HOLE_EDGES} edges" if broken.startswith("not watertight") else "")
        raise OrganMeshError(f"{p}: {broken}{hint}; " + _advice(broken, repair))
    unit_m = _units(p, mesh, unit_m, note)
    mesh.apply_scale(unit_m)
    target, limit = _face_target(p, mesh, decimate_to_faces, max_faces, note)
    if not broken:
        if target is not None and target < len(mesh.faces):
            mesh = _decimated(p, mesh, target, max(limit, target), note)
        broken = _crossings(mesh, unit_m)
        if broken and repair == "off":
            raise OrganMeshError(
                f"{p}: {broken}: its inside, hence the soft body's volume, mass and stiffness, "
                "is undefined; " + _advice(broken, repair)
                + (", or decimate less (raise liver.decimate_to_faces)"
                   if any(n.startswith("decimated") for n in notes) else "")
            )
    if broken:
        mesh = _remeshed(p, mesh, broken, min(target or len(mesh.faces), limit), note)
    if len(mesh.vertices) < MIN_VERTICES:
        note(f"warning: only {len(mesh.vertices)} vertices (the generated liver has at least "
             f"{MIN_VERTICES}); the tracker may find too few in view")
    return _liver_mesh(p, mesh, cellcount, note)


def _advice(problem: str, repair: str) -> str:
    if repair == "off" and (problem.startswith("not manifold") or "intersects" in problem):
        return ('set liver.repair = "auto" to remesh it (a voxel re-wrap), or repair the '
                "surface yourself (e.g. remesh it)")
    return "repair the surface (e.g. remesh it)"


def _read(p: Path, note) -> trimesh.Trimesh:
    """The file's largest connected part, cleaned, holes filled, winding made outward."""
    if p.suffix.lower() not in (".obj", ".stl", ".ply"):
        raise OrganMeshError(f"{p}: unsupported mesh format {p.suffix!r}; use .obj, .stl or .ply")
    if not p.is_file():
        raise OrganMeshError(f"{p}: file not found")
    try:
        loaded = trimesh.load(str(p), force="mesh", process=False)
    except Exception as e:  # noqa: BLE001 - trimesh raises many types, none of them its own
        raise OrganMeshError(f"{p}: cannot read the mesh ({type(e).__name__}: {e})") from e
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise OrganMeshError(f"{p}: no triangle faces found (a closed triangle surface is needed)")
    mesh = trimesh.Trimesh(
        np.asarray(loaded.vertices, float), np.asarray(loaded.faces), process=False
    )
    if not np.isfinite(mesh.vertices).all():
        raise OrganMeshError(f"{p}: vertex coordinates contain NaN or infinity")
    mesh.merge_vertices()  # STL stores every triangle on its own: connect before splitting
    mesh, n_parts = _largest_component(mesh)
    if n_parts > 1:
        note(f"{n_parts} separate bodies: kept the largest ({len(mesh.faces)} faces)")
    repairs: list[str] = []
    mesh = _repair(mesh, repairs)
    for r in repairs:
        note(r)
    return mesh


def _face_target(p: Path, mesh: trimesh.Trimesh, decimate_to_faces: int | None,
                 max_faces: int, note) -> tuple[int | None, int]:
    """(faces to decimate to, or None; the most faces allowed)."""
    if decimate_to_faces:
        if not 4 <= decimate_to_faces <= MAX_FACES_HARD:
            raise OrganMeshError(
                f"{p}: liver.decimate_to_faces = {decimate_to_faces} is not allowed; allowed 0 "
                f"(automatic: decimate above {max_faces} faces) or 4-{MAX_FACES_HARD}"
            )
        return int(decimate_to_faces), int(decimate_to_faces)
    if len(mesh.faces) > max_faces:
        note(f"{len(mesh.faces)} faces is above the face budget of {max_faces} "
             "(liver.decimate_to_faces = 0: automatic)")
        return max_faces, max_faces
    return None, max_faces


def _crossings(mesh: trimesh.Trimesh, unit_m: float) -> str | None:
    """None for an embedded surface, else where it crosses itself (file units)."""
    crossings = volume.self_intersections(mesh.vertices, mesh.faces)
    if not len(crossings):
        return None
    at = np.asarray(mesh.vertices)[mesh.faces[crossings[0, 1]]].mean(axis=0) / unit_m
    return (f"the surface intersects itself ({len(crossings)} edge/face crossings, e.g. near "
            f"({at[0]:.4g}, {at[1]:.4g}, {at[2]:.4g}) file units)")


def _remeshed(p: Path, mesh: trimesh.Trimesh, why: str, target: int, note) -> trimesh.Trimesh:
    """The voxel re-wrap of a broken surface (liver.repair = "auto"), with a note before and
    one after (size, distance from the original); refused if the result is not clean."""
    note(f"{why}: remeshing it (voxel re-wrap, liver.repair = \"auto\") ...")
    t0 = time.perf_counter()
    try:
        r = mesh_repair.remesh(mesh.vertices, mesh.faces, target)
    except ValueError as e:
        raise OrganMeshError(f"{p}: {why}; the automatic repair failed ({e}); repair the "
                             "surface yourself (e.g. remesh it)") from e
    out = trimesh.Trimesh(r.vertices, r.faces, process=False)
    problem = _closed_manifold(out) or _crossings(out, 1.0)
    if problem:
        raise OrganMeshError(f"{p}: {why}; the automatic repair left a surface that is "
                             f"{problem}; repair the surface yourself (e.g. remesh it)")
    note(f"repaired (remeshed): {len(out.vertices)} vertices, {len(out.faces)} faces (target "
         f"{target}), voxel "
         f"{r.pitch * 1e3:.2f} mm, in {time.perf_counter() - t0:.1f} s; distance from the "
         f"original surface: max {r.max_m * 1e3:.2f} mm, RMS {r.rms_m * 1e3:.2f} mm")
    return out


def _liver_mesh(p: Path, mesh: trimesh.Trimesh, cellcount, note) -> LiverMesh:
    """Centred, planar UVs, the liver regions (all non-empty), the embedding note."""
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
                "axes (x towards the patient's left, y cranial, z anterior)"
            )
    _embedding_note(V, F, cellcount, note)
    return LiverMesh(V, F, uv, regions, name=p.name)


def _units(p: Path, mesh: trimesh.Trimesh, unit_m: float | None, note) -> float:
    """Metres per file unit: given, or guessed from the size (noted); refused when the organ
    size is implausible, a warning when it is implausible for a liver."""
    diag = float(np.linalg.norm(mesh.extents))
    if unit_m is None:
        for u, name in UNIT_GUESSES:
            if SIZE_RANGE_M[0] <= diag * u <= SIZE_RANGE_M[1]:
                unit_m = u
                note(
                    f"units guessed as {name} (bounding-box diagonal {diag:.4g} {name} = "
                    f"{diag * u:.3f} m); set liver.mesh_unit_m (metres per file unit, e.g. "
                    "0.001 for mm) to override"
                )
                break
        else:
            raise OrganMeshError(
                f"{p}: bounding-box diagonal {diag:.4g} file units is not a plausible organ size "
                f"in m, cm or mm ({SIZE_RANGE_M[0]}-{SIZE_RANGE_M[1]} m); set "
                "liver.mesh_unit_m (metres per file unit, e.g. 0.001 for millimetres)"
            )
    else:
        note(f"units: {unit_m} m per file unit (liver.mesh_unit_m)")
    size = diag * unit_m
    if not SIZE_RANGE_M[0] <= size <= SIZE_RANGE_M[1]:
        raise OrganMeshError(
            f"{p}: size {size:.4g} m (diagonal, with mesh_unit_m = {unit_m}) is outside the "
            f"plausible organ range {SIZE_RANGE_M} m; check liver.mesh_unit_m"
        )
    if not LIVER_DIAG_RANGE_M[0] <= size <= LIVER_DIAG_RANGE_M[1]:
        ext = np.asarray(mesh.extents) * unit_m * 100
        note(
            f"warning: organ size {ext[0]:.1f} x {ext[1]:.1f} x {ext[2]:.1f} cm (diagonal "
            f"{size:.3f} m) is implausible for an adult liver (diagonal "
            f"{LIVER_DIAG_RANGE_M[0]}-{LIVER_DIAG_RANGE_M[1]} m, about 21 x 16 x 11 cm); "
            "check the units (liver.mesh_unit_m)"
        )
    return float(unit_m)


def _decimated(p: Path, mesh: trimesh.Trimesh, target: int, max_faces: int,
               note) -> trimesh.Trimesh:
    """Decimate with a progress note before and after; refuse a result that is not closed or
    still above the budget."""
    n0 = len(mesh.faces)
    note(f"decimating {n0} -> {target} faces (fast-simplification, quadric edge collapse) ...")
    t0 = time.perf_counter()
    try:
        out = decimate(mesh, target)
    except ImportError as e:
        raise OrganMeshError(f"{p}: {e}") from e
    problem = _closed_manifold(out)
    if problem:
        raise OrganMeshError(
            f"{p}: decimation {n0} -> {target} faces broke the surface ({problem}); decimate it "
            f"yourself to at most {max_faces} faces, or raise liver.decimate_to_faces"
        )
    if len(out.faces) > 1.1 * max_faces:
        raise OrganMeshError(
            f"{p}: decimation reached only {len(out.faces)} faces, above {max_faces}; "
            "decimate it yourself"
        )
    note(f"decimated {n0} -> {len(out.faces)} faces in {time.perf_counter() - t0:.2f} s")
    return out


def _embedding_note(V: np.ndarray, F: np.ndarray, cellcount, note) -> None:
    """Note how the surface sits in the trilinear grid: star-shaped or not, empty cells."""
    o = volume.interior_origin(V)
    occupied = volume.occupied_cells(V, F, cellcount)
    shape = ("star-shaped from its centre" if volume.is_star_shaped_from(V, F, o)
             else "not star-shaped from its centre")
    note(
        f"{len(V)} vertices, {len(F)} faces, {shape}: embedded in {int(occupied.sum())} of "
        f"{occupied.size} trilinear cells {tuple(int(c) for c in cellcount)}, every vertex kept"
    )
