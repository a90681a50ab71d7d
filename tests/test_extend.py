"""Runs that survive kills: continuing them (`granseg extend`), truthful status, strictly increasing frame times,
and copied run directories that only ever write into themselves."""
import json
import shutil
import subprocess

import numpy as np
import pytest

from granseg.cases import load_case
from granseg.cli import main
from granseg.errors import GransegError, RunDirError
from granseg.rundir import RunDir
from granseg.runner import extend, run
from test_cli_hostile import snapshot


@pytest.fixture(scope="module")
def case():
    return load_case("test-II")


def _dead_pid():
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def _frames_equal(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("x", "v", "omega", "id")) and a.t == b.t


def test_reference_extension_is_bit_for_bit_the_uninterrupted_run(case, tmp_path):
    kn = {"output_dtdagger": 0.05, "vtk": False}
    whole = run(case, "reference", t_dagger=0.3, out=tmp_path / "whole", knobs=kn, progress=False)
    part = run(case, "reference", t_dagger=0.15, out=tmp_path / "part", knobs=kn, progress=False)
    extend(part, 0.3, progress=False)
    assert part.status == "complete" and part.n_frames == whole.n_frames
    assert np.array_equal(part.times, whole.times)
    assert all(_frames_equal(part.frame(i), whole.frame(i)) for i in range(whole.n_frames))
    segs = part.record["segments"]
    assert [s["status"] for s in segs] == ["complete", "complete"]
    assert [s["t_dagger"] for s in segs] == [0.15, 0.3] and segs[1]["exact_continuation"] is True
    assert segs[1]["t_dagger_from"] == pytest.approx(0.15)
    assert all(s["wall_s"] is not None and s["wall_s"] > 0 for s in segs)


def test_died_run_is_reported_and_continues(case, tmp_path):
    rd = run(case, "reference", t_dagger=0.1, out=tmp_path / "r", knobs={"output_dtdagger": 0.05, "vtk": False},
             progress=False)
    # as if the process had been killed mid-run: record still "running", its pid gone, kernel state lost
    rd.update(status="running", pid=_dead_pid())
    (rd.frames_dir / "kernel_state.npz").unlink()
    rd = RunDir.open(rd.path)
    assert rd.recorded_status == "running" and rd.status == "died" and "gone" in rd.died_reason()
    n = rd.n_frames
    extend(rd, 0.2, progress=False)
    assert rd.status == "complete" and rd.n_frames == n + 2 and np.all(np.diff(rd.times) > 0)
    seg = rd.record["segments"][-1]
    assert seg["resumed_from"] == "died" and seg["exact_continuation"] is False


def test_a_live_run_is_not_extended(case, tmp_path):
    rd = run(case, "reference", t_dagger=0.05, out=tmp_path / "r", knobs={"vtk": False}, progress=False)
    rd.update(status="running")          # pid is this (live) process
    with pytest.raises(GransegError, match="still running"):
        extend(RunDir.open(rd.path), 0.2, progress=False)


def test_extend_duration_is_in_t_dagger(case, tmp_path, capsys):
    rd = run(case, "reference", t_dagger=0.1, out=tmp_path / "r", knobs={"vtk": False}, progress=False)
    before = snapshot(rd.path)
    assert main(["extend", str(rd.path), "--duration", "0.05"]) == 2
    err = capsys.readouterr().err
    assert "--duration 0.05" in err and "t-dagger 0.1" in err and " s " not in err
    assert snapshot(rd.path) == before


def test_frame_times_must_increase(case, tmp_path):
    rd = RunDir.create(tmp_path / "r", case=case, engine="test", scene={})
    z = np.zeros((2, 3))
    rd.write_frame(0.0, z, z, z, [0, 1], [1e-3, 1e-3])
    rd.write_frame(0.1, z, z, z, [0, 1], [1e-3, 1e-3])
    with pytest.raises(RunDirError, match="not later"):
        rd.write_frame(0.1, z, z, z, [0, 1], [1e-3, 1e-3])
    # a reordered copy on disk (as an old extend could leave) is refused by the reader, naming the file
    shutil.copy(rd.frame_paths()[0], rd.frames_dir / "frame_000002.npz")
    with pytest.raises(RunDirError, match="frame_000002.npz.*out of order"):
        rd.times
    with pytest.raises(RunDirError, match="out of order"):
        list(rd.iter_frames())


def test_truncated_or_foreign_frame_is_named(case, tmp_path):
    rd = RunDir.create(tmp_path / "r", case=case, engine="test", scene={})
    z = np.zeros((2, 3))
    rd.write_frame(0.0, z, z, z, [0, 1], [1e-3, 1e-3])
    good = rd.frame_paths()[0].read_bytes()
    (rd.frames_dir / "frame_000001.npz").write_bytes(good[: len(good) // 2])
    with pytest.raises(RunDirError, match="frame_000001.npz is not a complete granseg frame"):
        rd.frame(1)
    np.savez(rd.frames_dir / "frame_000001.npz", t=1.0, positions=z)
    with pytest.raises(RunDirError, match="frame_000001.npz is not a complete granseg frame.*x"):
        rd.frame(1)


def test_record_holds_provenance(case, tmp_path, monkeypatch):
    toml = tmp_path / "my.toml"
    toml.write_text('base = "test-II"\nname = "mine"\n[experiment]\nU = 1.0\n')
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(toml), "--duration", "0.05", "--out", "runs/a"]) == 0
    rec = json.loads((tmp_path / "runs/a/record.json").read_text())
    assert rec["cwd"] == str(tmp_path) and rec["versions"]["granseg"]
    assert rec["case_source"]["given"] == str(toml)
    assert (tmp_path / "runs/a" / rec["case_source"]["copy"]).read_text() == toml.read_text()
    assert len(rec["segments"]) == 1 and rec["segments"][0]["status"] == "complete"
    assert rec["pid"] and rec["host"]


@pytest.mark.liggghts
def test_liggghts_copied_run_extends_itself_only_after_a_kill_during_conversion(case, tmp_path):
    kn = {"output_dtdagger": 0.02, "restart_every_frames": 1, "vtk": False}
    orig = run(case, "liggghts", "window", t_dagger=0.06, out=tmp_path / "orig", seed=10007, knobs=kn,
               progress=False)
    n = orig.n_frames
    copy = tmp_path / "copy"
    shutil.copytree(orig.path, copy)
    before = snapshot(orig.path)
    rd = RunDir.open(copy)
    # a kill during frame conversion: the last frames never made it, the record says running, the pid is gone
    for p in rd.frame_paths()[-2:]:
        p.unlink()
    rd.update(status="running", pid=_dead_pid())
    extend(RunDir.open(copy), 0.1, progress=False)
    rd = RunDir.open(copy)
    t = rd.times
    assert rd.status == "complete" and np.all(np.diff(t) > 0)
    assert rd.n_frames == n + 2 and t[-1] == pytest.approx(0.1 * case.time_scale, rel=1e-3)
    assert snapshot(orig.path) == before, "extending the copy wrote into the original"


@pytest.mark.parametrize("engine", ["reference", pytest.param("liggghts", marks=pytest.mark.liggghts)])
def test_rerun_rebuilds_a_run_bit_for_bit_from_its_record(case, tmp_path, monkeypatch, engine):
    monkeypatch.chdir(tmp_path)
    kn = ["--set", "output_dtdagger=0.02", "--set", "vtk=false"]
    assert main(["run", "test-II", "--engine", engine, "--duration", "0.04", "--seed", "10007", "--out", "a",
                 *kn]) == 0
    assert main(["extend", "a", "--duration", "0.06"]) == 0
    assert main(["rerun", "a", "--out", "b"]) == 0
    a, b = RunDir.open("a"), RunDir.open("b")
    assert b.status == "complete" and b.record["rerun_of"] == str(a.path)
    assert [s["t_dagger"] for s in b.record["segments"]] == [0.04, 0.06]
    assert a.n_frames == b.n_frames >= 3
    assert all(_frames_equal(a.frame(i), b.frame(i)) for i in range(a.n_frames))


def test_status_command_tells_a_died_run(case, tmp_path, capsys):
    rd = run(case, "reference", t_dagger=0.05, out=tmp_path / "r", knobs={"vtk": False}, progress=False)
    rd.update(status="running", pid=_dead_pid())
    assert main(["status", str(rd.path)]) == 0
    out = capsys.readouterr().out
    assert ": died (its process" in out and "granseg extend" in out and "segment 0" in out
