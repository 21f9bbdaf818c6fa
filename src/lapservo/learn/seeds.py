"""Seeds: a training stream per env, disjoint from the held-out evaluation seeds.

Evaluation uses the episode seeds ``0 .. EVAL_SEED_END - 1`` (as ``scripts/evaluate_controllers.py``
and ``lapservo evaluate`` do); training draws its episode seeds from
``[EVAL_SEED_END, 2**31 - 1)``, so no evaluation scenario is ever trained on. Env ``i`` of a
training with seed ``s`` draws from ``numpy.random.default_rng([s, i])``: the streams differ
per env and repeat per seed.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from lapservo.errors import ConfigError

#: Episode seeds below this are reserved for evaluation.
EVAL_SEED_END = 1_000_000
SEED_MAX = 2**31 - 1


def training_seeds(seed: int, env_index: int) -> Iterator[int]:
    """The endless stream of training episode seeds of env ``env_index``."""
    rng = np.random.default_rng([int(seed), int(env_index)])
    while True:
        yield int(rng.integers(EVAL_SEED_END, SEED_MAX))


def first_training_seeds(seed: int, n_envs: int, n: int) -> list[int]:
    """The first ``n`` training episode seeds, taken round-robin over the envs' streams (the
    scenarios the training meets first)."""
    streams = [training_seeds(seed, i) for i in range(n_envs)]
    return [next(streams[k % n_envs]) for k in range(n)]


def evaluation_seeds(n: int, first: int = 0) -> list[int]:
    """``n`` held-out evaluation seeds from ``first``; ConfigError if they leave the reserved
    range."""
    if n < 1 or first < 0 or first + n > EVAL_SEED_END:
        raise ConfigError(
            f"evaluation seeds {first}..{first + n - 1}: need n >= 1 and 0 <= seed < "
            f"{EVAL_SEED_END} (seeds from {EVAL_SEED_END} on are training seeds)")
    return list(range(first, first + n))
