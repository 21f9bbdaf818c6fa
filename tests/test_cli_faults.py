"""Status always true (issue 21, items 2 and 3): a signal or an error at each moment of a run,
and a full disk, as a user meets them (the real ``lapservo`` command in a subprocess). The
moment is chosen with the test hook ``LAPSERVO_FAULT`` (lapservo.faults), never by sleeping."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from lapservo.loop.health import exit_code

ENV = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
RERUN = Path(sys.executable).parent / "rerun"
FRAMES = 15  # --seconds 0.5 at the breathing scene's 29.4 Hz
RUN = ("run", "breathing", "--seconds", "0.5", "--quiet", "--set", "run.metrics_every_s=0.1",
       "--out", "r")


def cli(*args, cwd, fault=None, timeout=600):
    env = dict(ENV)
    env.pop("LAPSERVO_FAULT", None)
    if fault:
        env["LAPSERVO_FAULT"] = fault
    return subprocess.run([sys.executable, "-m", "lapservo.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=timeout)


def metrics(run_dir: Path) -> dict:
    return json.loads((run_dir / "metrics.json").read_text())


def listed(stdout: str) -> list[str]:
    """The files of the "wrote DIR/: a, b" line."""
    m = re.search(r"^wrote [^:]*/: (.*)$", stdout, re.M)
    assert m, stdout
    return [] if m.group(1) == "nothing" else [f.split(" (")[0] for f in m.group(1).split(", ")]


def assert_listed_files_exist(p, run_dir: Path) -> list[str]:
    names = listed(p.stdout)
    for n in names:
        assert (run_dir / n).is_file() and (run_dir / n).stat().st_size > 0, (n, p.stdout)
    assert not (run_dir / ".reserve").exists()
    return names


def rrd_verifies(path: Path) -> bool:
    v = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True,
                       timeout=120)
    return v.returncode == 0


# ----------------------------------------------------------------------------- signals


def test_a_signal_while_the_scene_is_built_leaves_nothing(tmp_path):
    p = cli(*RUN, cwd=tmp_path, fault="build=SIGTERM")
    assert p.returncode == 143, p.stderr[-2000:]
    assert "interrupted by SIGTERM before the run started; nothing written" in p.stderr
    assert "Traceback" not in p.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("point,sig,frames", [
    ("start", "SIGTERM", 1),  # before the first frame: it stops at the first frame's end
    ("frame:3", "SIGTERM", 5),  # while frame 4 steps: it stops at that frame's end
    ("frame:3", "SIGINT", 5),
    ("frame:3", "SIGHUP", 5),
])
@pytest.mark.slow
def test_a_signal_during_the_run_stops_it_at_a_frame_end(tmp_path, point, sig, frames):
    p = cli(*RUN, cwd=tmp_path, fault=f"{point}={sig}")
    signum = getattr(signal, sig)
    assert p.returncode == 128 + signum, p.stderr[-2000:]
    m = metrics(tmp_path / "r")
    assert m["status"] == "interrupted" and m["signal"] == sig and not m["completed"]
    assert m["frames"] == frames and len(m["series"]["t_s"]) == frames
    assert exit_code(m["status"], signum) == p.returncode
    assert f"interrupted by {sig} after {frames} frames" in p.stderr and "Traceback" not in p.stderr
    names = assert_listed_files_exist(p, tmp_path / "r")
    assert "recording.rrd" in names and rrd_verifies(tmp_path / "r" / "recording.rrd")


@pytest.mark.slow
@pytest.mark.parametrize("point", ["last_frame", "metrics_final", "summary"])
def test_a_signal_after_the_last_frame_finishes_every_file_then_says_interrupted(tmp_path, point):
    p = cli(*RUN, cwd=tmp_path, fault=f"{point}=SIGTERM")
    assert p.returncode == 143, p.stderr[-2000:]
    m = metrics(tmp_path / "r")
    assert m["status"] == "interrupted" and m["signal"] == "SIGTERM"
    assert m["completed"] and m["frames"] == FRAMES and len(m["series"]["t_s"]) == FRAMES
    assert any("SIGTERM came after the last frame" in w for w in m["warnings"])
    assert "status: interrupted (SIGTERM)" in p.stdout
    names = assert_listed_files_exist(p, tmp_path / "r")
    assert names == ["metrics.json", "summary.png", "recording.rrd"]
    assert rrd_verifies(tmp_path / "r" / "recording.rrd")


# ----------------------------------------------------------------------------- errors


def test_an_error_while_building_is_a_failure_with_its_trace(tmp_path):
    p = cli(*RUN, cwd=tmp_path, fault="build=error")
    assert p.returncode == 1, p.stderr[-2000:]
    m = metrics(tmp_path / "r")
    assert m["status"] == "failed" and m["frames"] == 0 and "RuntimeError" in m["error"]
    assert "fault injected at build" in (tmp_path / "r" / "traceback.txt").read_text()
    assert p.stderr.count("lapservo: error:") == 1 and "Traceback" not in p.stderr
    assert assert_listed_files_exist(p, tmp_path / "r") == ["metrics.json", "traceback.txt"]


@pytest.mark.parametrize("point,frames,completed", [("frame:3", 4, False),
                                                    ("metrics_final", FRAMES, False)])
@pytest.mark.slow
def test_an_error_during_a_frame_or_the_final_write_is_failed(tmp_path, point, frames, completed):
    p = cli(*RUN, cwd=tmp_path, fault=f"{point}=error")
    assert p.returncode == 1, p.stderr[-2000:]
    m = metrics(tmp_path / "r")
    assert m["status"] == "failed" and "RuntimeError: fault injected" in m["error"]
    assert m["completed"] is completed
    if point.startswith("frame"):
        assert m["frames"] == frames
    assert "fault injected" in (tmp_path / "r" / "traceback.txt").read_text()
    assert p.stderr.count("lapservo: error:") == 1 and "Traceback" not in p.stderr
    assert "traceback.txt" in assert_listed_files_exist(p, tmp_path / "r")


@pytest.mark.slow
def test_a_summary_that_cannot_be_drawn_is_a_warning_and_not_listed(tmp_path):
    p = cli(*RUN, cwd=tmp_path, fault="summary=error")
    assert p.returncode == 3, p.stderr[-2000:]
    m = metrics(tmp_path / "r")
    assert m["status"] == "degraded" and m["completed"]
    assert any("summary.png could not be drawn" in w for w in m["warnings"])
    assert assert_listed_files_exist(p, tmp_path / "r") == ["metrics.json", "recording.rrd"]


# ----------------------------------------------------------------------------- a full disk


@pytest.mark.slow
@pytest.mark.parametrize("point", ["metrics", "metrics_final"])
def test_a_full_disk_injected_is_a_clear_failure(tmp_path, point):
    p = cli(*RUN, "--no-record", cwd=tmp_path, fault=f"{point}=enospc")
    assert p.returncode == 1, p.stderr[-2000:]
    m = metrics(tmp_path / "r")  # readable
    assert m["status"] == "failed" and "No space left on device" in m["error"]
    assert "OutputError" in m["error"]
    assert p.stderr.count("lapservo: error:") == 1 and "Traceback" not in p.stderr
    assert "No space left on device" in p.stderr
    assert_listed_files_exist(p, tmp_path / "r")


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MB tmpfs with 1.5 MB already used (root only)."""
    d = tmp_path / "disk"
    d.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(d)],
                      capture_output=True).returncode != 0:
        pytest.skip("mounting a tmpfs needs root (the injected ENOSPC tests cover the logic)")
    try:
        (d / "fill").write_bytes(bytes(1_500_000))
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=False)


@pytest.mark.slow
def test_a_real_full_disk_fails_clearly_and_keeps_what_was_written(small_disk):
    p = cli("run", "breathing", "--seconds", "3", "--quiet", "--out", "r", cwd=small_disk)
    assert p.returncode == 1, p.stderr[-3000:]
    run_dir = small_disk / "r"
    m = metrics(run_dir)
    assert m["status"] == "failed" and "No space left on device" in m["error"]
    assert m["error"].startswith("OutputError")
    assert p.stderr.startswith("lapservo: error: ") and p.stderr.count("\n") == 1, p.stderr
    names = assert_listed_files_exist(p, run_dir)
    assert "metrics.json" in names
    rec = run_dir / "recording.rrd"
    if rrd_verifies(rec):
        assert "recording.rrd (incomplete)" not in p.stdout
    else:  # named as incomplete, in the output and in metrics.json
        assert "recording.rrd (incomplete)" in p.stdout
        assert any("recording.rrd is incomplete" in w for w in m["warnings"])
        merged = small_disk.parent / "merged.rrd"  # as the warning says: merge recovers it
        subprocess.run([str(RERUN), "rrd", "merge", str(rec), "-o", str(merged)],
                       capture_output=True, check=True, timeout=120)
        assert rrd_verifies(merged)
    tb = run_dir / "traceback.txt"
    assert not tb.exists() or tb.stat().st_size > 0


@pytest.mark.slow
def test_a_signal_during_compare_stops_it_with_a_true_table(tmp_path):
    p = cli("compare", "breathing", "--controllers", "open_loop,thesis", "--seconds", "0.5",
            "--no-record", "--quiet", "--out", "c", cwd=tmp_path, fault="frame:3=SIGTERM")
    assert p.returncode == 143, p.stderr[-2000:]
    doc = json.loads((tmp_path / "c" / "comparison.json").read_text())["controllers"]
    assert list(doc) == ["open_loop"] and doc["open_loop"]["status"] == "interrupted"
    assert "| open_loop | interrupted |" in (tmp_path / "c" / "comparison.md").read_text()
    assert not (tmp_path / "c" / "thesis").exists()
