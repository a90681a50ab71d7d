"""The main job end to end on real engines (reference DEM on a short track, then the window and the cross-check with
LIGGGHTS), with tiny durations, and its reuse; and the demo degrading when steps fail for real (an engine command
that exits non-zero, a run that stops at run time, a run too short for its profiles).

The track of these tests is Test II's with a 0.1 m straight and a sparse bed (SMALL_TRACK: ~2,500 spheres instead
of 27,341), so that its run (with the camera's images) and its analyses take seconds; the window and the
cross-check are Test II's own."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from granseg.demo import DURATIONS, demo, resolve_durations
from granseg.errors import GransegError
from granseg.cli import main

#: a short, sparse track (its observation region and camera image moved onto the 0.1 m straight)
SMALL_TRACK = """base = "test-II"
description = "Test II on a 0.1 m straight with a sparse bed (the demo tests' track)"
[cell]
L = 0.1
x1 = 0.06
x2 = 0.088
image_width = 0.02
[species.A]
nu = 0.05
[species.B]
nu = 0.01
"""
#: CLI durations of the demo tests: track, window, cross-check
SHORT = ["--track-duration", "1", "--duration", "2", "--crosscheck-duration", "0.6"]


def small_case(folder):
    """Path of the SMALL_TRACK case file, written into `folder`."""
    p = Path(folder) / "small-track.toml"
    p.write_text(SMALL_TRACK)
    return p


def test_durations_resolve_and_a_bad_one_names_its_option():
    """Durations are one table per mode; a bad one is refused naming its option."""
    assert resolve_durations(True) == DURATIONS["quick"] and resolve_durations(False) == DURATIONS["full"]
    assert resolve_durations(True, {"window": 7})["window"] == 7.0
    with pytest.raises(GransegError, match="--track-duration"):
        resolve_durations(False, {"track": -1})
    with pytest.raises(GransegError, match="unknown"):
        resolve_durations(False, {"tracks": 1})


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
    """The paper's workflow from one track run, with YADE's command exiting non-zero (a real failure path: the
    documented command override): Figs 3-6, the observed fractions and the window seeded from the track are made;
    the cross-check still compares LIGGGHTS with the reference, shows the YADE failure with its run directory and
    message, exits 1. A second demo without YADE reuses every finished run (records not rewritten) and reports no
    failure."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GRANSEG_YADE_COMMAND", "false")
    case = small_case(tmp_path)
    status = main(["demo", "--case", str(case), "--engines", "reference,liggghts,yade", *SHORT, "--out", "d"])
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
    for token in ("Resolved case", "Fig 3: development", "Figs 4 and 5", "Fig 6 caption", "seeded from the track",
                  "Fig 6: the window against the kinetic theory", "Speed of each engine", "render_liggghts.png",
                  "fig3_development.png", "fig4_camera_fluctuations.png", "fig5_camera_phi.png", "fig6_overlay.png",
                  # the commands that made the figures, as a user runs them from the demo folder
                  "granseg development reference-track", "granseg camera reference-track",
                  "granseg observed reference-track", "--from-track reference-track",
                  "granseg compare reference-window --theory"):
        assert token in html, token
    for u in _links(report):
        assert (report.parent / u).exists(), u
    summ = pd.read_csv(tmp_path / "d" / "crosscheck" / "crosscheck_summary.csv")
    assert set(summ.engine) == {"liggghts"}

    from granseg.rundir import RunDir
    out = Path("d")   # relative, as a user gives it
    trk, win = (RunDir.open(out / n) for n in ("reference-track", "reference-window"))
    # the camera read the track run's own images of the observation region, every 1/F
    series = trk.observed_series()
    assert series is not None and series.n_images > 2
    assert np.allclose(np.diff(series.times), 1 / trk.case.F, rtol=1e-9)
    assert json.loads((out / "reference-track" / "camera.json").read_text())["source"] == "observed series"
    # the window is the track's sample: its record says where it came from
    assert win.record["from_track"]["track_run"] == str(trk.path)
    assert win.record["from_track"]["t_track_dagger"] == pytest.approx(trk.times[-1] / trk.case.time_scale)
    assert (out / "reference-track" / "development.csv").is_file() and (out / "reference-track" /
                                                                         "camera.csv").is_file()

    monkeypatch.delenv("GRANSEG_YADE_COMMAND")
    records = [out / n / "record.json" for n in ("reference-track", "reference-window",
                                                  "crosscheck/liggghts")]
    before = [os.stat(p).st_mtime_ns for p in records]
    res = demo(case, out, engines=["reference", "liggghts"],
               durations=dict(track=1.0, window=2.0, crosscheck=0.6))
    assert [os.stat(p).st_mtime_ns for p in records] == before
    assert res.failures == [] and res.timings["track run"] < 5.0 and res.timings["window run"] < 5.0
    html = res.report.read_text()
    assert "FAILED" not in html and "yade" not in html
    assert set(res.figures) >= {"fig3", "fig4", "fig5", "fig6"}
    assert res.observed is not None and np.all(res.observed.se > 0)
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
    non-zero: no track, so no figure of the track and no seeded window; fewer than two engines finish, so nothing is
    compared; the report still holds the case and the theory (at the paper's volume fractions, said so) and every
    failure; exit 1."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GRANSEG_LIGGGHTS_COMMAND", "false")
    status = main(["demo", "--case", str(small_case(tmp_path)), "--engines", "reference,liggghts", *SHORT,
                   "--set", "reference.speed_limit_U=0.05", "--out", "d"])
    capsys.readouterr()
    assert status == 1
    report = tmp_path / "d" / "report.html"
    html = report.read_text()
    for what in ("reference track run", "cross-check: reference run", "cross-check: liggghts run"):
        assert f"FAILED: {what}" in html
    assert "speed_limit" in html and 'href="reference-track/log.txt"' in html
    assert "no Fig 3" in html and "no Figs 4 and 5" in html and "no fractions" in html
    assert "nothing compared: fewer than two engines finished" in html
    assert "the paper&#x27;s volume fractions" in html and (tmp_path / "d" / "theory.csv").is_file()
    assert "Resolved case" in html
    for u in _links(report):
        assert (report.parent / u).exists(), u
    assert not (tmp_path / "d" / "crosscheck" / "crosscheck_summary.csv").exists()
    assert not (tmp_path / "d" / "reference-window").exists()


@pytest.mark.liggghts
def test_ctrl_c_still_interrupts_the_demo(tmp_path):
    """SIGINT during the cross-check's LIGGGHTS run stops the demo (exit 130, run marked interrupted, no report):
    degrading on failures must not swallow an interrupt."""
    env = dict(os.environ)
    case = small_case(tmp_path)
    cmd = [sys.executable, "-c", "import sys; from granseg.cli import main; sys.exit(main())", "demo", "--case",
           str(case), "--engines", "reference,liggghts", "--track-duration", "0.2",
           "--duration", "1", "--crosscheck-duration", "20", "--out", "d"]
    p = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    log = tmp_path / "d" / "crosscheck" / "liggghts" / "log.txt"
    t0 = time.time()
    while not (log.is_file() and log.stat().st_size) and p.poll() is None and time.time() - t0 < 180:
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
def test_demo_goes_on_when_the_window_profiles_fail(tmp_path, monkeypatch, capsys):
    """A window run too short for its profiles (t-dagger 0.4: one frame in the averaging window) fails the
    profiles step for real; the track's figures, the render of the window, the theory and the cross-check still run
    (LIGGGHTS' command exits non-zero, so the cross-check has one engine and compares nothing); each failure is in
    the report."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GRANSEG_LIGGGHTS_COMMAND", "false")
    status = main(["demo", "--case", str(small_case(tmp_path)), "--engines", "reference,liggghts",
                   "--track-duration", "1", "--duration", "0.4",
                   "--crosscheck-duration", "0.6", "--out", "d"])
    capsys.readouterr()
    assert status == 1
    report = tmp_path / "d" / "report.html"
    html = report.read_text()
    assert "FAILED: profiles of the window run" in html and "at least 2 are needed" in html
    assert "FAILED: reference track run" not in html and "FAILED: window run" not in html
    assert "FAILED: cross-check: liggghts run" in html
    assert "render_reference_window.png" in html and "Theory summary" in html and "no overlay" in html
    assert "fig3_development.png" in html and "fig5_camera_phi.png" in html
    for u in _links(report):
        assert (report.parent / u).exists(), u


@pytest.mark.slow
@pytest.mark.liggghts
def test_a_killed_demo_continues_its_track_run(tmp_path):
    """SIGKILL during the track run (no chance to record anything): the same demo again continues the track from
    its last frame (a second segment, resumed from "died") instead of starting it over, and finishes it."""
    case = small_case(tmp_path)
    args = ["demo", "--case", str(case), "--engines", "reference,liggghts", "--track-duration", "8",
             "--duration", "2", "--crosscheck-duration", "0.6", "--out", "d"]
    env = dict(os.environ, GRANSEG_LIGGGHTS_COMMAND="false")   # the cross-check fails fast: not what is tested
    cmd = [sys.executable, "-c", "import sys; from granseg.cli import main; sys.exit(main())", *args]
    p = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    frames = tmp_path / "d" / "reference-track" / "frames"
    t0 = time.time()
    while not (frames / "frame_000003.npz").is_file() and p.poll() is None and time.time() - t0 < 300:
        time.sleep(0.1)
    assert p.poll() is None, p.stderr.read()[-3000:]
    p.kill()
    p.communicate(timeout=60)
    from granseg.rundir import RunDir
    killed = RunDir.open(tmp_path / "d" / "reference-track")
    assert killed.status == "died" and 3 <= killed.n_frames < 17
    res = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 1, res.stderr[-3000:]      # the cross-check's LIGGGHTS failed, as set up
    trk = RunDir.open(tmp_path / "d" / "reference-track")
    assert trk.is_complete and trk.times[-1] / trk.case.time_scale == pytest.approx(8.0, abs=0.12)
    segs = trk.record["segments"]
    assert len(segs) == 2 and segs[-1].get("resumed_from") == "died", segs
