"""Atomic output files (lapservo.metrics): a failed write leaves the old file whole, a reader
never sees a part, modes follow the umask, and a final write on a full disk uses the reserve."""

from __future__ import annotations

import errno
import json
import os
import threading
from pathlib import Path

import pytest

from lapservo.metrics import RESERVE_NAME, atomic_write_text, release_space, reserve_space


def test_a_failed_write_leaves_the_old_file_whole_and_no_temp(tmp_path, monkeypatch):
    path = tmp_path / "metrics.json"
    atomic_write_text(path, json.dumps({"frames": 10}))
    monkeypatch.setenv("LAPSERVO_FAULT", "metrics=enospc")
    with pytest.raises(OSError) as e:
        atomic_write_text(path, json.dumps({"frames": 20}), fault="metrics")
    assert e.value.errno == errno.ENOSPC
    assert json.loads(path.read_text()) == {"frames": 10}
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_a_reader_never_sees_a_partial_file(tmp_path):
    path = tmp_path / "metrics.json"
    atomic_write_text(path, json.dumps({"i": -1}))
    stop, seen, bad = threading.Event(), [], []

    def reader():
        while not stop.is_set():
            try:
                seen.append(json.loads(path.read_text())["i"])
            except ValueError as e:  # a partial file would not parse
                bad.append(e)

    t = threading.Thread(target=reader)
    t.start()
    for i in range(200):
        atomic_write_text(path, json.dumps({"i": i, "pad": "x" * 20_000}))
    stop.set()
    t.join()
    assert not bad and len(seen) > 0 and seen == sorted(seen)


@pytest.mark.parametrize("umask,mode", [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_files_take_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "a.json", "{}")
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == mode


def test_a_final_write_on_a_full_disk_uses_the_reserve_once(tmp_path, monkeypatch):
    assert reserve_space(tmp_path, 64 * 1024)
    assert (tmp_path / RESERVE_NAME).stat().st_size == 64 * 1024
    calls = []
    real = Path.write_text

    def full_once(self, text, *a, **k):  # the disk is full until the reserve is released
        calls.append(self.name)
        if (tmp_path / RESERVE_NAME).exists():
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, text, *a, **k)

    monkeypatch.setattr(Path, "write_text", full_once)
    with pytest.raises(OSError):  # not a final write: the reserve is kept
        atomic_write_text(tmp_path / "m.json", "{}")
    assert (tmp_path / RESERVE_NAME).exists()
    atomic_write_text(tmp_path / "m.json", '{"ok": 1}', reserve=True)
    assert json.loads((tmp_path / "m.json").read_text()) == {"ok": 1}
    assert not (tmp_path / RESERVE_NAME).exists() and len(calls) == 3
    assert not release_space(tmp_path)  # released once, nothing left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.json"]
