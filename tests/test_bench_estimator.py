"""scripts/bench_estimator.py: the estimators take turns in blocks, and the table and JSON
report every block (a tiny real run in a subprocess: the script pins BLAS threads at import)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_reachable_from_the_cli():
    from lapservo import cli

    assert (cli._SCRIPTS / cli._BENCHES["estimator"]).name == "bench_estimator.py"


def test_a_tiny_bench_interleaves_blocks_and_writes_them(tmp_path):
    out = tmp_path / "bench.json"
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts/bench_estimator.py"), "--vertices", "400",
         "--estimators", "rest", "deform", "--repeats", "9", "--blocks", "3", "--out", str(out)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert doc["meta"]["blas_threads"] == "1"
    rows = {row["estimator"]: row for row in doc["rows"]}
    assert set(rows) == {"rest", "deform"}
    for row in rows.values():
        assert row["repeats"] == 9 and row["blocks"] == 3
        b = row["cpu_ms_block_medians"]
        assert len(b) == 3 and all(v > 0 for v in b)
        assert min(b) <= row["cpu_ms_median"] <= max(b)  # the median of equal blocks
        assert row["ms_p90"] >= row["ms_median"] > 0
    assert rows["deform"]["reset_s"] > 0  # the basis is built at reset
    table = r.stdout.split("| vertices |")[1]
    assert table.count("| 400 |") == 2 and "block medians" in table


def test_bad_input_is_refused_in_one_line_naming_what_is_wrong(tmp_path):
    for args, says in ((["--blocks", "0"], "--blocks must be >= 1 and --repeats >= --blocks"),
                       (["--blocks", "5", "--repeats", "4"], "--repeats >= --blocks"),
                       (["--vertices", "10"], "target_vertices must be >= 100, got 10"),
                       (["--vertices", "400", "--estimators", "nope"], "unknown estimator 'nope'")):
        r = subprocess.run([sys.executable, str(ROOT / "scripts/bench_estimator.py"), *args],
                           capture_output=True, text=True, timeout=120, cwd=tmp_path)
        assert r.returncode == 2 and says in r.stderr and "Traceback" not in r.stderr, r.stderr
