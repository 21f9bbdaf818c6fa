"""lapservo sweep: statistics over seeds, hashed resumable run folders, Ray end to end."""

from __future__ import annotations

import csv
import json
import os
import re
from pathlib import Path
from types import SimpleNamespace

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


def test_no_interval_and_never_significant_without_spread_or_below_three_values():
    same = mean_interval([2.6, 2.6, 2.6])  # the "2.60 [2.60, 2.60]"
    assert same.lo is None and same.hi is None and not same.excludes_zero()
    assert same.fmt() == "2.60 (n=3, all equal: no spread)" and "[" not in same.fmt()
    assert mean_interval([0.0] * 5).lo is None  # all zero: no spread either
    # a constant paired difference (identical scenarios, different controllers): zero variance
    a = {s: 2.6 for s in range(5)}
    b = {s: 1.1 for s in range(5)}
    d = paired_difference(a, b)
    assert d.mean == pytest.approx(1.5) and d.std == 0.0 and not d.excludes_zero()
    # two seeds, however far from 0: no interval (t = 12.7, one difference as the spread)
    two = paired_difference({0: 10.0, 1: 10.2}, {0: 1.0, 1: 1.1})
    assert two.n == 2 and two.lo is None and not two.excludes_zero()
    assert two.fmt() == "9.05 (n=2, no interval below 3)"
    # three values with a spread: a real interval, marked when it excludes 0
    three = paired_difference({0: 10.0, 1: 10.2, 2: 10.1}, {0: 1.0, 1: 1.1, 2: 1.3})
    assert three.n == 3 and three.lo is not None and three.excludes_zero()
    assert not mean_interval([1.0, 2.0, 3.0]).excludes_zero()  # [-0.48, 4.48] holds 0


#: An interval as the report prints it, e.g. "[2.41, 2.79]".
INTERVAL = re.compile(r"\[-?\d+\.\d+, -?\d+\.\d+\]")


def _rows(values: dict) -> list[dict]:
    """results.csv rows: controller -> per-seed ROI/tracked/whole-view means."""
    return [{"scene": "breathing", "variant": "none", "controller": c, "seed": s, "run_id": f"{c}{s}",
             "status": "ok", "roi_view_error_px_mean": v, "roi_tracked_view_error_px_mean": v,
             "view_error_px_mean": v, "pose_deviation_mm_mean": 1.0, "rcm_error_mm_max": 0.1}
            for c, vs in values.items() for s, v in enumerate(vs)]


def test_a_degenerate_sweep_report_shows_no_interval_and_marks_nothing(tmp_path):
    from lapservo.sweep.report import summary_markdown, write_reports

    rows = _rows({"thesis": [2.6, 2.6, 2.6], "stacked": [3.1, 3.1, 3.1]})  # identical seeds
    md = summary_markdown(rows, ["thesis", "stacked"]).split("## breathing")[1]  # the tables
    assert "**" not in md and not INTERVAL.search(md)
    assert "| thesis - stacked | -0.50 (n=3, all equal: no spread) |" in md
    two = summary_markdown(_rows({"thesis": [2.0, 2.2], "stacked": [9.0, 9.1]}),
                           ["thesis", "stacked"]).split("## breathing")[1]
    assert "**" not in two and "(n=2, no interval below 3)" in two
    spread = summary_markdown(_rows({"thesis": [2.0, 2.2, 2.1], "stacked": [9.0, 9.1, 9.3]}),
                              ["thesis", "stacked"]).split("## breathing")[1]
    assert "| thesis - stacked | -7.03 [" in spread and "**" in spread  # the same code marks it
    write_reports(rows, ["thesis", "stacked"], tmp_path)  # figures without error bars
    assert (tmp_path / "summary.png").stat().st_size > 5_000
    assert (tmp_path / "paired.png").stat().st_size > 5_000


def _spec(scene="breathing", sets=(), seeds="0-2"):
    return expand(SweepSpec(scenes=[scene], controllers=["thesis", "stacked"], seeds=seeds,
                            set=list(sets), seconds=1.0))


def test_identical_seeds_are_found_from_the_drawn_scenarios():
    from lapservo.sweep.seeds import (
        check_seeds_differ,
        identical_seed_groups,
        randomized_packaged_scenes,
    )

    on = "randomize.enabled=true"
    (g,) = identical_seed_groups(_spec())
    assert (g.scene, g.variant, g.seeds) == ("breathing", "none", (0, 1, 2))
    assert "not enabled" in g.why
    assert "sets no range" in identical_seed_groups(_spec(sets=[on]))[0].why
    # an empty range draws the same value for every seed
    assert identical_seed_groups(_spec(sets=[on, "randomize.breathing_phase=[0.3, 0.3]"]))
    # a drawn breathing phase changes nothing in a scene without breathing
    assert identical_seed_groups(_spec("retraction", [on, "randomize.breathing_phase=[0.0, 1.0]"]))
    assert not identical_seed_groups(_spec(sets=[on, "randomize.breathing_phase=[0.0, 1.0]"]))
    assert not identical_seed_groups(_spec("randomized"))
    assert not identical_seed_groups(_spec(seeds="4"))  # one seed: nothing to compare
    noisy = identical_seed_groups(_spec(sets=["tracker.pixel_noise_px=1.0"]))[0].why
    assert noisy.endswith("(the seeds differ only in the tracker's noise stream)")
    assert "randomized" in randomized_packaged_scenes()
    assert "breathing" not in randomized_packaged_scenes()
    with pytest.raises(ConfigError, match=r"seeds 0-2 all draw the same scenario for scene "
                       r"'breathing'.*packaged: [^)]*randomized.*--allow-identical-seeds"):
        check_seeds_differ(_spec())


def test_the_cli_refuses_identical_seeds_with_one_line(tmp_path, capsys):
    pytest.importorskip("ray")
    from lapservo.cli import main

    out = tmp_path / "s"
    rc = main(["sweep", "breathing", "--controllers", "thesis,stacked", "--seeds", "0-2",
               "--seconds", "2", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert err.startswith("lapservo: error: sweep: seeds 0-2 all draw the same scenario")
    assert len(err.strip().splitlines()) == 1 and "randomized" in err
    assert "--allow-identical-seeds" in err
    for bad, says in ((["--seconds", "0"], "key 'seconds' = 0.0 is out of range"),
                      (["--seeds", "x"], "seeds 'x': use e.g. 0-9")):
        assert main(["sweep", "randomized", *bad, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("lapservo: error: sweep: ") and says in err and err.count("\n") == 1
    for bad, says in ((["--compare-seed", "1"], "--compare-seed needs --record"),
                      (["--record", "--compare-seed", "7"], "--compare-seed 7: not one of")):
        assert main(["sweep", "randomized", "--seeds", "0-2", *bad, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert says in err and err.count("\n") == 1 and not out.exists()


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


def test_joined_variants_apply_each_part_and_the_estimate_columns_only_where_an_estimator_ran():
    from lapservo.sweep.runner import result_row

    sets = variant_sets("estimator:deform+features:estimated+noise:3")
    assert sets == ['estimator.name="deform"', 'controller.features="estimated"',
                    "tracker.pixel_noise_px=3.0"]
    for bad in ("none+noise:3", "estimator:deform+", "noise:3+wind:1"):
        with pytest.raises(ConfigError, match="variant"):
            variant_sets(bad)
    spec = SweepSpec(scenes=["combined"], controllers=["thesis"], seeds="0",
                     variants=["none", "estimator:deform+features:estimated"], seconds=0.5)
    cfg_none, cfg_est = (r.config for r in expand(spec))
    assert cfg_none["estimator"]["name"] == "none"
    assert cfg_none["controller"]["features"] == "tracked"
    assert cfg_est["estimator"]["name"] == "deform"
    assert cfg_est["controller"]["features"] == "estimated"
    labels = {"scene": "combined", "controller": "thesis", "seed": 0, "variant": "none",
              "run_id": "x"}
    plain = result_row({"status": "ok"}, labels, "d")
    assert not any(k.startswith("estimate_") for k in plain)
    est = result_row({"status": "ok", "estimate_roi_untracked_error_mm": {"mean": 1.5}}, labels, "d")
    assert est["estimate_roi_untracked_error_mm_mean"] == 1.5


@pytest.fixture(scope="module")
def other_ray():
    """Another Ray instance running on the machine for the whole module (a user's `ray start
    --head`, started from the venv's bin), announced through RAY_ADDRESS: what a plain
    ``ray.init()`` reads first, so code that joined a running instance would join this one and
    then fail ("num_cpus and num_gpus must not be provided"). It lives in its own temp folder
    (not /tmp/ray's ray_current_cluster) so that it disturbs no other Ray user of the machine,
    and is stopped by ending its process group (not `ray stop`, which stops every instance).
    Yields its address and temp folder."""
    import shutil
    import signal
    import socket
    import subprocess
    import sys
    import tempfile
    import time

    pytest.importorskip("ray")
    ray_bin = os.path.join(os.path.dirname(sys.executable), "ray")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    temp = tempfile.mkdtemp(prefix="rayo", dir="/tmp")  # short: Ray's socket paths are limited
    log = open(os.path.join(temp, "start.log"), "w+")  # noqa: SIM115 - closed below
    # Ray 2.60 turns token authentication on for `ray start` and a local `ray.init()` when the
    # mode is unset and ~/.ray/auth_token exists, but never for a client given an address; and
    # a local `ray.init()` exports RAY_AUTH_MODE=token to this process. The mode is pinned for
    # the module, so no test depends on which ran before it in this process.
    old_auth = os.environ.get("RAY_AUTH_MODE")
    os.environ["RAY_AUTH_MODE"] = "disabled"
    env = dict(os.environ, MUJOCO_GL="egl", OPENBLAS_NUM_THREADS="1")
    env.pop("RAY_ADDRESS", None)
    head = subprocess.Popen(
        [ray_bin, "start", "--head", f"--port={port}", "--num-cpus=1", "--block",
         "--node-ip-address=127.0.0.1", "--disable-usage-stats", "--include-dashboard=false",
         f"--temp-dir={temp}"], env=env, stdout=log, stderr=subprocess.STDOUT,
        start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 120
        while True:  # ready when its GCS accepts connections and it says so
            log.seek(0)
            if "Ray runtime started" in log.read():
                break
            if head.poll() is not None or time.monotonic() > deadline:
                log.seek(0)
                pytest.fail(f"ray start --head did not come up: {log.read()[-2000:]}")
            time.sleep(0.5)
        old = os.environ.get("RAY_ADDRESS")
        os.environ["RAY_ADDRESS"] = address
        yield SimpleNamespace(address=address, temp=Path(temp))
    finally:
        if "old" in locals():
            if old is None:
                os.environ.pop("RAY_ADDRESS", None)
            else:
                os.environ["RAY_ADDRESS"] = old
        if old_auth is None:
            os.environ.pop("RAY_AUTH_MODE", None)
        else:
            os.environ["RAY_AUTH_MODE"] = old_auth
        # SIGTERM lets `ray start --block` stop its processes (it takes ~35 s when it gets
        # there); the instance lives in its own temp folder and process group, so a SIGKILL of
        # the group after a short grace period leaves nothing behind that the rmtree misses
        for sig, wait in ((signal.SIGTERM, 3), (signal.SIGKILL, 30)):
            try:
                os.killpg(head.pid, sig)
                head.wait(timeout=wait)
                break
            except ProcessLookupError:
                break
            except subprocess.TimeoutExpired:
                continue
        log.close()
        shutil.rmtree(temp, ignore_errors=True)


@pytest.fixture(scope="module")
def ray_local(other_ray):
    ray = pytest.importorskip("ray")
    os.environ.setdefault("MUJOCO_GL", "egl")
    ray.init(address="local", num_cpus=1, include_dashboard=False, log_to_driver=False,
             _node_ip_address="127.0.0.1", runtime_env={"env_vars": {"MUJOCO_GL": "egl", "OPENBLAS_NUM_THREADS": "1"}})
    assert ray.get_runtime_context().gcs_address != other_ray.address  # its own instance
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_sweep_runs_on_ray_resumes_and_reports(ray_local, tmp_path):
    from lapservo.sweep.report import write_reports
    from lapservo.sweep.runner import run_sweep

    spec = SweepSpec(scenes=["breathing"], controllers=["open_loop", "thesis"], seeds="0-2",
                     set=["tracker.kind='truth'", "tracker.pixel_noise_px=1.0"], seconds=0.6)
    runs = expand(spec)
    logs: list[str] = []
    rows = run_sweep(runs, tmp_path, log=logs.append)  # on its own Ray, another one running
    assert len(rows) == 6 and {r["status"] for r in rows} <= {"ok", "degraded"}
    assert any("ETA" in line for line in logs)
    for r in runs:  # one folder per resolved configuration, named by its hash
        m = json.loads((tmp_path / "runs" / r.run_id / "metrics.json").read_text())
        assert m["completed"] and m["config"]["run"]["seed"] == r.seed
    noisy = {r["seed"]: r["tracker_error_px_mean"] for r in rows if r["controller"] == "thesis"}
    assert noisy[0] != noisy[1]  # the seed reaches the noise stream
    logs.clear()
    again = run_sweep(runs, tmp_path, log=logs.append)
    assert len(again) == 6 and "6 already finished (skipped), 0 to run" in logs[0]
    write_reports(rows, spec.controllers, tmp_path)
    with (tmp_path / "results.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 6 and {"scene", "controller", "seed", "variant", "status",
                                "roi_view_error_px_mean", "real_time_factor", "run_dir"} <= set(table[0])
    md = (tmp_path / "summary.md").read_text().split("## breathing")[1]  # the tables
    assert "| thesis - open_loop |" in md and " **" in md  # servoing helps, 3 seeds, a spread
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


#: A randomized breathing phase: the seeds draw different scenarios (else the sweep refuses).
PHASE = ("--set", "randomize.enabled=true", "--set", "randomize.breathing_phase=[0.0, 1.0]")


@pytest.mark.slow
def test_ctrl_c_keeps_the_finished_runs_and_writes_their_reports(other_ray, tmp_path):
    import signal
    import time

    pytest.importorskip("ray")
    p = _cli("sweep", "breathing", "--controllers", "thesis", "--seeds", "0-3", "--seconds", "1.0",
             *PHASE, "--set", "tracker.kind='truth'", "--workers", "1", "--out", "s", cwd=tmp_path)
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
    assert 1 <= len(table) < 4 and all(r["status"] == "ok" for r in table)
    # started again, the sweep skips what was kept
    q = _cli("sweep", "breathing", "--controllers", "thesis", "--seeds", "0-3", "--seconds", "1.0",
             *PHASE, "--set", "tracker.kind='truth'", "--workers", "1", "--out", "s", cwd=tmp_path)
    out, err = q.communicate(timeout=600)
    assert q.returncode == 0, err[-2000:]
    assert f"{len(table)} already finished (skipped)" in out + err


@pytest.mark.slow
def test_the_address_path_joins_the_given_cluster(other_ray, tmp_path):
    """--address joins the given cluster (here the module's `ray start --head`, as on a
    cluster's head node): the runs land in the sweep folder, not the cluster's working folder."""
    before = _workers_of(other_ray)
    p = _cli("sweep", "breathing", "--controllers", "open_loop", "--seeds", "0-1", *PHASE,
             "--seconds", "0.5", "--address", other_ray.address, "--out", "s", cwd=tmp_path)
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err[-3000:]
    assert "2 to run" in out + err and (tmp_path / "s" / "results.csv").exists()
    assert len(list((tmp_path / "s" / "runs").glob("*/metrics.json"))) == 2
    assert _workers_of(other_ray) > before  # the tasks ran on that cluster's workers


def _workers_of(ray_instance) -> int:
    """How many worker processes the instance has started (their log files)."""
    return len(list(ray_instance.temp.glob("session_*/logs/python-core-worker-*.log")))


@pytest.mark.slow
def test_an_allowed_degenerate_sweep_runs_on_its_own_ray_and_claims_nothing(other_ray, tmp_path):
    """--allow-identical-seeds: the degenerate sweep of the issue runs (without --address, on a
    private Ray while another instance is announced) and its report shows no interval and no
    significance for the identical seeds. With --record --compare-seed, the seed's runs are
    merged into one recording holding each controller's series under its name."""
    from lapservo.recording_read import read_rows

    before = _workers_of(other_ray)
    p = _cli("sweep", "breathing", "--controllers", "thesis,stacked", "--seeds", "0-2",
             "--seconds", "0.3", "--set", "tracker.kind='truth'", "--workers", "1",
             "--allow-identical-seeds", "--record", "--compare-seed", "1", "--out", "s",
             cwd=tmp_path)
    out, err = p.communicate(timeout=600)
    assert p.returncode == 0, err[-3000:]
    md = (tmp_path / "s" / "summary.md").read_text().split("## breathing")[1]  # the tables
    assert "all equal: no spread" in md and "**" not in md
    assert not INTERVAL.search(md)  # no interval anywhere: every seed is the same run
    assert _workers_of(other_ray) == before  # it never joined the running instance
    merged = tmp_path / "s" / "comparison_seed_1.rrd"
    assert merged.name in out
    rows = read_rows(merged)
    for name in ("thesis", "stacked"):  # each run's series and scope image under its name
        assert rows.get(f"/plots/view_error_px/{name}", 0) >= 9, sorted(rows)[:30]
        assert rows.get(f"/scope/{name}", 0) >= 9


@pytest.mark.slow
def test_failed_runs_name_their_error_type(ray_local, tmp_path):
    from lapservo.sweep.report import summary_markdown
    from lapservo.sweep.runner import run_one, run_sweep
    from lapservo.sweep.spec import RunSpec

    # a lapservo error (bad soft-body settings, found when the scene is built): no retry
    (r,) = expand(SweepSpec(scenes=["breathing"], controllers=["thesis"], seeds="0",
                            set=["physics.timestep_s=0.005", "liver.young_pa=100000.0"],
                            seconds=0.3))
    row = run_one(r.config, r.seed, str(tmp_path / "a"), r.labels)
    assert row["status"] == "failed" and row["error_type"] == "SoftBodyError", row
    assert "young_pa" in row["error"] or "timestep" in row["error"]
    # a bug in a task (a built-in error), retried once by Ray, then named by its type
    bug = RunSpec("breathing", "thesis", 0, "none", None, "0badc0ffee00")
    (got,) = run_sweep([bug], tmp_path / "b", log=lambda s: None)
    assert got["status"] == "failed" and got["error_type"] == "TypeError", got
    md = summary_markdown([row, got], ["thesis"])
    assert "| breathing thesis seed 0 none | SoftBodyError: " in md and "TypeError" in md


def _clear_worker_caches():
    from lapservo.sweep import runner

    for lp in runner._loops.values():
        lp.close()
    runner._loops.clear()
    runner._scenes.clear()


@pytest.mark.slow
def test_a_worker_reusing_what_it_built_gives_the_numbers_of_fresh_runs(tmp_path):
    """A worker keeps the scenes and loops it built across runs: the rows must be those of
    runs that built everything afresh, also when the draw rescales the liver's stiffness (a
    loop that took a scene's already rescaled stiffness as its baseline compounded it: seed 8
    of the randomized scene then failed as too stiff for the step)."""
    from lapservo.sweep.runner import run_one

    runs = expand(SweepSpec(scenes=["randomized"], controllers=["open_loop", "stacked"],
                            seeds="7-8", set=["tracker.kind='truth'"], seconds=0.3))
    keys = ("status", "roi_view_error_px_mean", "pose_deviation_mm_mean", "rcm_error_mm_max")
    _clear_worker_caches()
    try:
        reused = [run_one(r.config, r.seed, str(tmp_path / "a" / r.run_id), r.labels) for r in runs]
        fresh = []
        for r in runs:
            _clear_worker_caches()
            fresh.append(run_one(r.config, r.seed, str(tmp_path / "b" / r.run_id), r.labels))
    finally:
        _clear_worker_caches()
    assert all(f["status"] == "ok" for f in fresh), fresh
    for a, b in zip(reused, fresh, strict=True):
        assert {k: a.get(k) for k in keys} == {k: b.get(k) for k in keys}, (a, b)


@pytest.mark.slow
def test_the_docs_first_examples_draw_different_scenarios(tmp_path):
    """docs/sweeps.md's first commands (as printed) are not refused: their seeds draw
    different scenarios; and a spec file's allow_identical_seeds is read."""
    import shlex

    from lapservo.cli import build_parser
    from lapservo.sweep import load_spec
    from lapservo.sweep.seeds import identical_seed_groups

    text = (Path(__file__).resolve().parents[1] / "docs" / "sweeps.md").read_text()
    block = text.split("```bash", 1)[1].split("```", 1)[0].replace("\\\n", " ")
    cmds = [shlex.split(ln.split("#")[0])[1:] for ln in block.splitlines()
            if ln.strip().startswith("lapservo sweep") and ".toml" not in ln]
    assert len(cmds) == 2
    for argv in cmds:
        ns = build_parser().parse_args(argv)
        spec = SweepSpec(scenes=ns.specs, controllers=ns.controllers.split(","), seeds=ns.seeds,
                         variants=(ns.variants or "none").split(","), set=ns.sets,
                         seconds=ns.seconds)
        assert not identical_seed_groups(expand(spec)), argv
    p = tmp_path / "s.toml"
    p.write_text('[sweep]\nscenes = ["breathing"]\nseeds = "0-2"\nallow_identical_seeds = true\n')
    assert load_spec(p).allow_identical_seeds is True


def test_keys_added_later_leave_the_run_ids_of_older_folders_unchanged_at_their_defaults():
    """A sweep folder written before ``run.max_reset_attempts``, ``liver.repair``,
    ``[estimator]``, ``[[occluders]]`` and ``controller.features`` existed resumes: those keys
    at their defaults do not enter the run id; set otherwise, they do."""
    import copy

    from lapservo.config import SceneConfig, config_to_dict
    from lapservo.sweep.spec import LATER_KEYS, config_hash

    cfg = config_to_dict(SceneConfig())
    old = copy.deepcopy(cfg)
    for path in LATER_KEYS:  # the tree as it was before these keys
        d = old
        for k in path[:-1]:
            d = d[k]
        del d[path[-1]]
    assert config_hash(cfg, 3) == config_hash(old, 3)
    changed = copy.deepcopy(cfg)
    changed["run"]["max_reset_attempts"] = 3
    assert config_hash(changed, 3) != config_hash(cfg, 3)
    changed = copy.deepcopy(cfg)
    changed["estimator"]["name"] = "deform"
    assert config_hash(changed, 3) != config_hash(cfg, 3)


def test_the_published_study_runs_keep_their_run_ids(tmp_path):
    """docs/data/estimation_study.csv names each run of studies/estimation.toml and
    studies/occlusion_two.toml by its run id; a key added to the configuration tree without a
    LATER_KEYS entry (lapservo.sweep.spec) changes them and the published folders no longer
    resume. Checked on one seed of the thesis runs of every scene and variant (69 runs)."""
    from lapservo.sweep import load_spec

    root = Path(__file__).resolve().parents[1]
    published = {(r["scene"], r["controller"], r["variant"], r["seed"]): r["run_id"]
                 for r in csv.DictReader(open(root / "docs/data/estimation_study.csv"))}
    runs = []
    for study in ("estimation", "occlusion_two"):
        text = (root / "studies" / f"{study}.toml").read_text()
        text = text.replace('controllers = ["stacked", "thesis"]', 'controllers = ["thesis"]')
        text = text.replace('seeds = "0-9"', 'seeds = "3"')
        spec = tmp_path / f"{study}.toml"
        spec.write_text(text)
        runs += expand(load_spec(spec))
    assert len(runs) == 5 * 13 + 4
    moved = [(r.labels, published.get((r.labels["scene"], "thesis", r.labels["variant"], "3")))
             for r in runs
             if r.run_id != published.get((r.labels["scene"], "thesis", r.labels["variant"], "3"))]
    assert not moved, (f"{len(moved)} run ids changed, e.g. {moved[0]}: a new configuration key "
                       "needs its path in lapservo.sweep.spec.LATER_KEYS")
