"""The liver flex's stiffness per episode: rescaled from its compiled values, which are kept
(per model) before the first rescale, so a scene reused by a second loop keeps its baseline."""

from __future__ import annotations

import weakref

import mujoco
import numpy as np

#: The compiled stiffness of each model's liver flex, kept before the first rescale.
_COMPILED_STIFFNESS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def stiffness_slice(model: mujoco.MjModel, flex_id: int) -> slice:
    """The flex's entries in ``model.flex_stiffness``."""
    adr = int(model.flex_stiffnessadr[flex_id])
    ends = [int(a) for a in model.flex_stiffnessadr if a > adr] + [model.flex_stiffness.size]
    return slice(adr, min(ends))


def compiled_stiffness(model: mujoco.MjModel, flex_id: int) -> np.ndarray:
    """A read-only copy of the flex's stiffness as compiled: the values of the model before
    :func:`set_stiffness_scale` first wrote it (a scene reused by a second loop after a first
    one rescaled it keeps its true baseline)."""
    per_model = _COMPILED_STIFFNESS.setdefault(model, {})
    if flex_id not in per_model:
        K0 = model.flex_stiffness[stiffness_slice(model, flex_id)].copy()
        K0.flags.writeable = False
        per_model[flex_id] = K0
    return per_model[flex_id]


def set_stiffness_scale(model: mujoco.MjModel, flex_id: int, scale: float) -> None:
    """The flex's stiffness set to ``scale`` times its compiled values (MuJoCo's
    ``flex_stiffness`` is linear in Young's modulus at a fixed Poisson ratio; 1: exactly the
    compiled values)."""
    K0 = compiled_stiffness(model, flex_id)
    model.flex_stiffness[stiffness_slice(model, flex_id)] = K0 if scale == 1.0 else K0 * scale


