"""lapservo.replicate.run / main: files written, bad chapter names rejected."""

import json

import pytest

from lapservo.replicate import main, run


@pytest.mark.slow
def test_main_writes_results_and_figures(tmp_path):
    assert main(["ch3", "--out", str(tmp_path), "--quick"]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert "ch3" in res and res["timing_s"]["ch3"] > 0
    assert (tmp_path / "ch3" / "one_triangle" / "results.json").exists()
    pngs = list((tmp_path / "ch3").rglob("*.png"))
    assert len(pngs) >= 5


def test_unknown_chapter_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="unknown chapter 'ch9'"):
        run(["ch9"], tmp_path)
    with pytest.raises(SystemExit):
        main(["ch9", "--out", str(tmp_path)])
