"""A vertex tracker written outside lapservo, run through the Python API.

The tracker below follows the registered vertices with OpenCV's plain pyramidal Lucas-Kanade,
frame to frame, with a forward-backward check. It implements lapservo's tracker protocol
(``register(frame, vertex_ids, uv0_px, mesh_faces)`` and ``update(frame) -> TrackResult``) and
needs no change to lapservo.

    python scripts/example_custom_tracker.py --seconds 2
    lapservo run breathing --tracker example_custom_tracker:PlainLK   (from scripts/)
"""

from __future__ import annotations

import argparse

import cv2
import numpy as np

from lapservo.tracking.base import TrackResult


class PlainLK:
    """Frame-to-frame pyramidal LK (21 px window, 3 levels) with a 0.5 px forward-backward check."""

    name = "plain_lk"

    def register(self, frame, vertex_ids, uv0_px, mesh_faces=None) -> TrackResult:
        self.ids = np.asarray(vertex_ids, dtype=np.int64)
        self.uv = np.asarray(uv0_px, dtype=np.float32).copy()
        self.valid = np.ones(len(self.ids), bool)
        self.prev = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        return self._result(frame)

    def update(self, frame) -> TrackResult:
        gray = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        lk = dict(winSize=(21, 21), maxLevel=3)
        p1, st1, _ = cv2.calcOpticalFlowPyrLK(self.prev, gray, self.uv.reshape(-1, 1, 2), None, **lk)
        p0, st0, _ = cv2.calcOpticalFlowPyrLK(gray, self.prev, p1, None, **lk)
        fb = np.linalg.norm(p0.reshape(-1, 2) - self.uv, axis=1)
        ok = (st1.ravel() == 1) & (st0.ravel() == 1) & (fb < 0.5)
        self.uv = np.where(ok[:, None], p1.reshape(-1, 2), self.uv)
        self.valid &= ok
        self.prev = gray
        return self._result(frame)

    def _result(self, frame) -> TrackResult:
        return TrackResult(
            self.uv.astype(float), self.valid.copy(), self.valid.astype(float), self.ids.copy(),
            int(getattr(frame, "index", -1)),
        )


def main(argv=None) -> int:
    from lapservo.config import load_config
    from lapservo.loop import run_closed_loop
    from lapservo.resources import scene_path

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="breathing")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--out", default=None)
    ns = ap.parse_args(argv)
    cfg = load_config(scene_path(ns.scene), [f"run.seconds={ns.seconds}", "recording.enabled=false"])
    res = run_closed_loop(cfg, ns.out, tracker=PlainLK())
    m = res.metrics
    print(
        f"tracker {m['tracker']}: tracker error mean {m['tracker_error_px']['mean']:.2f} px, "
        f"valid {m['tracker_valid_fraction']['mean']:.0%}; ROI view error mean "
        f"{m['roi_view_error_px']['mean']:.2f} px over {res.frames} frames"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
