"""Least-squares tasks of the scope IK (besides mink's FrameTask and PostureTask)."""

from lapservo.ik.tasks.rcm_task import RcmTask

__all__ = ["RcmTask"]
