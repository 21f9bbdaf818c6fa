"""Registration of ``lapservo/ViewHold-v0`` with Gymnasium (imports gymnasium only)."""

from __future__ import annotations

#: The environment id.
ENV_ID = "lapservo/ViewHold-v0"
#: Where Gymnasium finds the class (imported on ``gymnasium.make``).
ENTRY_POINT = "lapservo.env.view_hold:ViewHoldEnv"


def register_envs() -> None:
    """Register the lapservo environments with Gymnasium (once; a second call does nothing).
    Called on ``import lapservo``; also usable as a plug-in hook."""
    import gymnasium  # Gymnasium: optional (lapservo[env]); `import lapservo` works without it

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=ENTRY_POINT)
