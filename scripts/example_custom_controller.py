"""A view controller written outside lapservo, run through the Python API.

The controller below is plain IBVS on the tracked points (no triangles, no weights) with the
trocar's feasible-twist basis as its allowed DoF. It implements lapservo's controller protocol
(``name``, ``reset()``, ``compute(measurement) -> twist``) and needs no change to lapservo.

    python scripts/example_custom_controller.py --seconds 2
    lapservo run combined --controller example_custom_controller:PointIBVS   (from scripts/)
"""

from __future__ import annotations

import argparse

import numpy as np

from lapservo.features.points import point_interaction_matrices


class PointIBVS:
    """v = -gain B (L B)^+ (s - s*) over the valid tracked points (normalized coordinates)."""

    name = "point_ibvs"

    def __init__(self, gain: float = 4.0) -> None:
        self.gain = gain

    @classmethod
    def from_config(cls, cfg, **context):  # optional: read [controller] (gain) from the file
        return cls(gain=cfg.gain)

    def reset(self) -> None:
        pass

    def compute(self, m) -> np.ndarray:
        ok = m.valid & (m.Z_m > 0)
        if ok.sum() < 3:
            return np.zeros(6)
        xy = m.camera.pixel_to_normalized(m.uv_px[ok])
        xy0 = m.camera.pixel_to_normalized(m.uv_ref_px[ok])
        L = point_interaction_matrices(xy, m.Z_m[ok]).reshape(-1, 6)
        B = np.eye(6) if m.basis is None else m.basis
        u = np.linalg.lstsq(L @ B, (xy - xy0).reshape(-1), rcond=None)[0]
        return -self.gain * (B @ u)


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
    res = run_closed_loop(cfg, ns.out, controller=PointIBVS(gain=4.0))
    m = res.metrics
    print(
        f"controller {m['controller']}: ROI view error mean {m['roi_view_error_px']['mean']:.2f} px,"
        f" RCM error max {m['rcm_error_mm']['max']:.3f} mm over {res.frames} frames"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
