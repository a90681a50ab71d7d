"""The main job end to end on real engines (reference DEM + LIGGGHTS), with tiny durations, and its reuse; and the
demo degrading when steps fail for real (an engine command that exits non-zero, a run that stops at run time)."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from granseg.demo import demo
from granseg.errors import GransegError
from granseg.cli import main


def test_crosscheck_needs_two_engines_and_checks_before_running(tmp_path):
    from granseg.cases import load_case
    from granseg.crosscheck import crosscheck
    with pytest.raises(GransegError, match="at least two"):
        crosscheck(load_case("test-II"), ["reference"], 1.0, tmp_path / "x")
    assert main(["crosscheck", "test-II", "--engines", "reference,nosuch", "--out", str(tmp_path / "y")]) == 2
    assert not (tmp_path / "y").exists()


def _links(report):
    import re
    return re.findall(r'(?:src|href)="([^"]+)"', report.read_text())


@pytest.mark.liggghts
@pytest.mark.yade
def test_demo_degrades_when_one_engine_fails_then_reuses_what_finished(tmp_path, monkeypatch, capsys):
    """YADE's command exits non-zero (a real failure path: the documented command override): the demo still
    compares LIGGGHTS with the reference, shows the YADE failure with its run directory and message, exits 1.
    A second demo without YADE reuses every finished run (records not rewritten) and reports no failure."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GRANSEG_YADE_COMMAND", "false")
    status = main(["demo", "--engines", "reference,liggghts,yade", "--duration", "2", "--crosscheck-duration", "0.6",
                   "--out", "d"])
    err = capsys.readouterr().err
    assert status == 1
    summary = [ln for ln in err.splitlines() if ln.startswith("granseg: demo partly failed")]
    assert len(summary) == 1 and "cross-check: yade run" in summary[0] and "report.html" in summary[0]
    report = tmp_path / "d" / "report.html"
    html = report.read_text()
    assert html.count("FAILED: ") == 1 and "FAILED: cross-check: yade run" in html
    assert "exit code 1" in html                                      # the engine's own failure message
    assert 'href="crosscheck/yade"' in html or 'href="crosscheck/yade/log.txt"' in html
    assert "liggghts agrees with reference" in html or "liggghts vs reference" in html
    assert "yade failed (run), not compared" in html
    for token in ("Resolved case", "Kinetic theory overlay", "Speed of each engine", "render_liggghts.png"):
        assert token in html
    for u in _links(report):
        assert (report.parent / u).exists(), u
    summ = pd.read_csv(tmp_path / "d" / "crosscheck" / "crosscheck_summary.csv")
    assert set(summ.engine) == {"liggghts"}

    monkeypatch.delenv("GRANSEG_YADE_COMMAND")
    out = Path("d")   # relative, as a user gives it
    records = [out / "reference-window" / "record.json", out / "crosscheck" / "liggghts" / "record.json"]
    before = [os.stat(p).st_mtime_ns for p in records]
    res = demo("test-II", out, engines=["reference", "liggghts"], durations=(2.0, 0.6))
    assert [os.stat(p).st_mtime_ns for p in records] == before
    assert res.failures == [] and res.timings["reference run"] < 2.0
    html = res.report.read_text()
    assert "FAILED" not in html and "yade" not in html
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


@pytest.mark.liggghts
def test_demo_report_when_nothing_but_the_theory_succeeds(tmp_path, monkeypatch, capsys):
    """The reference DEM stops at run time (a speed limit below the initial speeds) and LIGGGHTS' command exits
    non-zero: fewer than two engines finish, so nothing is compared; the report still holds the case and the
    theory (at the paper's volume fractions, said so) and every failure; exit 1."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GRANSEG_LIGGGHTS_COMMAND", "false")
    status = main(["demo", "--engines", "reference,liggghts", "--duration", "2", "--crosscheck-duration", "0.6",
                   "--set", "reference.speed_limit_U=0.05", "--out", "d"])
    capsys.readouterr()
    assert status == 1
    report = tmp_path / "d" / "report.html"
    html = report.read_text()
    for what in ("reference DEM run", "cross-check: reference run", "cross-check: liggghts run"):
        assert f"FAILED: {what}" in html
    assert "speed_limit" in html and 'href="reference-window/log.txt"' in html
    assert "nothing compared: fewer than two engines finished" in html
    assert "the paper&#x27;s volume fractions" in html and (tmp_path / "d" / "theory.csv").is_file()
    assert "Resolved case" in html
    for u in _links(report):
        assert (report.parent / u).exists(), u
    assert not (tmp_path / "d" / "crosscheck" / "crosscheck_summary.csv").exists()


@pytest.mark.liggghts
def test_ctrl_c_still_interrupts_the_demo(tmp_path):
    """SIGINT during the cross-check's LIGGGHTS run stops the demo (exit 130, run marked interrupted, no report):
    degrading on failures must not swallow an interrupt."""
    env = dict(os.environ)
    cmd = [sys.executable, "-c", "import sys; from granseg.cli import main; sys.exit(main())", "demo", "--engines",
           "reference,liggghts", "--duration", "1", "--crosscheck-duration", "20", "--out", "d"]
    p = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    log = tmp_path / "d" / "crosscheck" / "liggghts" / "log.txt"
    t0 = time.time()
    while not (log.is_file() and log.stat().st_size) and p.poll() is None and time.time() - t0 < 120:
        time.sleep(0.2)
    assert p.poll() is None, p.stderr.read()[-3000:]
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err[-3000:]
    assert not (tmp_path / "d" / "report.html").exists()
    from granseg.rundir import RunDir
    assert RunDir.open(tmp_path / "d" / "crosscheck" / "liggghts").status == "interrupted"


@pytest.mark.yade
def test_crosscheck_cli_keeps_going_when_an_engine_fails(tmp_path, monkeypatch, capsys):
    """`granseg crosscheck` with YADE's command exiting non-zero: the reference run finishes, YADE's failure is
    printed and written to the verdict, nothing is compared (one engine left), exit 1, no stale tables."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GRANSEG_YADE_COMMAND", "false")
    status = main(["crosscheck", "test-II", "--engines", "reference,yade", "--duration", "1", "--out", "cc"])
    cap = capsys.readouterr()
    assert status == 1
    assert "yade failed (run)" in cap.out and "fewer than two engines finished (reference of reference, yade)" \
        in cap.out
    assert "crosscheck partly failed: yade" in cap.err
    verdict = (tmp_path / "cc" / "crosscheck_verdict.txt").read_text()
    assert "yade failed" in verdict and (tmp_path / "cc" / "crosscheck.png").is_file()
    assert not (tmp_path / "cc" / "crosscheck_summary.csv").exists()


@pytest.mark.liggghts
def test_demo_goes_on_when_the_reference_profiles_fail(tmp_path, monkeypatch, capsys):
    """A reference run too short for its profiles (t-dagger 0.4: one frame in the averaging window) fails the
    profiles step for real; the render of that run, the theory and the cross-check still run (LIGGGHTS' command
    exits non-zero, so the cross-check has one engine and compares nothing); each failure is in the report."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GRANSEG_LIGGGHTS_COMMAND", "false")
    status = main(["demo", "--engines", "reference,liggghts", "--duration", "0.4", "--crosscheck-duration", "0.6",
                   "--out", "d"])
    capsys.readouterr()
    assert status == 1
    report = tmp_path / "d" / "report.html"
    html = report.read_text()
    assert "FAILED: profiles of the reference run" in html and "at least 2 are needed" in html
    assert "FAILED: reference DEM run" not in html and "FAILED: cross-check: liggghts run" in html
    assert "render_reference.png" in html and "Theory summary" in html and "no overlay" in html
    for u in _links(report):
        assert (report.parent / u).exists(), u
