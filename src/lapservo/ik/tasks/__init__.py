"""Least-squares tasks of the scope IK (besides mink's FrameTask and PostureTask).

The names load lazily on first use (PEP 562, :mod:`lapservo._lazy`).
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.ik.tasks.rcm_task": ["RcmTask"],
})
