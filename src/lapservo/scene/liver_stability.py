"""The soft body's step stability: whether MuJoCo's semi-implicit Euler step integrates the
compiled liver, and which settings would make it (the build's check and the episode's).

The stability number of the free trilinear nodes, ``S = dt beta w^2 + (dt w)^2 / 2``
(:func:`stability_number`), is refused from :data:`STABILITY_LIMIT` on
(:func:`check_stability`), with the settings that would each bring it back
(:func:`stability_advice`). Reads the compiled model's arrays only (numpy; SciPy for the
largest eigenvalue): no MuJoCo import. :mod:`lapservo.scene.liver_flex` re-exports these names.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from lapservo.config import LiverSection, PhysicsSection
from lapservo.errors import SoftBodyError

if TYPE_CHECKING:
    from lapservo.scene.liver_flex import FlexParams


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
    import scipy.sparse as sp  # SciPy: only when the stability is checked
    from scipy.sparse.linalg import eigsh  # SciPy (as above)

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
    raise SoftBodyError(
        f"{organ}: the soft body would diverge at physics.timestep_s = {timestep_s:g} s: its "
        f"stiffest mode ({w:.0f} rad/s, from liver.cellcount = {tuple(params.cellcount)}, "
        f"liver.young_pa = {params.young_pa:g} and the organ's size) with liver.damping = "
        f"{params.damping:g} s gives a step stability number {S:.2f} (it must stay below "
        f"{STABILITY_LIMIT:g}); {stability_advice(S, w, params, timestep_s)}"
    )


def _allowed(section: type, key: str) -> tuple[float, float]:
    """The range a config key allows (its field's metadata)."""
    return next(f for f in dataclasses.fields(section) if f.name == key).metadata["range"]


def _floor2(x: float) -> float:
    """``x`` rounded down to 2 significant digits (a bound printed this way still passes)."""
    if x <= 0:
        return 0.0
    e = math.floor(math.log10(x)) - 1
    return math.floor(x / 10.0**e * (1 + 1e-12)) * 10.0**e


def stability_advice(S: float, w: float, params: FlexParams, timestep_s: float) -> str:
    """The settings that would each bring the stability number to 80 % of the limit, only those
    that reach it within their allowed ranges (each bound rounded down, so it passes as
    printed), and always the cell count."""
    lam, beta, dt = w * w, params.damping, timestep_s
    target = 0.8 * STABILITY_LIMIT
    ways = []
    dt_ok = _floor2((-beta + math.sqrt(beta * beta + 2.0 * target / lam)) if lam > 0 else dt)
    if dt_ok >= _allowed(PhysicsSection, "timestep_s")[0]:
        ways.append(f"physics.timestep_s <= {dt_ok:g}")
    undamped = 0.5 * dt * dt * lam  # S with no damping at all
    if undamped < target and beta > 0:
        damp_ok = _floor2((target - undamped) / (dt * lam))
        if damp_ok > 0:
            ways.append(f"liver.damping <= {damp_ok:g}")
    young_ok = _floor2(params.young_pa * target / S)  # S is proportional to the modulus
    if young_ok >= _allowed(LiverSection, "young_pa")[0]:
        ways.append(f"liver.young_pa <= {young_ok:g}")
    ways.append("fewer cells along the organ's thinnest axis (liver.cellcount)")
    return "use " + ", or ".join(ways)
