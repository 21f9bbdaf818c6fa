"""A decoupled liver's rendered surface (``[liver] physics_vertices``): a MuJoCo skin on the
soft body's trilinear nodes.

The soft body is built on a coarser surface; the rendered (and tracked) surface is the skin
``liver_surface``, whose bone weights are the trilinear interpolation weights
(:func:`add_surface_skin`), and :class:`SurfaceField` gives its float64 vertices from the node
bodies. :mod:`lapservo.scene.liver_flex` re-exports these names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lapservo.scene.laparoscope import mat_to_quat_wxyz
from lapservo.scene.liver import LiverMesh
from lapservo.scene.liver_names import (
    BASE_BODY,
    COLLISION_FLEX_GROUP,
    COLLISION_FLEX_NAME,
    FLEX_NAME,
)
from lapservo.scene.volume import trilinear_weights

if TYPE_CHECKING:
    from lapservo.scene.liver_flex import FlexParams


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
        from scipy.sparse import csr_matrix  # deferred: scipy.sparse (~0.1 s to import)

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
    names, local = node_grid(spec)
    lo, hi = local.min(axis=0), local.max(axis=0)
    ids, w = trilinear_weights(mesh.vertices, lo, hi, params.cellcount)
    for f in spec.flexes:
        if f.name in (FLEX_NAME, COLLISION_FLEX_NAME):
            f.group = COLLISION_FLEX_GROUP
    R, p = T_world_liver[:3, :3], T_world_liver[:3, 3]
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
