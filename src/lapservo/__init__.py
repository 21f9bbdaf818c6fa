"""lapservo: visual servoing of an arm-held laparoscope on a deforming liver."""

__version__ = "0.1.0"

try:  # the Gymnasium environment lapservo/ViewHold-v0 (lapservo.env, docs/env.md)
    from lapservo.env.registration import register_envs as _register_envs

    _register_envs()
except ImportError:  # gymnasium missing: everything else works without it
    pass
