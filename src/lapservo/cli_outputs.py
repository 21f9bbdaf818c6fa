"""The CLI's output folder: checked before any work, prepared, and finished so that what it
says is true (metrics.json's status, the files listed as written)."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import traceback
from pathlib import Path

from lapservo.config import config_to_dict
from lapservo.errors import InputError, OutputFolderError
from lapservo.metrics import RESERVE_NAME, atomic_write_text, read_metrics, release_space

#: Files a run writes into its folder (removed first by --overwrite).
RUN_FILES = ("metrics.json", "summary.png", "recording.rrd", "traceback.txt",
             "comparison.json", "comparison.md", "comparison.rrd", RESERVE_NAME)

#: The summarised metrics printed and compared.
SUMMARY_KEYS = (
    "roi_view_error_px",
    "roi_tracked_view_error_px",
    "view_error_px",
    "pose_deviation_mm",
    "pose_deviation_deg",
    "rcm_error_mm",
    "tracker_error_px",
)


class BadInput(InputError):
    """Bad input found before any expensive work: exit code 2, one line, no traceback."""


def out_path(text: str) -> Path:
    """``--out``'s type: a path, not an empty string (which would silently mean ".")."""
    if not text.strip():
        raise argparse.ArgumentTypeError('"" is not a folder; give one, e.g. --out runs/try1')
    return Path(text)


def check_out_dir(out: Path, overwrite: bool) -> None:
    """Refuse a path that is a file, a non-empty folder without
    ``--overwrite``, or one under a file or a folder that cannot be written (nothing is
    created here)."""
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise OutputFolderError(
            f"--out {out}: the folder is not empty (an earlier run?); choose another folder or "
            "pass --overwrite to replace its run files"
        )
    up = out.absolute()
    while not up.exists():
        up = up.parent
    if not up.is_dir() or not os.access(up, os.W_OK | os.X_OK):
        raise OutputFolderError(f"--out {out}: cannot write there ({up} is not a writable folder)")


def prepare_out_dir(out: Path, overwrite: bool) -> None:
    """Create ``out`` and check that it is writable; with ``overwrite``, remove the old run's
    files first (so no stale recording sits beside new metrics)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        if overwrite:
            for name in RUN_FILES:
                (out / name).unlink(missing_ok=True)
            for sub in out.iterdir():  # compare: one folder per controller
                if sub.is_dir() and (sub / "metrics.json").exists():
                    shutil.rmtree(sub)
        probe = out / f".write-test.{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise OutputFolderError(f"--out {out}: cannot write there ({e.strerror or e})") from e


def recording_complete(path: Path) -> bool:
    """True when a Rerun file ends with its footer (``RRF2FOOT`` and a 4-byte version, as
    rerun-sdk 0.46 writes it): ``rerun rrd verify`` refuses a file without it."""
    try:
        with open(path, "rb") as f:
            f.seek(max(0, os.path.getsize(path) - 16))
            return b"RRF2FOOT" in f.read()
    except OSError:
        return False


def write_traceback(out: Path, exc: BaseException) -> bool:
    """``traceback.txt`` (whole or absent); False when it cannot be written."""
    text = "".join(traceback.format_exception(exc))
    try:
        atomic_write_text(out / "traceback.txt", text, reserve=True, fault="traceback")
        return True
    except OSError:
        return False


def write_failure(out: Path, cfg, exc: BaseException) -> None:
    """A run that failed before its first frame: metrics.json says so (status failed, the
    error, no frame), the traceback beside it."""
    doc = {"scene": cfg.name, "status": "failed", "completed": False,
           "error": f"{type(exc).__name__}: {exc}", "signal": None, "warnings": [],
           "frames": 0, "config": config_to_dict(cfg)}
    write_traceback(out, exc)
    try:
        atomic_write_text(out / "metrics.json", json.dumps(doc, indent=1), reserve=True)
    except OSError:
        pass  # the one error line says it all


INCOMPLETE = ("recording.rrd is incomplete: its footer could not be written (a full disk?); "
              "`rerun rrd verify` refuses it and `rerun rrd merge` recovers the frames it holds")


def finish_run_files(out: Path, recording: bool, late: BaseException | None,
                     error: BaseException | None = None) -> dict | None:
    """After a run: a metrics.json the run could not finish (still ``running``) gets the
    ``error`` that stopped it; an incomplete recording is named (a warning: ``degraded``, or
    ``failed`` stays); a signal that came while the outputs were written makes it
    ``interrupted``. metrics.json is rewritten when that changed it. Returns the metrics (None:
    there are none)."""
    m = read_metrics(out)
    if m is None:
        return None
    changed = False
    if m.get("status") == "running" and error is not None:
        interrupted = isinstance(error, KeyboardInterrupt)
        m.update(status="interrupted" if interrupted else "failed", completed=False,
                 error=f"{type(error).__name__}: {error}",
                 signal=getattr(error, "signal_name", "SIGINT") if interrupted else None)
        changed = True
    rec = out / "recording.rrd"
    if recording and rec.exists() and not recording_complete(rec):
        m.setdefault("warnings", []).append(INCOMPLETE)
        m["status"] = "degraded" if m.get("status") == "ok" else m.get("status")
        changed = True
    if late is not None and m.get("status") != "failed":
        name = getattr(late, "signal_name", "SIGINT")
        m.update(status="interrupted", signal=name)
        m.setdefault("warnings", []).append(
            f"{name} came after the last frame, while the outputs were written: every frame ran "
            "and every file was finished first")
        changed = True
    if changed:
        try:
            atomic_write_text(out / "metrics.json", json.dumps(m, indent=1), reserve=True)
        except OSError as e:
            m.update(status="failed", error=f"OutputError: metrics.json could not be finished ({e})")
    release_space(out)
    return m


def written_files(out: Path, m: dict | None) -> str:
    """The run files that exist in ``out``, as the CLI lists them."""
    names = []
    for name in ("metrics.json", "summary.png", "recording.rrd", "traceback.txt"):
        p = out / name
        if not p.is_file() or (name == "traceback.txt" and p.stat().st_size == 0):
            continue
        if name == "recording.rrd" and INCOMPLETE in ((m or {}).get("warnings") or []):
            name += " (incomplete)"
        names.append(name)
    return ", ".join(names)


def write_comparison(out: Path, table: dict) -> None:
    """``comparison.json`` as ``{"controllers": {NAME: metrics}}`` and a markdown table with
    each run's status."""
    out.mkdir(parents=True, exist_ok=True)
    slim = {k: {kk: vv for kk, vv in v.items() if kk != "series"} for k, v in table.items()}
    atomic_write_text(out / "comparison.json", json.dumps({"controllers": slim}, indent=1))
    cols = SUMMARY_KEYS
    lines = [
        "| controller | status | " + " | ".join(f"{c} mean / p95" for c in cols)
        + " | fallbacks |",
        "|---" * (len(cols) + 3) + "|",
    ]
    for name, m in slim.items():
        cells = []
        for c in cols:
            v = m.get(c) or {}
            cells.append("n/a" if v.get("mean") is None else f"{v['mean']:.2f} / {v['p95']:.2f}")
        lines.append(f"| {name} | {m.get('status')} | " + " | ".join(cells)
                     + f" | {m.get('controller_fallbacks')} |")
    atomic_write_text(out / "comparison.md", "\n".join(lines) + "\n")
