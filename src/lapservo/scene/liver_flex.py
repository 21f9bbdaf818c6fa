"""The liver as a MuJoCo flexcomp soft body (dim 3, trilinear dofs on a cell grid), textured.

Build path: the surface :class:`~lapservo.scene.liver.LiverMesh` is written as an OBJ with ``vt``
lines (faces ``f a/a b/b c/c``), so the flex carries the texture coordinates; the flexcomp
connects each surface triangle to an interior ``origin`` to make tetrahedra (dim 3), and its
motion is parametrised by ``dof="trilinear"`` on a ``cellcount`` grid of nodes (docs/method.md pitfalls). Nodes on the posterior face (node z index 0), except the
cranial row, are pinned to the parent body ``liver_base`` (the "lower posterior segment fixed" of
the thesis); ``liver_base`` is a mocap body, moved by the breathing driver.

MuJoCo facts this module relies on (checked with MuJoCo 4.0.1):
- the flex has one extra vertex, index 0, at ``origin``; surface vertex ``i`` of the OBJ is flex
  vertex ``i + 1`` (found and checked at build time, see :func:`surface_vertex_offset`);
- node bodies are named ``{name}_{ix}_{iy}_{iz}``; nodes are ordered z fastest, then y, x;
- ``body_gravcomp`` must be set before compiling (``model.ngravcomp`` is fixed at compile time),
  so the builder sets it on the MjSpec (the liver is carried by the surrounding viscera in vivo).

Stiffness defaults come from docs/method.md, parameters (E = 5 kPa, nu = 0.4, 1060 kg/m^3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lapservo.scene.liver import LiverMesh

#: Name of the flexcomp (and prefix of its node bodies).
FLEX_NAME = "liver"
#: Mocap body carrying the liver (pinned nodes live in it).
BASE_BODY = "liver_base"
TEXTURE_FILE = "liver_texture.png"
MESH_FILE = "liver_surface.obj"


@dataclass(frozen=True)
class FlexParams:
    """Physical parameters of the liver flex (SI units).

    young_pa, poisson: elasticity (docs/method.md parameters: E 5 kPa default, 2-10 kPa; nu 0.3-0.45).
    density_kg_m3: for the total mass from the mesh volume (1060 kg/m^3).
    damping: MuJoCo elasticity damping (s, Rayleigh-like, on the elastic forces); see
        lapservo.config.LiverSection for why 0.05 and cells (3, 3, 2).
    cellcount: trilinear interpolation cells (x, y, z) in the liver frame.
    radius_m: flex collision/render radius (the rendered surface sits ~radius in front).
    """

    young_pa: float = 5000.0
    poisson: float = 0.4
    density_kg_m3: float = 1060.0
    damping: float = 0.05
    cellcount: tuple[int, int, int] = (3, 3, 2)
    radius_m: float = 0.001


def mesh_to_obj_bytes(mesh: LiverMesh) -> bytes:
    """OBJ text of a mesh with ``vt`` texture coordinates (1-based ``f a/a b/b c/c``)."""
    V, F, UV = mesh.vertices, mesh.faces, mesh.uv
    out = [f"# lapservo liver surface ({mesh.name}), {len(V)} vertices, metres"]
    out += [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in V]
    out += [f"vt {u:.6f} {v:.6f}" for u, v in UV]
    out += [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}" for a, b, c in F]
    return ("\n".join(out) + "\n").encode()


def interior_origin(mesh: LiverMesh) -> np.ndarray:
    """(3,) a point well inside the mesh, from which the flexcomp builds its tetrahedra.

    Uses the vertex mean, moved to the middle of the inside chord along z (the thickest part of
    the liver is the right lobe, where the mean sits), so that tetrahedra are well shaped.
    """
    V = mesh.vertices
    c = V.mean(axis=0)
    near = np.linalg.norm(V[:, :2] - c[:2], axis=1) < 0.15 * np.ptp(V[:, 0])
    if near.sum() >= 2:
        c[2] = 0.5 * (V[near, 2].min() + V[near, 2].max())
    return c


def pin_grid_ranges(cellcount: tuple[int, int, int]) -> list[tuple[int, ...]]:
    """Node grid ranges (min ix iy iz, max ix iy iz) pinned: the posterior layer minus the
    cranial row (trilinear nodes: cellcount + 1 per axis)."""
    nx, ny, _ = (int(c) + 1 for c in cellcount)
    return [(0, 0, 0, nx - 1, max(ny - 2, 0), 0)]


def add_liver_flex(
    body, mesh: LiverMesh, params: FlexParams, material: str, mesh_asset, total_mass_kg: float
):
    """Add the liver flexcomp to an ``mjcf`` body (the mocap ``liver_base``).

    Args:
        body: dm_control ``mjcf`` body element; the mesh vertices are in its frame.
        mesh: surface mesh in that body frame.
        params: :class:`FlexParams`.
        material: name of the textured material.
        mesh_asset: a ``dm_control.mjcf.Asset`` holding :func:`mesh_to_obj_bytes` output.
        total_mass_kg: flex mass (distributed by MuJoCo over the points).

    Returns the flexcomp element.
    """
    fc = body.add(
        "flexcomp",
        name=FLEX_NAME,
        type="mesh",
        file=mesh_asset,
        dim=3,
        dof="trilinear",
        cellcount=list(params.cellcount),
        origin=interior_origin(mesh).tolist(),
        radius=params.radius_m,
        mass=total_mass_kg,
        material=material,
    )
    # contype 1 | conaffinity 3: collides with the scope (1) and the instrument probe (2).
    fc.contact.contype = 1
    fc.contact.conaffinity = 3
    fc.contact.selfcollide = "none"
    fc.contact.solref = [0.004, 1.0]
    fc.elasticity.young = params.young_pa
    fc.elasticity.poisson = params.poisson
    fc.elasticity.damping = params.damping
    for r in pin_grid_ranges(params.cellcount):
        fc.add("pin", gridrange=list(r))
    return fc


def surface_vertex_offset(flexvert_xpos: np.ndarray, surface_world: np.ndarray) -> int:
    """Index of the first surface vertex in the flex vertex array (1: the origin comes first).

    Raises RuntimeError when the flex vertices do not reproduce the surface mesh (to 0.1 mm).
    """
    n = len(surface_world)
    for off in (1, 0):
        if len(flexvert_xpos) >= off + n:
            err = np.abs(flexvert_xpos[off : off + n] - surface_world).max()
            if err < 1e-4:
                return off
    raise RuntimeError(
        "the compiled liver flex vertices do not match the surface mesh "
        f"({len(flexvert_xpos)} flex vertices, {n} mesh vertices); MuJoCo's flexcomp layout "
        "changed?"
    )


def standalone_xml(
    obj_file: str = "assets/liver_coarse.obj",
    tex_file: str = "assets/liver_texture.png",
    origin=(0.0, 0.0, 0.0),
    params: FlexParams | None = None,
    mass_kg: float = 1.3,
) -> str:
    """A self-contained MJCF of the liver flex alone (for ``models/liver_flex.xml``)."""
    p = params or FlexParams()
    (r,) = pin_grid_ranges(p.cellcount)
    return f"""<mujoco model="lapservo_liver_flex">
  <!-- The liver soft body alone (written by lapservo.scene.liver_flex.standalone_xml).
       Posterior-inferior nodes pinned to the mocap body liver_base; E, nu from docs/method.md parameters.
       Flex elasticity needs the Euler (or discrete) integrator. -->
  <option timestep="0.001" integrator="Euler" gravity="0 0 0"/>
  <asset>
    <texture name="liver_texture" type="2d" file="{tex_file}"/>
    <material name="liver_material" texture="liver_texture" specular="0.5" shininess="0.6"/>
  </asset>
  <worldbody>
    <light name="top" pos="0 0 0.4" dir="0 0 -1"/>
    <camera name="top" pos="0 0 0.30" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="{BASE_BODY}" mocap="true">
      <flexcomp name="{FLEX_NAME}" type="mesh" file="{obj_file}" dim="3" dof="trilinear"
                cellcount="{" ".join(str(int(c)) for c in p.cellcount)}"
                origin="{" ".join(f"{o:.6f}" for o in origin)}" radius="{p.radius_m}"
                mass="{mass_kg:.4f}" material="liver_material">
        <contact contype="1" conaffinity="3" selfcollide="none" solref="0.004 1"/>
        <elasticity young="{p.young_pa}" poisson="{p.poisson}" damping="{p.damping}"/>
        <pin gridrange="{" ".join(str(i) for i in r)}"/>
      </flexcomp>
    </body>
  </worldbody>
</mujoco>
"""


def write_standalone_model(models_dir, n_vertices: int = 600, texture_size: int = 256) -> None:
    """Write ``liver_flex.xml`` and its assets (coarse OBJ with vt, texture PNG) to a folder.

    ``python -m lapservo.scene.liver_flex models`` regenerates the committed copy.
    """
    from pathlib import Path

    from lapservo.scene.liver import generate_liver_mesh
    from lapservo.scene.texture import make_liver_texture, texture_png_bytes

    d = Path(models_dir)
    (d / "assets").mkdir(parents=True, exist_ok=True)
    mesh = generate_liver_mesh(n_vertices)
    (d / "assets" / "liver_coarse.obj").write_bytes(mesh_to_obj_bytes(mesh))
    (d / "assets" / "liver_texture.png").write_bytes(
        texture_png_bytes(make_liver_texture(texture_size))
    )
    (d / "liver_flex.xml").write_text(standalone_xml(origin=tuple(interior_origin(mesh))))


if __name__ == "__main__":
    import sys

    write_standalone_model(sys.argv[1] if len(sys.argv) > 1 else "models")
