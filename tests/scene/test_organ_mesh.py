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


def test_self_intersecting_mesh_is_refused_before_the_build(tmp_path, monkeypatch):
    from lapservo.config import ArmSection, LiverSection, SceneConfig
    from lapservo.scene import build_scene, compose

    src = generate_liver_mesh(600)
    V = src.vertices.copy()
    top = np.argmax(V[:, 2])
    V[top, 2] -= 0.2  # one anterior vertex pulled through the posterior face: a fold
    p = _export(tmp_path, "folded.obj", V, src.faces)
    with pytest.raises(OrganMeshError, match=r"folded.obj: the surface intersects itself"):
        load_organ_mesh(p)

    def no_build(*a, **k):
        raise AssertionError("the scene build started")

    monkeypatch.setattr(compose.mjcf, "from_path", no_build)
    cfg = replace(SceneConfig(), arm=ArmSection(kind="jaco"), liver=LiverSection(source=str(p)))
    with pytest.raises(OrganMeshError, match="intersects itself.*repair the surface"):
        build_scene(cfg)
