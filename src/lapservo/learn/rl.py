"""The optional extra ``lapservo[rl]``: a clear error when stable-baselines3 or torch is
missing."""

from __future__ import annotations

from lapservo.errors import InputError

RL_HINT = "pip install 'lapservo[rl]' (stable-baselines3 and CPU torch)"


def require_rl(what: str) -> None:
    """Raise :class:`InputError` naming ``what`` when stable-baselines3 or torch cannot be
    imported (as ``lapservo sweep`` does for Ray)."""
    try:
        import stable_baselines3  # noqa: F401 - torch and stable-baselines3: probing the extra
        import torch  # noqa: F401 - torch
    except ImportError as e:
        raise InputError(f"{what} needs stable-baselines3 and torch ({e.name or e} is missing): "
                         f"{RL_HINT}") from None
