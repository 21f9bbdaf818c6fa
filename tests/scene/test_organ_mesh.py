"""User organ meshes: units, repair, clear errors, decimation, used by the scene."""

from dataclasses import replace

import numpy as np
import pytest
import trimesh

from lapservo.scene.liver import generate_liver_mesh
from lapservo.scene.organ_mesh import OrganMeshError, load_organ_mesh


def _export(tmp_path, name, V, F):
    p = tmp_path / name
    trimesh.Trimesh(V, F, process=False).export(str(p))
    return p


def test_stl_in_millimetres_loads_in_metres(tmp_path):
    src = generate_liver_mesh(800)
    p = _export(tmp_path, "liver_mm.stl", src.vertices * 1000.0 + 50.0, src.faces)
    notes = []
    m = load_organ_mesh(p, notes=notes)
    assert any("mm" in n for n in notes)
    np.testing.assert_allclose(m.extent_m(), src.extent_m(), rtol=1e-4)
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_watertight and tm.volume > 0
    assert m.uv.shape == (m.n_vertices, 2)
    assert m.regions["superior_medial"].size > 0 and m.regions["posterior_inferior"].size > 0


def test_inverted_faces_and_small_hole_are_repaired(tmp_path):
    src = generate_liver_mesh(800)
    F = src.faces[:, [0, 2, 1]][1:]  # inside-out, one face missing
    p = _export(tmp_path, "hole.ply", src.vertices, F)
    notes = []
    m = load_organ_mesh(p, notes=notes)
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_watertight and tm.volume > 0
    assert any("filled holes" in n for n in notes)
    assert any(n.startswith("fixed the face winding: ") for n in notes)  # inside-out: a note


def test_mixed_winding_is_fixed_with_a_note_counting_the_flipped_faces(tmp_path):
    src = generate_liver_mesh(800)
    F = src.faces.copy()
    flip = np.random.default_rng(3).random(len(F)) < 0.3
    F[flip] = F[flip][:, [0, 2, 1]]
    lines: list[str] = []
    m = load_organ_mesh(_export(tmp_path, "mixed.ply", src.vertices, F), log=lines.append)
    assert f"mixed.ply: fixed the face winding: {flip.sum()} of {len(F)} faces flipped" in \
        " ".join(lines)
    np.testing.assert_array_equal(np.sort(m.faces, axis=1), np.sort(src.faces, axis=1))
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_winding_consistent and tm.volume > 0
    clean: list[str] = []
    load_organ_mesh(_export(tmp_path, "clean.ply", src.vertices, src.faces), notes=clean)
    assert not any("winding" in n for n in clean)  # nothing repaired: no note


def test_open_surface_is_rejected(tmp_path):
    src = generate_liver_mesh(800)
    keep = src.vertices[src.faces].mean(axis=1)[:, 2] > 0  # anterior half only: a huge hole
    p = _export(tmp_path, "open.obj", src.vertices, src.faces[keep])
    with pytest.raises(OrganMeshError, match="open.obj: not watertight"):
        load_organ_mesh(p)


def test_implausible_size_and_bad_files(tmp_path):
    src = generate_liver_mesh(300)
    p = _export(tmp_path, "huge.stl", src.vertices * 1e6, src.faces)
    with pytest.raises(OrganMeshError, match="huge.stl: bounding-box diagonal"):
        load_organ_mesh(p)
    with pytest.raises(OrganMeshError, match="outside the plausible"):
        load_organ_mesh(_export(tmp_path, "ok.stl", src.vertices, src.faces), unit_m=0.001)
    with pytest.raises(OrganMeshError, match="file not found"):
        load_organ_mesh(tmp_path / "absent.obj")
    with pytest.raises(OrganMeshError, match="unsupported mesh format"):
        load_organ_mesh(tmp_path / "liver.vtk")
    bad = tmp_path / "garbage.obj"
    bad.write_text("this is not a mesh\n")
    with pytest.raises(OrganMeshError, match="garbage.obj"):
        load_organ_mesh(bad)


def test_decimation_keeps_a_closed_surface(tmp_path):
    src = generate_liver_mesh(3000)
    p = _export(tmp_path, "fine.stl", src.vertices, src.faces)
    notes = []
    m = load_organ_mesh(p, decimate_to_faces=2000, notes=notes)
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_watertight and tm.volume > 0
    assert 1500 <= m.n_faces <= 2300 < src.n_faces
    assert any("decimated" in n for n in notes)
    assert abs(tm.volume - 1.25e-3) / 1.25e-3 < 0.05


def test_user_mesh_scene_builds_and_renders(tmp_path):
    from lapservo.config import ArmSection, LiverSection, SceneConfig
    from lapservo.scene import build_scene

    src = generate_liver_mesh(700, seed=5)
    p = _export(tmp_path, "patient.obj", src.vertices * 100.0, src.faces)  # centimetres
    cfg = replace(SceneConfig(), arm=ArmSection(kind="free"),
                  liver=LiverSection(source=str(p)))
    sc = build_scene(cfg)
    assert sc.liver.name == "patient.obj"
    with sc.renderer(160, 120) as r:
        f = r.render(sc.data)
    assert f.seg_liver.mean() > 0.3
    for _ in range(200):
        sc.step()
    assert np.isfinite(sc.liver_surface_vertices_world()).all()


@pytest.mark.slow
def test_large_mesh_is_decimated_to_the_budget_with_progress_lines(tmp_path):
    """The 200k-face case of the issue: fast-simplification to MAX_FACES (0.8 s here for the
    decimation itself on 2 shared cores; the pure-Python edge collapse took 319 s)."""
    import time

    from lapservo.scene.organ_mesh import MAX_FACES

    src = generate_liver_mesh(100_000)  # 199,996 faces
    p = _export(tmp_path, "big.ply", src.vertices * 1000.0, src.faces)
    lines: list[str] = []
    t0 = time.perf_counter()
    m = load_organ_mesh(p, log=lines.append)
    print(f"load + decimate {src.n_faces} faces: {time.perf_counter() - t0:.1f} s", lines)
    assert 0.9 * MAX_FACES <= m.n_faces <= MAX_FACES
    assert any("decimating 199996 -> 25000 faces (fast-simplification" in s for s in lines)
    assert any("decimated 199996 -> " in s and " s" in s for s in lines)
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_watertight and tm.volume > 0
    assert abs(tm.volume - 1.25e-3) / 1.25e-3 < 0.05
    with pytest.raises(OrganMeshError, match=r"decimate_to_faces = 500000 is not allowed; allowed 0"):
        load_organ_mesh(p, decimate_to_faces=500_000)


def test_units_guess_is_printed_and_an_unlikely_liver_size_warned(tmp_path, capsys):
    from lapservo.config import ArmSection, LiverSection, SceneConfig
    from lapservo.scene.compose import load_liver_mesh

    src = generate_liver_mesh(400)
    p = _export(tmp_path, "small_liver.stl", src.vertices * 500.0, src.faces)  # half size, mm
    cfg = replace(SceneConfig(), arm=ArmSection(kind="free"), liver=LiverSection(source=str(p)))
    m = load_liver_mesh(cfg)  # the scene builder's call: notes on stderr
    err = capsys.readouterr().err
    assert "lapservo: organ mesh: small_liver.stl: units guessed as mm" in err
    assert "set liver.mesh_unit_m" in err
    assert "warning: organ size 10.5 x 8.0 x 5.5 cm" in err and "implausible for an adult liver" in err
    np.testing.assert_allclose(m.extent_m(), src.extent_m() / 2, rtol=1e-4)
    notes: list[str] = []
    load_organ_mesh(p, unit_m=0.002, notes=notes)  # explicit: no guess, no warning
    assert notes[0] == "units: 0.002 m per file unit (liver.mesh_unit_m)"
    assert not any(n.startswith("warning") for n in notes)


def test_self_intersecting_mesh_is_refused_with_repair_off_before_the_build(tmp_path, monkeypatch):
    from lapservo.config import ArmSection, LiverSection, SceneConfig
    from lapservo.scene import build_scene, compose

    src = generate_liver_mesh(600)
    V = src.vertices.copy()
    top = np.argmax(V[:, 2])
    V[top, 2] -= 0.2  # one anterior vertex pulled through the posterior face: a fold
    p = _export(tmp_path, "folded.obj", V, src.faces)
    with pytest.raises(OrganMeshError, match=r"folded.obj: the surface intersects itself.*"
                       r"set liver.repair = \"auto\" to remesh it"):
        load_organ_mesh(p, repair="off")

    def no_build(*a, **k):
        raise AssertionError("the scene build started")

    monkeypatch.setattr(compose.mjcf, "from_path", no_build)
    cfg = replace(SceneConfig(), arm=ArmSection(kind="jaco"),
                  liver=LiverSection(source=str(p), repair="off"))
    with pytest.raises(OrganMeshError, match="intersects itself.*repair the surface"):
        build_scene(cfg)


def _folded(n=1500):
    """The generated liver with an anterior patch (1.5 cm radius) at its thinnest place pushed
    4 mm through the posterior surface: a fold that crosses the surface in a few places."""
    from scipy.spatial import cKDTree

    src = generate_liver_mesh(n)
    V = src.vertices.copy()
    ant, post = np.flatnonzero(V[:, 2] > 0.01), np.flatnonzero(V[:, 2] < 0.0)
    tree = cKDTree(V[post, :2])
    thick = np.array([V[i, 2] - V[post[js], 2].min() if (js := tree.query_ball_point(V[i, :2], 0.006))
                      else np.inf for i in ant])
    i = ant[np.argmin(thick)]
    c = V[i]
    w = (np.clip(1 - np.linalg.norm(V[:, :2] - c[:2], axis=1) / 0.015, 0, 1)
         * (V[:, 2] > c[2] - 0.01) * (np.linalg.norm(V - c, axis=1) < 0.03))
    V[:, 2] -= (thick.min() + 0.004) * w**2
    return src, V


def _with_ear(src):
    """The liver and a closed ball (an icosphere, 4.7 cm across here) outside it that
    shares one anterior edge with it: that edge is in four faces (not manifold). Returns
    (vertices, faces, the ball's volume)."""
    V, F = src.vertices, src.faces
    f = int(np.argmax(V[F].mean(axis=1)[:, 2]))
    a, b, c = F[f]
    n = np.cross(V[b] - V[a], V[c] - V[a])
    ball = trimesh.creation.icosphere(subdivisions=1)
    p, q = ball.edges_unique[0]
    S = np.asarray(ball.vertices)
    scale = np.linalg.norm(V[b] - V[a]) / np.linalg.norm(S[q] - S[p])

    def frame(e, u):
        e = e / np.linalg.norm(e)
        u = u - (u @ e) * e
        u /= np.linalg.norm(u)
        return np.column_stack([e, u, np.cross(e, u)])

    ms = (S[p] + S[q]) / 2
    R = frame(V[b] - V[a], n) @ frame(S[q] - S[p], -ms).T  # the ball's centre along the normal
    W = (S - ms) @ R.T * scale + (V[a] + V[b]) / 2
    idx = np.arange(len(S)) + len(V)
    idx[p], idx[q] = a, b
    keep = np.setdiff1d(np.arange(len(S)), [p, q])
    remap = np.full(len(S), -1)
    remap[keep] = len(V) + np.arange(len(keep))
    remap[p], remap[q] = a, b
    ear = remap[np.asarray(ball.faces)]
    return np.vstack([V, W[keep]]), np.vstack([F, ear]), float(ball.volume * scale**3)


def _reported(notes):
    import re

    (line,) = [n for n in notes if n.startswith("repaired (remeshed)")]
    mx, rms = map(float, re.search(r"max ([\d.]+) mm, RMS ([\d.]+) mm", line).groups())
    return mx, rms


def _two_way_sampled_mm(A, B):
    """Independent estimate of the surfaces' distance (mm): dense samples of each, nearest
    sample of the other (max, RMS)."""
    from scipy.spatial import cKDTree

    def pts(m, k, seed):
        return trimesh.sample.sample_surface(m, k, seed=seed)[0]

    d = np.concatenate([cKDTree(pts(B, 200_000, 1)).query(pts(A, 20_000, 2))[0],
                        cKDTree(pts(A, 200_000, 3)).query(pts(B, 20_000, 4))[0]])
    return d.max() * 1e3, np.sqrt(np.mean(d * d)) * 1e3


def test_a_folded_mesh_is_refused_with_off_and_remeshed_with_auto(tmp_path):
    from lapservo.scene import volume

    src, V = _folded()
    assert len(volume.self_intersections(V, src.faces)) > 0
    p = _export(tmp_path, "fold.obj", V, src.faces)
    with pytest.raises(OrganMeshError, match=r"fold.obj: the surface intersects itself"):
        load_organ_mesh(p, unit_m=1.0, repair="off")
    notes: list[str] = []
    m = load_organ_mesh(p, unit_m=1.0, notes=notes)  # auto is the default
    assert any(n.startswith("the surface intersects itself") and "remeshing" in n for n in notes)
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    assert len(volume.self_intersections(m.vertices, m.faces)) == 0
    assert 0.9 * src.n_faces <= m.n_faces <= 2.3 * src.n_faces  # decimated back
    mx, rms = _reported(notes)
    # stated: RMS under 0.5 mm, max under 6 mm (remeshing the unfolded liver alone moves it by
    # RMS 0.20 mm, max 1.9 mm: the 1.6 mm voxel; the fold's sliver is closed)
    assert rms < 0.5 and mx < 6.0, notes
    orig = trimesh.Trimesh(V, src.faces, process=False)
    orig.apply_translation(-(orig.bounds[0] + orig.bounds[1]) / 2)
    tm.apply_translation(-(tm.bounds[0] + tm.bounds[1]) / 2)  # both centred as the loader does
    s_max, s_rms = _two_way_sampled_mm(orig, tm)  # the note's numbers hold
    assert rms - 0.05 < s_rms < rms + 0.4 and 0.7 * mx < s_max < mx + 1.0, (s_max, s_rms, mx, rms)


def test_a_non_manifold_mesh_is_refused_with_off_and_remeshed_with_auto(tmp_path):
    src = generate_liver_mesh(1500)
    V, F, ear = _with_ear(src)
    p = _export(tmp_path, "ear.ply", V, F)
    with pytest.raises(OrganMeshError, match=r"ear.ply: not manifold: 1 edges are shared by "
                       r"more than two faces.*liver.repair = \"auto\""):
        load_organ_mesh(p, unit_m=1.0, repair="off")
    notes: list[str] = []
    m = load_organ_mesh(p, unit_m=1.0, notes=notes)
    assert any(n.startswith("not manifold") and "remeshing" in n for n in notes)
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_watertight and tm.is_winding_consistent
    from lapservo.scene.mesh_repair import remesh

    r = remesh(src.vertices, src.faces, src.n_faces)  # the liver alone, re-wrapped the same way
    liver = trimesh.Trimesh(r.vertices, r.faces, process=False).volume
    assert abs(tm.volume - liver - ear) < 0.3 * ear, (tm.volume - liver, ear)  # both kept
    mx, rms = _reported(notes)
    assert rms < 0.5 and mx < 10.0, notes  # stated; the max: the crevice at the shared edge


def test_a_repaired_mesh_builds_a_scene_that_steps(tmp_path, capsys):
    from lapservo.config import ArmSection, LiverSection, SceneConfig
    from lapservo.scene import build_scene

    src, V = _folded(900)
    p = _export(tmp_path, "fold.obj", V * 100.0, src.faces)  # centimetres
    cfg = replace(SceneConfig(), arm=ArmSection(kind="free"),
                  liver=LiverSection(source=str(p), mesh_unit_m=0.01))
    sc = build_scene(cfg)
    err = capsys.readouterr().err
    assert "lapservo: organ mesh: fold.obj: repaired (remeshed): " in err  # printed
    z0 = sc.liver_surface_vertices_world().copy()
    for _ in range(300):
        sc.step()
    z1 = sc.liver_surface_vertices_world()
    assert np.isfinite(z1).all() and np.abs(z1 - z0).max() < 0.02  # settles, no blow-up


def test_distances_are_exact_and_the_occupancy_holds_the_volume():
    from lapservo.scene import mesh_repair

    src = generate_liver_mesh(600)
    V, F = src.vertices, src.faces
    P = np.random.default_rng(0).uniform(V.min(0) - 0.02, V.max(0) + 0.02, (300, 3))
    T = V[F]
    brute = np.array([mesh_repair._point_triangle(np.repeat(q[None], len(F), 0), T).min()
                      for q in P])
    np.testing.assert_allclose(mesh_repair.surface_distances(P, V, F), brute, rtol=0, atol=1e-12)
    occ, lo, pitch = mesh_repair.occupancy(V, F, voxels=96)
    vol = trimesh.Trimesh(V, F, process=False).volume
    assert abs(occ.sum() * pitch**3 - vol) / vol < 0.02
    inverted = mesh_repair.occupancy(V, F[:, [0, 2, 1]], voxels=96)[0]  # nonzero rule: the same
    np.testing.assert_array_equal(inverted, occ)


def test_liver_repair_key_is_validated():
    from lapservo.config import LiverSection, config_from_dict
    from lapservo.schema import ConfigError

    assert LiverSection().repair == "auto"
    assert config_from_dict({"liver": {"repair": "off"}}).liver.repair == "off"
    with pytest.raises(ConfigError, match=r"liver.repair.*auto.*off"):
        config_from_dict({"liver": {"repair": "always"}})
    with pytest.raises(OrganMeshError, match="liver.repair = 'always'; allowed: auto | off"):
        load_organ_mesh("x.obj", repair="always")


@pytest.mark.skipif(not __import__("os").environ.get("LAPSERVO_SOFA_LIVER"),
                    reason="set LAPSERVO_SOFA_LIVER to SOFA's share/mesh/liver-smooth.obj")
def test_the_public_sofa_liver_is_repaired_at_adult_size():
    """SOFA's liver-smooth.obj (2194 vertices, cm, crosses itself in 6 places at one fold; not
    shipped: a third-party asset) with liver.mesh_unit_m = 0.03 (adult size)."""
    import os

    p = os.environ["LAPSERVO_SOFA_LIVER"]
    with pytest.raises(OrganMeshError, match=r"6 edge/face crossings, e.g. near \(-2.1"):
        load_organ_mesh(p, unit_m=0.03, repair="off")
    notes: list[str] = []
    m = load_organ_mesh(p, unit_m=0.03, notes=notes)
    mx, rms = _reported(notes)
    assert rms < 0.5 and mx < 3.0 and m.n_vertices > 2000
