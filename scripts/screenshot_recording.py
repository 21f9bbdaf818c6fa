"""Screenshots of a run's recording in the real Rerun viewer, headless (docs/recording.md).

    python scripts/screenshot_recording.py runs/demo/recording.rrd --out docs/img --time 4.5

Opens the recording in the viewer shipped with rerun-sdk (Vulkan; on a machine without GPU
Mesa's lavapipe), under the display in $DISPLAY or else a private Xvfb it starts, pauses at
``--time`` (sim time, s) and saves one PNG per shot: the layout as recorded, then with other
tabs shown (the close 3-D view, the tracker and controller plots, the scenario and the
summary), rebuilt from the recording's ``run/layout`` document into a copy of the recording. Needs
``apt-get install -y xvfb mesa-vulkan-drivers`` on a bare Debian; where no display server can
start it says so and exits 0 with nothing written ("skipped").
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: (file name, active tabs: 3-D views, texts, plots) of each shot.
SHOTS = (
    ("recording_overview.png", (0, 0, 0)),
    ("recording_close.png", (1, 1, 1)),
    ("recording_scenario.png", (0, 1, 2)),
    ("recording_diagnostics.png", (1, 2, 3)),
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_display() -> tuple[str | None, subprocess.Popen | None, str]:
    """(display, the Xvfb we started or None, why not) : $DISPLAY if set, else a new Xvfb."""
    if os.environ.get("DISPLAY"):
        return os.environ["DISPLAY"], None, ""
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        return None, None, "no $DISPLAY and no Xvfb (apt-get install -y xvfb mesa-vulkan-drivers)"
    for n in range(90, 100):
        if Path(f"/tmp/.X11-unix/X{n}").exists() or Path(f"/tmp/.X{n}-lock").exists():
            continue
        p = subprocess.Popen([xvfb, f":{n}", "-screen", "0", "1920x1200x24", "-nolisten", "tcp"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(50):
            if Path(f"/tmp/.X11-unix/X{n}").exists():
                return f":{n}", p, ""
            if p.poll() is not None:
                break
            time.sleep(0.1)
        p.kill()
        p.wait()
    return None, None, "Xvfb could not start a display on :90-:99"


def read_layout(path: Path) -> dict:
    """The recording's ``run/layout`` document (eyes, image size, plot ranges; the last one
    logged: a run logs it again when it closes), {} when it has none."""
    from rerun.chunk import RrdReader  # Rerun: the recording's reader

    layout: dict = {}
    for ch in RrdReader(path).stream():
        if ch.entity_path == "/run/layout" and ch.is_static:
            rows = ch.to_record_batch().column("TextDocument:text").to_pylist()
            if rows and rows[-1]:
                layout = json.loads(rows[-1][0] if isinstance(rows[-1], list) else rows[-1])
    return layout


def _palette(png: Path, colours: int = 256) -> None:
    """Re-save a screenshot with a palette of ``colours`` (a third of the bytes; the viewer's
    flat colours survive it), when Pillow is there."""
    try:
        from PIL import Image  # Pillow (matplotlib's): optional
    except ImportError:
        return
    with Image.open(png) as im:
        small = im.convert("RGB").quantize(colours, method=Image.Quantize.MEDIANCUT)
    small.save(png, optimize=True)


def with_layout(rrd: Path, layout: dict, active: tuple[int, int, int], out: Path) -> Path:
    """A copy ``out`` of the recording ``rrd`` whose layout shows the tabs ``active`` (its
    chunks as they are, the blueprint rebuilt from its ``run/layout``)."""
    import rerun as rr  # Rerun: the recording's writer and reader
    from rerun.chunk import RrdReader

    from lapservo.recording_blueprint import blueprint_of_layout

    # an application id of its own: the viewer keeps one active layout per application
    rec = rr.RecordingStream(f"lapservo-{out.stem}", recording_id=f"{out.stem}-{os.getpid()}")
    rec.save(str(out))
    rec.send_blueprint(blueprint_of_layout(layout, active))
    rec.send_chunks(list(RrdReader(rrd).stream()))
    rec.flush()
    rec.disconnect()
    return out


def shoot(rrd: Path, out: Path, t_s: float, size: str, settle_s: float) -> list[Path]:
    """Every shot of :data:`SHOTS` of ``rrd`` at ``t_s`` into ``out`` (the display is set)."""
    import rerun as rr  # Rerun: the viewer

    layout = read_layout(rrd)
    rerun_bin = Path(sys.executable).with_name("rerun")
    viewer = rr.Viewer.spawn(
        port=_free_port(), executable_path=str(rerun_bin) if rerun_bin.exists() else None,
        extra_args=["--renderer", "vulkan", "--window-size", size], hide_welcome_screen=True)
    written = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for name, active in SHOTS[: 1 if not layout else None]:  # older: its own layout
                src = with_layout(rrd, layout, active, Path(tmp) / f"{Path(name).stem}.rrd") \
                    if layout else rrd
                store = viewer.open(str(src.resolve())).store_ids[0]
                time.sleep(settle_s)
                viewer.set_time("sim_time", duration=float(t_s), play_state="paused",
                                recording=store)
                time.sleep(settle_s)
                viewer.save_screenshot(str(out / name))
                _palette(out / name)
                written.append(out / name)
    finally:
        viewer.quit()
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    ap.add_argument("--time", type=float, default=4.5, help="sim time of the shots (s)")
    ap.add_argument("--size", default="1600x1000", help="viewer window, WxH (points)")
    ap.add_argument("--settle", type=float, default=4.0, help="seconds to let the viewer draw")
    a = ap.parse_args(argv)
    if not a.recording.is_file():
        print(f"screenshot_recording: error: {a.recording}: no such recording", file=sys.stderr)
        return 2
    display, xvfb, why = start_display()
    if display is None:
        print(f"screenshot_recording: skipped: {why}")
        return 0
    os.environ["DISPLAY"] = display
    a.out.mkdir(parents=True, exist_ok=True)
    try:
        for p in shoot(a.recording, a.out, a.time, a.size, a.settle):
            print(f"wrote {p}")
    finally:
        if xvfb is not None:
            xvfb.terminate()
            xvfb.wait(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
