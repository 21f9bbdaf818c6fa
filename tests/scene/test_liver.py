"""Procedural liver mesh: closed, outward, real size, regions, deterministic, 12k builds."""

import numpy as np
import pytest
import trimesh

from lapservo.scene.liver import REGION_NAMES, generate_liver_mesh


@pytest.mark.parametrize("n", [300, 2000, 12226])
def test_liver_closed_outward_real_size(n):
    m = generate_liver_mesh(n)
    assert m.n_vertices == n
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_watertight and tm.is_winding_consistent
    assert tm.volume > 0  # outward-oriented faces
    # Adult liver: ~1.2-1.6 kg at 1060 kg/m^3 -> 1.0-1.6 litres.
    assert 0.9e-3 < tm.volume < 1.7e-3
    ext = m.extent_m()
    assert 0.20 <= ext[0] <= 0.225 and 0.15 <= ext[1] <= 0.175 and 0.10 <= ext[2] <= 0.125
    assert np.all((m.uv >= 0) & (m.uv <= 1)) and m.uv.shape == (n, 2)


def test_liver_shape_right_lobe_thick_left_thin():
    m = generate_liver_mesh(3000)
    V = m.vertices
    def thickness(x0):
        sel = np.abs(V[:, 0] - x0) < 0.01
        return V[sel, 2].max() - V[sel, 2].min()
    assert thickness(-0.05) > 0.08  # thick right lobe
    assert thickness(0.08) < 0.5 * thickness(-0.05)  # thin left lobe
    # Outward normals on the anterior dome point to +z (towards the scope).
    n = m.vertex_normals()
    top = np.argmax(V[:, 2])
    assert n[top, 2] > 0.9


def test_liver_regions_and_determinism():
    a = generate_liver_mesh(2000, seed=3)
    b = generate_liver_mesh(2000, seed=3)
    c = generate_liver_mesh(2000, seed=4)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    assert not np.allclose(a.vertices, c.vertices)
    for name in REGION_NAMES:
        ids = a.regions[name]
        assert ids.size > 0 and ids.max() < a.n_vertices
    sm = a.vertices[a.regions["superior_medial"]]
    pi = a.vertices[a.regions["posterior_inferior"]]
    assert sm[:, 2].mean() > 0 > pi[:, 2].mean()  # anterior vs posterior
    assert sm[:, 1].mean() > pi[:, 1].mean()  # superior vs inferior
    assert np.intersect1d(a.regions["left_lobe"], a.regions["right_lobe"]).size == 0
    assert 0.03 < a.regions["superior_medial"].size / a.n_vertices < 0.12


def test_liver_bad_input_errors():
    with pytest.raises(ValueError, match="target_vertices"):
        generate_liver_mesh(10)
    with pytest.raises(ValueError, match="size_m"):
        generate_liver_mesh(500, size_m=(0.0, 0.1, 0.1))


def test_vertex_normals_operator_is_the_function_bit_for_bit():
    """VertexNormals (one sparse product, built once) and vertex_normals give the same normals,
    on a deformed mesh; they point outward (the mean normal of each side faces away from it)."""
    from lapservo.scene.liver import VertexNormals, vertex_normals

    m = generate_liver_mesh(12226)
    op = VertexNormals(m.faces, m.n_vertices)
    rng = np.random.default_rng(0)
    for _ in range(3):
        V = m.vertices + 1e-3 * rng.standard_normal(m.vertices.shape)
        assert np.array_equal(op(V), vertex_normals(V, m.faces))
    N = op(m.vertices)
    c = m.vertices.mean(axis=0)
    assert np.mean(np.einsum("ij,ij->i", N, m.vertices - c) > 0) > 0.95
    assert np.allclose(np.linalg.norm(N, axis=1), 1.0)
