"""Trilinear weights of the liver's surface vertices on the free node bodies of its flex."""

from __future__ import annotations

import mujoco
import numpy as np


def free_node_bodies(model: mujoco.MjModel, node_bodies) -> np.ndarray:
    """(K,) the distinct node bodies that move (have joints), in order of first appearance; the
    pinned nodes are the base body, which has none."""
    return np.asarray([b for b in dict.fromkeys(int(b) for b in node_bodies)
                       if model.body_jntnum[b] >= 1], dtype=int)


def vertex_node_weights(
    model: mujoco.MjModel, data: mujoco.MjData, flex_id: int, vert_offset: int, n_vertices: int
) -> tuple[np.ndarray, np.ndarray]:
    """Trilinear weights of surface vertices on the free node bodies, by finite differences.

    The vertex positions are linear in the node positions, so moving one node's x slide by eps
    moves vertex i by w_ik * eps along that axis: exact up to rounding.

    Returns (node_body_ids (K,), weights (N, K)).
    """
    nodes = model.flex_nodebodyid[
        model.flex_nodeadr[flex_id] : model.flex_nodeadr[flex_id] + model.flex_nodenum[flex_id]
    ]
    free = free_node_bodies(model, nodes)
    qpos0 = data.qpos.copy()
    mujoco.mj_kinematics(model, data)
    mujoco.mj_flex(model, data)
    sl = slice(vert_offset, vert_offset + n_vertices)
    x0 = data.flexvert_xpos[sl].copy()
    W = np.zeros((n_vertices, len(free)))
    eps = 1e-3
    for k, b in enumerate(free):
        j = model.body_jntadr[b]
        axis_world = None
        data.qpos[:] = qpos0
        data.qpos[model.jnt_qposadr[j]] += eps
        mujoco.mj_kinematics(model, data)
        mujoco.mj_flex(model, data)
        axis_world = data.xaxis[j]
        W[:, k] = (data.flexvert_xpos[sl] - x0) @ axis_world / eps
    data.qpos[:] = qpos0
    mujoco.mj_kinematics(model, data)
    mujoco.mj_flex(model, data)
    W[np.abs(W) < 1e-9] = 0.0
    return free, W
