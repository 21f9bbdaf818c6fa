"""The closed loop: :class:`ClosedLoop` (build once, ``reset(seed)``, ``step()`` -> a frozen
:class:`FrameRecord`), its observers and the one-call driver :func:`run_closed_loop`.

The names load lazily (PEP 562, :mod:`lapservo._lazy`): ``import lapservo.loop.record`` loads
neither the simulator nor the tracker; ``from lapservo.loop import ClosedLoop`` loads them when
a loop is built.
"""

from __future__ import annotations

from lapservo._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "lapservo.loop.closed_loop": ["ClosedLoop"],  # MuJoCo, mink, OpenCV when a loop is built
    "lapservo.loop.initializers": ["EpisodeDraw", "EpisodeInitializer"],
    "lapservo.loop.observers": ["Callback", "MetricsWriter", "Observer", "Progress",
                                "RecordingObserver", "RunResult"],
    "lapservo.loop.plan": ["PlanError", "check_plan", "feedforward_twist", "make_trajectory"],
    "lapservo.loop.record": ["STAGES", "Episode", "FrameRecord"],
    "lapservo.loop.run": ["run_closed_loop"],
    "lapservo.loop.shaping": ["LatencyBuffer", "TwistShaper", "rate_limit"],
    "lapservo.loop.subset": ["select_tracked", "subset_triangles"],
    "lapservo.loop.timing": ["StageTimer"],
    "lapservo.loop.truth": ["GroundTruthView", "TruthFrame"],
    "lapservo.loop.view": ["LoopView"],
})
