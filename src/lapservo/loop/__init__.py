"""The closed loop: :class:`ClosedLoop` (build once, ``reset(seed)``, ``step()`` -> a frozen
:class:`FrameRecord`), its observers and the one-call driver :func:`run_closed_loop`."""

from lapservo.loop.closed_loop import ClosedLoop
from lapservo.loop.initializers import EpisodeDraw, EpisodeInitializer
from lapservo.loop.observers import (
    Callback,
    MetricsWriter,
    Observer,
    Progress,
    RecordingObserver,
    RunResult,
)
from lapservo.loop.plan import PlanError, check_plan, feedforward_twist, make_trajectory
from lapservo.loop.record import STAGES, Episode, FrameRecord
from lapservo.loop.run import run_closed_loop
from lapservo.loop.shaping import LatencyBuffer, TwistShaper, rate_limit
from lapservo.loop.subset import select_tracked, subset_triangles
from lapservo.loop.timing import StageTimer
from lapservo.loop.truth import GroundTruthView, TruthFrame
from lapservo.loop.view import LoopView

__all__ = [
    "STAGES",
    "Callback",
    "ClosedLoop",
    "Episode",
    "EpisodeDraw",
    "EpisodeInitializer",
    "FrameRecord",
    "GroundTruthView",
    "LatencyBuffer",
    "LoopView",
    "MetricsWriter",
    "Observer",
    "PlanError",
    "Progress",
    "RecordingObserver",
    "RunResult",
    "StageTimer",
    "TruthFrame",
    "TwistShaper",
    "check_plan",
    "feedforward_twist",
    "make_trajectory",
    "rate_limit",
    "run_closed_loop",
    "select_tracked",
    "subset_triangles",
]
