"""lapservo sweep: statistics over seeds, hashed resumable run folders, Ray end to end."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest

from lapservo.schema import ConfigError
from lapservo.sweep import SweepSpec, expand, mean_interval, paired_difference, parse_seeds
from lapservo.sweep.spec import config_hash, variant_sets
from lapservo.sweep.stats import t975


def test_t_quantiles_and_intervals_match_scipy():
    from scipy import stats

    for df in range(1, 60):
        assert t975(df) == pytest.approx(stats.t.ppf(0.975, df), abs=5e-3), df
    x = np.random.default_rng(0).normal(3.0, 2.0, 12)
    iv = mean_interval(x)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert iv.lo == pytest.approx(lo, rel=1e-3) and iv.hi == pytest.approx(hi, rel=1e-3)
    assert mean_interval([1.0]).lo is None and mean_interval([]).n == 0


def test_paired_difference_cancels_the_scenario_spread():
    rng = np.random.default_rng(1)
    scen = rng.normal(0, 5.0, 10)  # large seed-to-seed spread shared by both controllers
    a = {s: 10 + scen[s] + rng.normal(0, 0.1) for s in range(10)}
    b = {s: 11 + scen[s] + rng.normal(0, 0.1) for s in range(10)}
    unpaired = mean_interval(list(a.values()))
    d = paired_difference(a, b)
    assert d.excludes_zero() and d.hi < 0 and (d.hi - d.lo) < 0.1 * (unpaired.hi - unpaired.lo)
    assert paired_difference({0: 1.0}, {1: 2.0}).n == 0  # no common seed


def test_specs_seeds_variants_and_hashes():
    assert parse_seeds("0-3,7") == [0, 1, 2, 3, 7] and parse_seeds([2, 1, 2]) == [1, 2]
    for bad in ("a-b", "", "-1"):
        with pytest.raises(ConfigError):
            parse_seeds(bad)
    assert variant_sets("noise:3") == ["tracker.pixel_noise_px=3.0"]
    with pytest.raises(ConfigError, match="variant 'wind:3'"):
        variant_sets("wind:3")
    spec = SweepSpec(scenes=["breathing"], controllers=["open_loop", "thesis"], seeds="0-1",
                     variants=["none", "noise:1"], seconds=0.5)
    runs = expand(spec)
    assert len(runs) == 8 and len({r.run_id for r in runs}) == 8
    assert runs[0].run_id == expand(spec)[0].run_id  # stable
    assert config_hash(runs[0].config, 0) != config_hash(runs[0].config, 1)
    with pytest.raises(ValueError, match="scenes"):
        SweepSpec(scenes=[])


@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    os.environ.setdefault("MUJOCO_GL", "egl")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False,
             _node_ip_address="127.0.0.1", runtime_env={"env_vars": {"MUJOCO_GL": "egl", "OPENBLAS_NUM_THREADS": "1"}})
    yield ray
    ray.shutdown()


def test_sweep_runs_on_ray_resumes_and_reports(ray_local, tmp_path):
    from lapservo.sweep.report import write_reports
    from lapservo.sweep.runner import run_sweep

    spec = SweepSpec(scenes=["breathing"], controllers=["open_loop", "thesis"], seeds="0-1",
                     set=["tracker.kind='truth'", "tracker.pixel_noise_px=1.0"], seconds=0.6)
    runs = expand(spec)
    logs: list[str] = []
    rows = run_sweep(runs, tmp_path, log=logs.append)
    assert len(rows) == 4 and {r["status"] for r in rows} <= {"ok", "degraded"}
    assert any("ETA" in line for line in logs)
    for r in runs:  # one folder per resolved configuration, named by its hash
        m = json.loads((tmp_path / "runs" / r.run_id / "metrics.json").read_text())
        assert m["completed"] and m["config"]["run"]["seed"] == r.seed
    noisy = {r["seed"]: r["tracker_error_px_mean"] for r in rows if r["controller"] == "thesis"}
    assert noisy[0] != noisy[1]  # the seed reaches the noise stream
    logs.clear()
    again = run_sweep(runs, tmp_path, log=logs.append)
    assert len(again) == 4 and "4 already finished (skipped), 0 to run" in logs[0]
    write_reports(rows, spec.controllers, tmp_path)
    with (tmp_path / "results.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4 and {"scene", "controller", "seed", "variant", "status",
                                "roi_view_error_px_mean", "real_time_factor", "run_dir"} <= set(table[0])
    md = (tmp_path / "summary.md").read_text()
    assert "| thesis - open_loop |" in md and "**" in md  # servoing helps, interval excludes 0
    assert (tmp_path / "summary.png").stat().st_size > 5_000


def _cli(*args, cwd, **kw):
    import signal
    import subprocess
    import sys

    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    # Ctrl-C as in a terminal: a test run started in the background (`cmd &` in a script) has
    # SIGINT ignored, and its children would inherit that
    return subprocess.Popen([sys.executable, "-m", "lapservo.cli", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL), **kw)


def test_ctrl_c_keeps_the_finished_runs_and_writes_their_reports(tmp_path):
    import signal
    import time

    pytest.importorskip("ray")
    p = _cli("sweep", "breathing", "--controllers", "thesis", "--seeds", "0-5", "--seconds", "1.5",
             "--set", "tracker.kind='truth'", "--workers", "1", "--out", "s", cwd=tmp_path)
    deadline = time.time() + 300
    done = []
    while time.time() < deadline and not done:
        done = [d for d in (tmp_path / "s" / "runs").glob("*/metrics.json")
                if json.loads(d.read_text()).get("completed")] if (tmp_path / "s" / "runs").exists() else []
        assert p.poll() is None, p.communicate()[1][-2000:]
        time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=180)
    assert p.returncode == 130, err[-2000:]
    with (tmp_path / "s" / "results.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert 1 <= len(table) < 6 and all(r["status"] == "ok" for r in table)
    # started again, the sweep skips what was kept
    q = _cli("sweep", "breathing", "--controllers", "thesis", "--seeds", "0-5", "--seconds", "1.5",
             "--set", "tracker.kind='truth'", "--workers", "1", "--out", "s", cwd=tmp_path)
    out, err = q.communicate(timeout=600)
    assert q.returncode == 0, err[-2000:]
    assert f"{len(table)} already finished (skipped)" in out + err


def test_the_address_path_runs_on_a_separately_started_ray_cluster(tmp_path):
    """The --address path (a cluster): a Ray head started by `ray start`, as on a cluster's
    head node, and the sweep connects to it."""
    import socket
    import subprocess
    import sys

    pytest.importorskip("ray")
    ray_bin = os.path.join(os.path.dirname(sys.executable), "ray")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, MUJOCO_GL="egl", OPENBLAS_NUM_THREADS="1")
    subprocess.run([ray_bin, "start", "--head", f"--port={port}", "--num-cpus=1",
                    "--node-ip-address=127.0.0.1", "--disable-usage-stats",
                    "--include-dashboard=false"], check=True, env=env, capture_output=True,
                   timeout=120)
    try:
        p = _cli("sweep", "breathing", "--controllers", "open_loop", "--seeds", "0-1",
                 "--seconds", "0.5", "--address", f"127.0.0.1:{port}", "--out", "s", cwd=tmp_path)
        out, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-3000:]
        assert "2 to run" in out + err and (tmp_path / "s" / "results.csv").exists()
        # the runs land in the sweep folder, not in the cluster workers' working folder
        assert len(list((tmp_path / "s" / "runs").glob("*/metrics.json"))) == 2
    finally:
        subprocess.run([ray_bin, "stop", "--force"], env=env, capture_output=True, timeout=120)
