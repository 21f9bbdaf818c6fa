"""The liver as a MuJoCo soft body: a trilinear volume grid carrying the textured surface.

The elastic model is the same for every organ: ``dof="trilinear"`` on a ``cellcount`` grid of
nodes, the grid's cells being the elastic elements (E, nu) integrated over the organ's volume,
with the node masses lumped over that volume (MuJoCo's Finite Cell quadrature), and the surface
:class:`~lapservo.scene.liver.LiverMesh` embedded in that field: each vertex moves with the
nodes of its cell. The surface is written as an OBJ with ``vt`` lines (faces ``f a/a b/b c/c``)
so the flex carries the texture coordinates. Every surface vertex is a flex vertex, in order
(found and checked at build time, :func:`surface_vertex_offset`): the renderer, the tracker and
the metrics see the same points, so the ground truth is exact for every rendered vertex. Which
MuJoCo construction holds the volume depends on the surface (:func:`add_liver_flex`):

- **star-shaped** from :func:`interior_origin` (the generated liver; exact test
  :func:`lapservo.scene.volume.is_star_shaped_from`): ``flexcomp type="mesh" dim="3"``, which
  joins every triangle to that origin. The tetrahedra tile the volume; they carry the contacts.
  Flex vertex 0 is the origin, surface vertex ``i`` is flex vertex ``i + 1``.
- **any other closed surface** (concave, not star-shaped: real livers): there MuJoCo's
  construction drops the tetrahedra of triangles facing away from the origin, and with them
  every vertex hidden from it (a public liver lost 385 of its 2194 vertices and the build
  failed). Instead the surface is a ``flexcomp type="mesh" dim="2"`` with
  ``elastic2d="none"``, MuJoCo's volume mode for interpolated flexes (inside is tested against
  the closed surface itself), rendered, without contacts; :func:`add_collision_flex` adds
  ``liver_collision``, a hidden ``dim="3"`` flex on the same nodes whose tetrahedra, one under
  each face (:func:`lapservo.scene.volume.contact_tetrahedra`), make the contacts. Surface
  vertex ``i`` is flex vertex ``i``.

For the generated liver both constructions give the same stiffness matrices, node masses and
interpolation weights (to 1e-14), and with the origin's tetrahedra as contact elements the same
trajectories; the star construction is kept there because it steps ~1.7x faster (docs/scene.md,
"User organ meshes").

Nodes on the posterior face (node z index 0), except the cranial row, are pinned to the parent
body ``liver_base`` (the "lower posterior segment fixed" of the thesis); ``liver_base`` is a mocap
body, moved by the breathing driver.

MuJoCo facts this module relies on (checked with MuJoCo 4.1.0):
- a mesh flexcomp keeps the file's vertices in order, after the origin in ``dim="3"``;
- node bodies are named ``{name}_{ix}_{iy}_{iz}``; nodes are ordered z fastest, then y, x; a
  ``dim="2"`` flexcomp's pins take linear node ids (``gridrange`` wants 2 * dim values there);
  pinned nodes are the parent body with a node offset (``mjsFlex.nodebody`` / ``node``), which a
  second flex can reference to share the field;
- ``body_gravcomp`` must be set before compiling (``model.ngravcomp`` is fixed at compile time),
  so the builder sets it on the MjSpec (the liver is carried by the surrounding viscera in vivo).

Stiffness defaults come from docs/method.md, parameters (E = 5 kPa, nu = 0.4, 1060 kg/m^3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lapservo.errors import SoftBodyError  # noqa: F401 - re-exported here
from lapservo.scene import volume
from lapservo.scene.liver import LiverMesh

#: Name of the flexcomp (and prefix of its node bodies).
FLEX_NAME = "liver"
#: The contact tetrahedra of a non-star-shaped organ, on the same nodes (hidden, no elasticity).
COLLISION_FLEX_NAME = "liver_collision"
#: Visual group of the contact flex (groups 3-5 are not rendered by default).
COLLISION_FLEX_GROUP = 3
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
    """(3,) the point a star-shaped liver's tetrahedra share (:func:`volume.interior_origin`)."""
    return volume.interior_origin(mesh.vertices)


def is_star_shaped(mesh: LiverMesh) -> bool:
    """True when the one-origin ``dim="3"`` construction keeps every face and vertex."""
    return volume.is_star_shaped_from(mesh.vertices, mesh.faces, interior_origin(mesh))


def pin_grid_ranges(cellcount: tuple[int, int, int]) -> list[tuple[int, ...]]:
    """Node grid ranges (min ix iy iz, max ix iy iz) pinned: the posterior layer minus the
    cranial row (trilinear nodes: cellcount + 1 per axis)."""
    nx, ny, _ = (int(c) + 1 for c in cellcount)
    return [(0, 0, 0, nx - 1, max(ny - 2, 0), 0)]


def node_index(ix: int, iy: int, iz: int, cellcount: tuple[int, int, int]) -> int:
    """Linear id of trilinear node (ix, iy, iz): z fastest, then y, then x."""
    _, ny, nz = (int(c) + 1 for c in cellcount)
    return (int(ix) * ny + int(iy)) * nz + int(iz)


def pinned_node_ids(cellcount: tuple[int, int, int]) -> list[int]:
    """Linear ids of the nodes in :func:`pin_grid_ranges` (what a dim 2 flexcomp's pin takes)."""
    out: set[int] = set()
    for x0, y0, z0, x1, y1, z1 in pin_grid_ranges(cellcount):
        for ix in range(x0, x1 + 1):
            for iy in range(y0, y1 + 1):
                for iz in range(z0, z1 + 1):
                    out.add(node_index(ix, iy, iz, cellcount))
    return sorted(out)


def add_liver_flex(
    body, mesh: LiverMesh, params: FlexParams, material: str, mesh_asset, total_mass_kg: float
):
    """Add the liver flexcomp to an ``mjcf`` body (the mocap ``liver_base``).

    ``dim="3"`` with one interior origin when :func:`is_star_shaped`, else the ``dim="2"``
    volume-mode surface without contacts (then call :func:`add_collision_flex` on the MjSpec).

    Args:
        body: dm_control ``mjcf`` body element; the mesh vertices are in its frame.
        mesh: surface mesh in that body frame.
        params: :class:`FlexParams`.
        material: name of the textured material.
        mesh_asset: a ``dm_control.mjcf.Asset`` holding :func:`mesh_to_obj_bytes` output.
        total_mass_kg: flex mass (lumped by MuJoCo over the volume onto the nodes).

    Returns the flexcomp element.
    """
    star = is_star_shaped(mesh)
    kw = {"dim": 3, "origin": interior_origin(mesh).tolist()} if star else {"dim": 2}
    fc = body.add(
        "flexcomp",
        name=FLEX_NAME,
        type="mesh",
        file=mesh_asset,
        dof="trilinear",
        cellcount=list(params.cellcount),
        radius=params.radius_m,
        mass=total_mass_kg,
        material=material,
        **kw,
    )
    if star:
        _contacts(fc.contact)
    else:
        fc.contact.contype = 0  # the contacts are liver_collision's (add_collision_flex)
        fc.contact.conaffinity = 0
        fc.contact.selfcollide = "none"
        fc.elasticity.elastic2d = "none"  # volume mode: the grid cells are the elastic elements
    fc.elasticity.young = params.young_pa
    fc.elasticity.poisson = params.poisson
    fc.elasticity.damping = params.damping
    if star:
        for r in pin_grid_ranges(params.cellcount):
            fc.add("pin", gridrange=list(r))
    else:
        fc.add("pin", id=pinned_node_ids(params.cellcount))
    return fc


def _contacts(c, selfcollide="none") -> None:
    """contype 1 | conaffinity 3: collides with the scope (1) and the instrument probe (2)."""
    c.contype = 1
    c.conaffinity = 3
    c.selfcollide = selfcollide
    c.solref = [0.004, 1.0]


def add_collision_flex(spec, mesh: LiverMesh, params: FlexParams) -> str | None:
    """Add ``liver_collision`` to an ``MjSpec`` whose ``liver`` flexcomp is the ``dim="2"``
    surface; nothing for the star-shaped ``dim="3"`` one (its tetrahedra make the contacts).

    Its vertices are :func:`lapservo.scene.volume.contact_tetrahedra`'s apexes and the surface
    vertices (liver frame, in ``liver_base``); it references the ``liver`` flex's nodes, so the
    contact forces act on the same trilinear field. Returns the flex name, or None.
    """
    import mujoco

    src = next(f for f in spec.flexes if f.name == FLEX_NAME)
    if src.dim == 3:
        return None
    apex, tets = volume.contact_tetrahedra(mesh.vertices, mesh.faces)
    P = np.vstack([apex, mesh.vertices])
    f = spec.add_flex()
    f.name = COLLISION_FLEX_NAME
    f.dim = 3
    f.radius = params.radius_m
    f.vertbody = [BASE_BODY] * len(P)
    f.vert = P.ravel().tolist()
    f.elem = tets.ravel().tolist()
    f.nodebody = list(src.nodebody)
    f.node = list(src.node)
    f.cellcount = list(src.cellcount)
    f.order = src.order
    f.young = 0.0  # contacts only: the elastic model is the liver flex's cell grid
    _contacts(f, selfcollide=mujoco.mjtFlexSelf.mjFLEXSELF_NONE)
    f.group = COLLISION_FLEX_GROUP
    return f.name


#: The rendered surface of a decoupled liver (``[liver] physics_vertices``): a MuJoCo skin.
SURFACE_SKIN_NAME = "liver_surface"


@dataclass(frozen=True)
class SurfaceField:
    """How a decoupled liver's rendered surface follows the soft body's trilinear nodes.

    Vertex ``i`` (world) = ``sum_j weights[i, j] * node_world[node_ids[i, j]]``, exactly the
    interpolation MuJoCo applies to the flex's own vertices (same node grid: the generated
    livers of any vertex count span ``size_m`` exactly).

    node_ids, weights: (N, 8) linear node ids (z fastest, then y, x) and trilinear weights.
    node_body: (n_nodes,) body id of each node: the free node bodies, or the base body for
        pinned nodes (then ``node_local`` is the node's offset in it).
    node_local: (n_nodes, 3) rest node positions in the liver (base body) frame, m.
    """

    node_ids: np.ndarray
    weights: np.ndarray
    node_body: np.ndarray
    node_local: np.ndarray

    def __post_init__(self) -> None:
        from scipy.sparse import csr_matrix

        n, k = self.weights.shape
        W = csr_matrix((self.weights.ravel(), (np.repeat(np.arange(n), k), self.node_ids.ravel())),
                       shape=(n, len(self.node_body)))
        object.__setattr__(self, "_W", W)  # (N, n_nodes): ~10x faster than the gather

    def vertices_world(self, data, base_body: int) -> np.ndarray:
        """(N, 3) current surface vertices, world frame (float64, from the node bodies)."""
        R = data.xmat[base_body].reshape(3, 3)
        pinned = (self.node_body == base_body)[:, None]
        Xn = data.xpos[self.node_body] + (self.node_local @ R.T) * pinned
        return np.asarray(self._W @ Xn)

    def free_node_weights(self, free_bodies: np.ndarray) -> np.ndarray:
        """(N, K) weight of each free node body (the drivers' ``vertex_node_weights``)."""
        W = self._W.toarray()
        return np.column_stack([W[:, self.node_body == b].sum(axis=1) for b in free_bodies])


def node_grid(spec) -> tuple[list[str], np.ndarray]:
    """The ``liver`` flex's nodes in an MjSpec: (body name per node, (n, 3) rest position in the
    base body's frame), linear order. Pinned nodes are the base body with an offset."""
    src = next(f for f in spec.flexes if f.name == FLEX_NAME)
    names = list(src.nodebody)
    off = np.asarray(src.node, float).reshape(-1, 3)
    pos = {b.name: np.asarray(b.pos, float) for b in spec.bodies}
    local = np.array([off[k] if n == BASE_BODY else pos[n] for k, n in enumerate(names)])
    return names, local


def add_surface_skin(spec, mesh: LiverMesh, T_world_liver: np.ndarray, params: FlexParams,
                     material: str) -> tuple[str, np.ndarray, np.ndarray]:
    """Add ``liver_surface`` to an ``MjSpec`` whose ``liver`` flex is built on a coarser
    surface: the rendered (and tracked) surface, a MuJoCo skin bound to the flex's trilinear
    nodes with their interpolation weights as bone weights.

    Linear blend skinning reproduces the trilinear field exactly here: the node bodies only
    slide (they all keep the base body's orientation) and the weights sum to one, so
    ``sum_k w_k (x_k + R R0^T (v0 - b_k)) = sum_k w_k x_k``. The pinned nodes (rigid in the
    base body) are one bone, the base body. A skin is evaluated by the renderer only, once per
    image (in float32; the float64 vertices are :meth:`SurfaceField.vertices_world`), and
    renders as one vertex buffer, where MuJoCo draws a flex face by face (for 12,226 vertices
    about 13 ms a frame more on the software renderer). It is inflated by the flex radius so
    that it sits where the flex surface would. The ``liver`` flex is hidden (group
    :data:`COLLISION_FLEX_GROUP`).

    Returns (node body names (n_nodes,), rest node positions (n_nodes, 3) in the base body's
    frame, node ids (N, 8), weights (N, 8)): a :class:`SurfaceField` once the body ids are
    known (the compiled scene checks it reproduces the surface at rest).
    """
    from lapservo.scene.volume import trilinear_weights

    names, local = node_grid(spec)
    lo, hi = local.min(axis=0), local.max(axis=0)
    ids, w = trilinear_weights(mesh.vertices, lo, hi, params.cellcount)
    for f in spec.flexes:
        if f.name in (FLEX_NAME, COLLISION_FLEX_NAME):
            f.group = COLLISION_FLEX_GROUP
    R, p = T_world_liver[:3, :3], T_world_liver[:3, 3]
    from lapservo.scene.laparoscope import mat_to_quat_wxyz

    q = list(mat_to_quat_wxyz(R))
    bones = list(dict.fromkeys(names))  # the base body first, then the free node bodies
    bone_of = np.array([bones.index(n) for n in names])
    sk = spec.add_skin()
    sk.name = SURFACE_SKIN_NAME
    sk.material = material
    sk.inflate = float(params.radius_m)
    sk.vert = (mesh.vertices @ R.T + p).ravel().tolist()
    sk.face = np.asarray(mesh.faces, np.int64).ravel().tolist()
    uv = np.asarray(mesh.uv, float).copy()
    uv[:, 1] = 1.0 - uv[:, 1]  # what MuJoCo makes of the OBJ's vt lines for the flex
    sk.texcoord = uv.ravel().tolist()
    sk.bodyname = bones
    bindpos, vertid, vertweight = [], [], []
    for b, name in enumerate(bones):
        rest = np.zeros(3) if name == BASE_BODY else local[names.index(name)]
        bindpos += (R @ rest + p).tolist()
        hit = bone_of[ids] == b  # (N, 8)
        vid = np.flatnonzero(hit.any(axis=1))
        vertid.append(vid.tolist())
        vertweight.append((w * hit).sum(axis=1)[vid].tolist())
    sk.bindpos = bindpos
    sk.bindquat = q * len(bones)
    sk.vertid = vertid
    sk.vertweight = vertweight
    return names, local, ids, w


#: Refuse when the explicit-step stability number reaches this: the bound for MuJoCo's
#: semi-implicit Euler with stiffness-proportional damping is 2, and it is sharp (the generated
#: liver at dt 2 ms: S = 1.97 (E 6.4 kPa) stays at rest, S = 2.06 (6.7 kPa) has nodes at m/s
#: within 0.5 s; MuJoCo flags nothing below S ~ 3, it only resets on huge accelerations). The
#: suggested settings aim at 80 % of it.
STABILITY_LIMIT = 2.0


def stability_number(model, flex_id: int, cellcount, timestep_s: float, damping: float):
    """``(S, omega_max)`` of the compiled liver: ``S = dt beta w^2 + (dt w)^2 / 2``, where ``w`` is
    the highest natural frequency of the free trilinear nodes (the cells' stiffness
    ``flex_stiffness`` and the lumped node masses) and ``beta`` the elasticity damping. The
    semi-implicit Euler step with that damping is stable for S < 2. None when the stiffness
    layout is not the one read here (then nothing is checked).
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh

    cc = tuple(int(c) for c in cellcount)
    ncell = int(np.prod(cc))
    adr = int(model.flex_stiffnessadr[flex_id])
    if adr < 0:
        return None
    K = np.asarray(model.flex_stiffness[adr : adr + ncell * 576])
    if K.size != ncell * 576:
        return None
    K = -K.reshape(ncell, 24, 24)  # MuJoCo stores the force Jacobian (negative stiffness)
    ny, nz = cc[1] + 1, cc[2] + 1
    nodes = model.flex_nodebodyid[
        model.flex_nodeadr[flex_id] : model.flex_nodeadr[flex_id] + model.flex_nodenum[flex_id]
    ]
    if len(nodes) != (cc[0] + 1) * ny * nz:
        return None
    rows, cols, vals = [], [], []
    for fe in range(ncell):
        ci, cj, ck = fe // (cc[1] * cc[2]), (fe // cc[2]) % cc[1], fe % cc[2]
        g = [((ci + i) * ny + (cj + j)) * nz + (ck + k) for i in (0, 1) for j in (0, 1)
             for k in (0, 1)]
        d = (3 * np.asarray(g)[:, None] + np.arange(3)).ravel()  # node-major dofs
        rows.append(np.repeat(d, 24))
        cols.append(np.tile(d, 24))
        vals.append(K[fe].ravel())
    n = 3 * len(nodes)
    Kg = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n, n))
    free = np.flatnonzero(model.body_jntnum[nodes] > 0)
    dofs = (3 * free[:, None] + np.arange(3)).ravel()
    m = np.repeat(model.body_mass[nodes[free]], 3)
    if len(dofs) == 0 or (m <= 0).any():
        return None
    s = 1.0 / np.sqrt(m)
    A = sp.diags(s) @ Kg[dofs][:, dofs] @ sp.diags(s)
    if A.shape[0] <= 600:
        lam = float(np.linalg.eigvalsh(A.toarray())[-1])
    else:
        lam = float(eigsh(A, k=1, which="LA", return_eigenvectors=False)[0])
    lam = max(lam, 0.0)
    dt = float(timestep_s)
    return dt * float(damping) * lam + 0.5 * dt * dt * lam, float(np.sqrt(lam))


def check_stability(model, flex_id: int, params: FlexParams, timestep_s: float, organ: str,
                    *, number: tuple[float, float] | None = None, stiffness_scale: float = 1.0):
    """Raise :class:`SoftBodyError` when :func:`stability_number` reaches
    :data:`STABILITY_LIMIT`, naming the settings that would work; returns S (or None).

    ``number``: the model's :func:`stability_number` when already known (at its compiled
    stiffness); ``stiffness_scale``: check the model with its stiffness times this (S is linear
    in the stiffness, the mode's frequency goes with its square root): a drawn Young's modulus
    (``params.young_pa``) checked without writing the model."""
    out = number if number is not None else stability_number(
        model, flex_id, params.cellcount, timestep_s, params.damping)
    if out is not None and stiffness_scale != 1.0:
        out = (out[0] * stiffness_scale, out[1] * float(np.sqrt(stiffness_scale)))
    if out is None or out[0] < STABILITY_LIMIT:
        return None if out is None else out[0]
    S, w = out
    lam = w * w
    target = 0.8 * STABILITY_LIMIT
    beta = params.damping
    dt_ok = (-beta + np.sqrt(beta * beta + 2.0 * target / lam)) if lam > 0 else timestep_s
    damp_ok = max((target - 0.5 * timestep_s**2 * lam) / (timestep_s * lam), 0.0)
    raise SoftBodyError(
        f"{organ}: the soft body would diverge at physics.timestep_s = {timestep_s:g} s: its "
        f"stiffest mode ({w:.0f} rad/s, from liver.cellcount = {tuple(params.cellcount)}, "
        f"liver.young_pa = {params.young_pa:g} and the organ's size) with liver.damping = {beta:g} s "
        f"gives a step stability number {S:.2f} (it must stay below {STABILITY_LIMIT:g}); "
        f"use physics.timestep_s <= {dt_ok:.2g}, or liver.damping <= {damp_ok:.2g}, or fewer "
        "cells along the organ's thinnest axis (liver.cellcount)"
    )


def surface_vertex_offset(flexvert_xpos: np.ndarray, surface_world: np.ndarray) -> int:
    """Index of the first surface vertex in the flex vertex array (1 for the ``dim="3"``
    flexcomp, whose origin comes first; 0 for the ``dim="2"`` surface).

    Raises RuntimeError when the flex vertices do not reproduce the surface mesh (to 0.1 mm):
    every mesh vertex must be a flex vertex, in order.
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
    """A self-contained MJCF of the generated liver's soft body alone (``models/liver_flex.xml``).

    The generated liver is star-shaped from :func:`interior_origin`: this is the scene's
    ``dim="3"`` construction.
    """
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
