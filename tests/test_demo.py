"""The main job end to end on real engines (reference DEM + LIGGGHTS), with tiny durations, and its reuse."""
import os

import pandas as pd
import pytest

from wrapper.demo import demo
from wrapper.errors import GransegError
from wrapper.cli import main


@pytest.mark.liggghts
def test_demo_end_to_end_and_reuse(tmp_path):
    out = tmp_path / "demo"
    res = demo("test-II", out, engines=["reference", "liggghts"], durations=(2.0, 2.0))
    html = res.report.read_text()
    for token in ("Resolved case", "Kinetic theory overlay", "Engines cross-check", "Speed of each engine",
                  "overlay_fig6.png", "crosscheck.png"):
        assert token in html
    summary = pd.read_csv(out / "crosscheck" / "crosscheck_summary.csv")
    assert set(summary.engine) == {"liggghts"} and set(summary.reference) == {"reference"}
    assert {"u_over_U", "nu", "phi"} <= set(summary.quantity)
    assert summary.rms_z.notna().any()
    rms = pd.read_csv(out / "overlay_rms.csv")
    assert set(rms.quantity) >= {"u_over_U", "sqrtT_over_U"}
    assert res.overlay.stat().st_size > 10_000
    # a second demo reuses every finished run: the records are not rewritten
    records = [out / "reference-window" / "record.json", out / "crosscheck" / "liggghts" / "record.json"]
    before = [os.stat(p).st_mtime_ns for p in records]
    res2 = demo("test-II", out, engines=["reference", "liggghts"], durations=(2.0, 2.0))
    assert [os.stat(p).st_mtime_ns for p in records] == before
    assert res2.timings["reference run"] < res.timings["reference run"]


def test_crosscheck_needs_two_engines_and_checks_before_running(tmp_path):
    from wrapper.cases import load_case
    from wrapper.crosscheck import crosscheck
    with pytest.raises(GransegError, match="at least two"):
        crosscheck(load_case("test-II"), ["reference"], 1.0, tmp_path / "x")
    assert main(["crosscheck", "test-II", "--engines", "reference,nosuch", "--out", str(tmp_path / "y")]) == 2
    assert not (tmp_path / "y").exists()
