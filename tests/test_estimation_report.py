"""scripts/estimation_report.py: paired ratios on shared seeds, verdicts that need an interval,
and rows for what is missing (synthetic results.csv rows, known answers)."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EF = "estimator:deform+features:estimated"


@pytest.fixture(scope="module")
def report():
    spec = importlib.util.spec_from_file_location("estimation_report", ROOT / "scripts/estimation_report.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _write(folder: Path, rows: list[dict]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    cols = sorted({k for r in rows for k in r})
    with open(folder / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)


def _run(scene, ctrl, var, seed, roi, view, status="ok", **extra):
    return {"scene": scene, "controller": ctrl, "variant": var, "seed": seed, "status": status,
            "run_id": f"{scene}-{ctrl}-{var}-{seed}", "roi_view_error_px_mean": roi,
            "view_error_px_mean": view, **extra}


def test_the_whole_roi_ratio_is_paired_and_met_only_with_an_interval_below_one(report, tmp_path):
    rows = []
    for seed, base in enumerate((10.0, 20.0, 40.0, 30.0)):  # wide spread between scenarios
        rows.append(_run("combined", "stacked", "none", seed, base, base))
        rows.append(_run("combined", "thesis", EF, seed, base * (0.8 + 0.01 * seed), base * 1.0))
    rows.append(_run("combined", "thesis", EF, 9, 1.0, 1.0))  # no stacked partner: not paired
    _write(tmp_path / "a", rows)
    idx = report.index(report.load_rows([tmp_path / "a"]))
    got = {r["what"]: r for r in report.whole_roi_rows(idx)}
    roi = got["combined: ROI error, thesis on the deform estimate / stacked tracked"]
    assert roi["n"] == 4 and roi["mean"] == pytest.approx(0.815)
    assert roi["hi"] < 0.85 and roi["verdict"] == "met"
    view = got["combined: whole view, thesis on the deform estimate / stacked tracked"]
    assert view["mean"] == pytest.approx(1.0) and view["verdict"] == "met"
    # two seeds only: a mean but no interval, so the goal that needs one is not met
    _write(tmp_path / "b", [r for r in rows if r["seed"] in (0, 1)])
    idx2 = report.index(report.load_rows([tmp_path / "b"]))
    roi2 = {r["what"]: r for r in report.whole_roi_rows(idx2)}[roi["what"]]
    assert roi2["n"] == 2 and roi2["lo"] is None and roi2["verdict"] == "missed"
    assert "no interval below 3" in roi2["value"]
    assert {r["verdict"] for r in report.whole_roi_rows({})} == {"no data"}


def test_folders_merge_once_per_run_and_failed_runs_are_left_out(report, tmp_path):
    a = [_run("harsh", "thesis", "none", s, 5.0, 5.0) for s in range(3)]
    b = [*a[:1], _run("harsh", "thesis", "none", 3, 5.0, 5.0, status="failed")]
    _write(tmp_path / "a", a)
    _write(tmp_path / "b", b)
    rows = report.load_rows([tmp_path / "a", tmp_path / "b"])
    assert len(rows) == 4  # the run found in both folders once
    harsh = {r["what"]: r for r in report.harsh_rows(rows, report.index(rows))}
    assert harsh["harsh: status ok, thesis none"]["value"] == "3 of 4"
    assert sorted(report.index(rows)[("harsh", "thesis", "none")]) == [0, 1, 2]
    assert report.main([str(tmp_path / "missing")]) == 2


def test_the_noise_row_is_the_thesis_increase_minus_stacked_seed_by_seed(report, tmp_path):
    noisy = EF + "+noise:3"
    rows = []
    for seed, base in enumerate((5.0, 9.0, 7.0)):
        rows += [_run("combined", "stacked", "none", seed, base, base),
                 _run("combined", "stacked", "noise:3", seed, base + 0.2, base),
                 _run("combined", "thesis", EF, seed, base, base),
                 _run("combined", "thesis", noisy, seed, base + 1.0 + 0.1 * seed, base)]
    _write(tmp_path / "n", rows)
    got = {r["what"]: r for r in report.noise_rows(report.index(report.load_rows([tmp_path / "n"])))}
    row = got["combined: ROI error increase under 3 px noise, thesis + deform estimate minus "
              "stacked [px]"]
    assert row["n"] == 3 and row["mean"] == pytest.approx(0.9)  # (1.0, 1.1, 1.2) - 0.2
    assert row["lo"] > 0 and row["verdict"] == "missed"
    assert row["note"].startswith("thesis + estimate 1.10 [") and "stacked 0.20" in row["note"]


def test_the_merged_csv_holds_each_run_once_from_the_first_folder_without_run_dir(report, tmp_path):
    new = [_run("combined", "thesis", EF, s, 4.0, 5.0, run_dir=f"/x/{s}") for s in (1, 0)]
    old = [_run("combined", "thesis", EF, 0, 9.0, 9.0), _run("combined", "stacked", "none", 0, 6.0,
                                                              6.0, extra_col=1.5)]
    _write(tmp_path / "new", new)
    _write(tmp_path / "old", old)
    out = tmp_path / "merged.csv"
    assert report.main([str(tmp_path / "new"), str(tmp_path / "old"), "--csv", str(out)]) == 0
    with open(out, newline="") as f:
        got = list(csv.DictReader(f))
    assert [(r["controller"], r["seed"], r["roi_view_error_px_mean"]) for r in got] == [
        ("stacked", "0", "6.0"), ("thesis", "0", "4.0"), ("thesis", "1", "4.0")]
    assert "run_dir" not in got[0] and got[0]["extra_col"] == "1.5" and got[1]["extra_col"] == ""


def test_baselines_are_reported_not_judged_and_unrun_variants_are_left_out(report, tmp_path):
    """The rest and rigid estimates and the tracked features carry no goal; a variant no run of
    a scene has is left out unless it is a goal's (then 'no data'); harsh judges only the
    estimate with its prediction."""
    rest = "estimator:rest+features:estimated"
    rows = []
    for seed, base in enumerate((10.0, 12.0, 14.0)):
        rows += [_run("combined", "stacked", "none", seed, base, base),
                 _run("combined", "thesis", rest, seed, 0.5 * base, base),
                 _run("harsh", "stacked", "none", seed, base, base),
                 _run("harsh", "thesis", "none", seed, 0.5 * base, base)]
    _write(tmp_path / "r", rows)
    idx = report.index(report.load_rows([tmp_path / "r"]))
    got = {r["what"]: r for r in report.whole_roi_rows(idx)}
    rest_row = got["combined: ROI error, thesis on the rest estimate / stacked tracked"]
    assert rest_row["goal"] == "reported" and rest_row["verdict"] == "-"  # 0.5, yet no verdict
    assert got["combined: ROI error, thesis on the deform estimate / stacked tracked"][
        "verdict"] == "no data"  # a goal's row stays, saying so
    assert "combined: ROI error, thesis on the rigid estimate / stacked tracked" not in got
    harsh = {r["what"]: r for r in report.harsh_rows(report.load_rows([tmp_path / "r"]), idx)}
    tracked = harsh["harsh: ROI error, thesis on the tracked features (no estimate) / stacked tracked"]
    assert tracked["goal"] == "reported" and tracked["verdict"] == "-"
    assert harsh["harsh: ROI error, thesis on the deform estimate + prediction / stacked "
                 "tracked"]["verdict"] == "no data"
    assert "harsh: ROI error, thesis on the deform estimate / stacked tracked" not in harsh
    status = harsh["harsh: status ok, thesis none"]
    assert status["goal"] == "reported" and status["verdict"] == "-"


def test_harsh_status_is_judged_on_the_estimate_with_its_prediction_only(report, tmp_path):
    ff = EF + "+feedforward:prediction"
    rows = [_run("harsh", "thesis", ff, s, 1.0, 1.0, status="ok" if s < 9 else "degraded")
            for s in range(10)]
    rows += [_run("harsh", "thesis", ff.replace("deform", "rigid"), s, 1.0, 1.0) for s in range(10)]
    rows += [_run("harsh", "stacked", EF, s, 1.0, 1.0, status="degraded") for s in range(10)]
    rows += [_run("harsh", "thesis", "noise:3", s, 1.0, 1.0, status="degraded") for s in range(10)]
    _write(tmp_path / "h", rows)
    all_rows = report.load_rows([tmp_path / "h"])
    got = {r["what"]: r for r in report.harsh_rows(all_rows, report.index(all_rows))}
    assert got[f"harsh: status ok, thesis {ff}"]["value"] == "9 of 10"
    assert got[f"harsh: status ok, thesis {ff}"]["verdict"] == "met"  # 9 of 10: the bound
    for var, ctrl in ((ff.replace("deform", "rigid"), "thesis"), (EF, "stacked"),
                      ("noise:3", "thesis")):  # a baseline, no prediction, no estimate
        assert got[f"harsh: status ok, {ctrl} {var}"]["goal"] == "reported"
        assert got[f"harsh: status ok, {ctrl} {var}"]["verdict"] == "-"
    rows[0]["status"] = "degraded"  # 8 of 10
    _write(tmp_path / "h2", rows)
    all2 = report.load_rows([tmp_path / "h2"])
    assert {r["what"]: r for r in report.harsh_rows(all2, report.index(all2))}[
        f"harsh: status ok, thesis {ff}"]["verdict"] == "missed"


def _occlusion_run(tmp_path, scene, ctrl, var, seed, level, occluders):
    """A run row with its folder: metrics.json with the occluders of its config and the ROI
    error series ``level(t)`` over t = 0 .. 4 s."""
    import json

    run_dir = tmp_path / "runs" / f"{scene}-{ctrl}-{var}-{seed}"
    run_dir.mkdir(parents=True)
    t = [0.25 * k for k in range(17)]
    run_dir.joinpath("metrics.json").write_text(json.dumps(
        {"config": {"occluders": occluders}, "series": {"t_s": t,
                                                        "roi_view_error_px": [level(x) for x in t]}}))
    return _run(scene, ctrl, var, seed, 1.0, 1.0, run_dir=str(run_dir))


def test_occlusion_rows_window_each_occlusion_scene_by_its_own_schedule(report, tmp_path):
    sched = {"occlusion": [{"start_s": 1.0, "end_s": 2.0}],
             "occlusion_two": [{"start_s": 2.5, "end_s": 3.0}, {"start_s": 3.5, "end_s": 3.75}]}

    def inside(scene, x):
        return any(o["start_s"] <= x <= o["end_s"] for o in sched[scene])

    rows = []
    for seed in range(3):
        for scene, scale in (("occlusion", 1.1), ("occlusion_two", 1.5)):
            base = 4.0 if scene == "occlusion" else 8.0
            for var, extra in ((EF, seed), ("none", 0.0), ("estimator:rest+features:estimated", 0.0)):
                rows.append(_occlusion_run(
                    tmp_path, scene, "thesis", var, seed,
                    lambda x, s=scene, b=base * scale + extra: b if inside(s, x) else 100.0,
                    sched[scene]))
        # the same draw without instruments: 4 px in the one's window, 8 px in the other's
        for var in (EF, "none", "estimator:rest+features:estimated"):
            rows.append(_occlusion_run(
                tmp_path, "combined", "thesis", var, seed,
                lambda x: 4.0 if inside("occlusion", x) else (8.0 if inside("occlusion_two", x)
                                                             else 50.0), []))
    _write(tmp_path / "sweep", rows)
    idx = report.index(report.load_rows([tmp_path / "sweep"]))
    got = {r["what"]: r for r in report.occlusion_rows(idx)}
    one = got[f"occlusion: ROI error while occluded / same seeds without, thesis {EF}"]
    two = got[f"occlusion_two: ROI error while occluded / same seeds without, thesis {EF}"]
    # each scene's own schedule windows both sides: (4 x 1.1 + seed) / 4, (8 x 1.5 + seed) / 8
    assert one["n"] == 3 and one["mean"] == pytest.approx(1.1 + 1 / 4) and one["verdict"] == "missed"
    assert two["mean"] == pytest.approx(1.5 + 1 / 8) and two["verdict"] == "missed"
    tracked = got["occlusion_two: ROI error while occluded / same seeds without, thesis none"]
    assert tracked["mean"] == pytest.approx(1.5) and tracked["verdict"] == "-"  # reported only
    rest = got["occlusion: ROI error while occluded / same seeds without, thesis "
               "estimator:rest+features:estimated"]
    assert rest["n"] == 3 and rest["goal"] == "reported" and rest["verdict"] == "-"  # a baseline
    # without the run folders (a merged CSV alone) there is no series: no data, not a number
    for r in rows:
        r.pop("run_dir")
    _write(tmp_path / "csv_only", rows)
    idx2 = report.index(report.load_rows([tmp_path / "csv_only"]))
    assert {r["verdict"] for r in report.occlusion_rows(idx2)} == {"no data"}
