"""Ensembles end to end with the real reference DEM on the local Dask cluster: `granseg run --replicas N`,
`status`, `extend`, resuming after a replica is removed, a failing replica reported while the others finish, and
a replica whose worker process is killed mid-run retried to completion.

Short reference-window runs (2 rod periods, t-dagger 2: about 1 s each once numba has compiled)."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

SHORT = ["test-II", "--periods", "2", "--duration", "2"]


def granseg(args, cwd, timeout=600):
    cmd = [sys.executable, "-c", "import sys; from granseg.cli import main; sys.exit(main())", *args]
    return subprocess.run(cmd, cwd=str(cwd), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def record(path):
    return json.loads((Path(path) / "record.json").read_text())


def frames(path):
    return sorted((Path(path) / "frames").glob("frame_*.npz"))


@pytest.fixture(scope="module")
def ensemble(tmp_path_factory):
    """A finished 2-replica ensemble made through the CLI (copied by the tests that change it)."""
    work = tmp_path_factory.mktemp("ens")
    res = granseg(["run", *SHORT, "--replicas", "2", "--workers", "2", "--out", "e"], work)
    assert res.returncode == 0, res.stderr[-3000:]
    return work / "e", res


def _copy(ensemble, tmp_path):
    dst = tmp_path / "e"
    shutil.copytree(ensemble[0], dst, symlinks=True)
    return dst


def test_run_replicas_makes_an_ensemble_of_independent_runs(ensemble):
    path, res = ensemble
    assert "ensemble complete (2 replicas)" in res.stdout
    rec = json.loads((path / "ensemble.json").read_text())
    assert rec["n_replicas"] == 2 and rec["base_seed"] == 12345
    seeds = [r["seed"] for r in rec["replicas"]]
    assert len(set(seeds)) == 2
    for r in rec["replicas"]:
        rr = record(path / r["name"])
        assert rr["status"] == "complete" and rr["seed"] == r["seed"]
        assert rr["stats"]["n_frames"] == len(frames(path / r["name"])) >= 3
    # independent initial states: the replicas' first frames differ
    x0 = [np.load(frames(path / r["name"])[0])["x"] for r in rec["replicas"]]
    assert x0[0].shape == x0[1].shape and not np.allclose(x0[0], x0[1])


def test_status_lists_every_replica(ensemble):
    path, _ = ensemble
    res = granseg(["status", str(path)], path.parent)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert "ensemble complete (2 replicas)" in lines[0]
    assert any(ln.startswith("replica-000: complete, seed") and "t-dagger 2" in ln for ln in lines)
    assert any(ln.startswith("replica-001: complete, seed") for ln in lines)


def test_resume_reruns_only_the_removed_replica(ensemble, tmp_path):
    path = _copy(ensemble, tmp_path)
    kept = record(path / "replica-000")
    old_frames = [f.read_bytes() for f in frames(path / "replica-001")]
    shutil.rmtree(path / "replica-001")
    st = granseg(["status", str(path)], tmp_path)
    assert "incomplete" in st.stdout and "replica-001: missing" in st.stdout
    res = granseg(["run", *SHORT, "--replicas", "2", "--workers", "2", "--out", "e"], tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "ensemble complete (2 replicas)" in res.stdout
    # the finished replica is reused untouched; the removed one is made again, bit for bit (same derived seed)
    assert record(path / "replica-000")["started"] == kept["started"]
    assert [f.read_bytes() for f in frames(path / "replica-001")] == old_frames
    hist = json.loads((path / "ensemble.json").read_text())["history"]
    assert hist[-2]["event"] == "resume"
    statuses = {Path(o["path"]).name: o["status"] for o in hist[-1]["outcomes"]}
    assert statuses == {"replica-000": "reused", "replica-001": "complete"}


def test_a_failing_replica_is_reported_and_the_others_finish(ensemble, tmp_path):
    path = _copy(ensemble, tmp_path)
    # replica-001 now fails: its folder holds a user's file, which granseg never overwrites
    shutil.rmtree(path / "replica-001")
    shutil.rmtree(path / "replica-000")
    (path / "replica-001").mkdir()
    (path / "replica-001" / "notes.txt").write_text("mine\n")
    res = granseg(["run", *SHORT, "--replicas", "2", "--workers", "2", "--out", "e"], tmp_path)
    assert res.returncode == 1, res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    assert "replica-001 failed" in res.stderr and "notes.txt" in res.stderr
    assert "incomplete" in res.stdout and "1 complete (replica-000)" in res.stdout
    assert record(path / "replica-000")["status"] == "complete"
    st = granseg(["status", str(path)], tmp_path)
    assert any(ln.startswith("replica-001: missing") and "notes.txt" in ln for ln in st.stdout.splitlines())


def test_extend_an_ensemble_extends_every_replica(ensemble, tmp_path):
    path = _copy(ensemble, tmp_path)
    n0 = len(frames(path / "replica-000"))
    res = granseg(["extend", "e", "--duration", "3", "--workers", "2"], tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "every replica extended to t-dagger 3" in res.stdout
    for name in ("replica-000", "replica-001"):
        rr = record(path / name)
        assert rr["status"] == "complete" and len(rr["segments"]) == 2 and rr["segments"][-1]["t_dagger"] == 3
        assert len(frames(path / name)) > n0
    rec = json.loads((path / "ensemble.json").read_text())
    assert rec["t_dagger"] == 2 and rec["extended_to"] == 3 and rec["history"][-1]["event"] == "extend"
    st = granseg(["status", "e"], tmp_path)
    assert "first run to t-dagger 2.0, t-dagger reached 3" in st.stdout.splitlines()[0]


def test_a_lost_worker_is_retried_and_the_ensemble_completes(tmp_path):
    """Kill (SIGKILL) the worker process running replica-000 once it has written frames: Dask's nanny restarts
    the worker, the scheduler reschedules the task, and the rescheduled task continues the replica (recorded as
    died) from its last frame."""
    args = ["run", "test-II", "--periods", "2", "--duration", "40", "--replicas", "2", "--workers", "2",
            "--out", "e"]
    cmd = [sys.executable, "-c", "import sys; from granseg.cli import main; sys.exit(main())", *args]
    proc = subprocess.Popen(cmd, cwd=str(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)
    rep = tmp_path / "e" / "replica-000"
    killed = None
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None:
            try:
                rr = record(rep)
            except (OSError, ValueError):
                rr = {}
            if rr.get("status") == "running" and len(frames(rep)) >= 3:
                killed = int(rr["pid"])
                assert killed != proc.pid       # the run is in a worker process, not in the command's
                os.kill(killed, signal.SIGKILL)
                break
            time.sleep(0.05)
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert killed is not None, "replica-000 finished before it could be killed; lengthen its --duration"
    assert proc.returncode == 0, err[-3000:]
    assert "ensemble complete (2 replicas)" in out
    rr = record(rep)
    assert rr["status"] == "complete" and rr["pid"] != killed
    # continued from where the killed worker left it, not started again
    assert any(s.get("resumed_from") == "died" for s in rr["segments"]), rr["segments"]
    ts = np.array([float(np.load(f)["t"]) for f in frames(rep)])
    assert np.all(np.diff(ts) > 0)


def _doc_block(lang_start):
    """The body of the first fenced block of docs/ensembles.md whose text starts with `lang_start` (its
    language tag, or the newline of an untagged block and its first line)."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "ensembles.md").read_text()
    blocks = text.split("```")[1::2]
    return next(b.split("\n", 1)[1] for b in blocks if b.startswith(lang_start))


def test_the_documented_slurm_cluster_file_gives_the_documented_job_script(tmp_path):
    pytest.importorskip("dask_jobqueue")
    from granseg.execution import _jobqueue_cluster, cluster_spec
    path = tmp_path / "cluster.toml"
    path.write_text(_doc_block("toml"))
    kind, jobs, opts = cluster_spec(path)
    assert (kind, jobs, opts["cores"], opts["processes"]) == ("slurm", 8, 1, 1)
    cluster = _jobqueue_cluster(path, scale=False)      # no jobs submitted
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    documented = _doc_block("\n#!/usr/bin/env bash").strip().splitlines()
    got = [ln for ln in script.strip().splitlines() if ln.strip()]
    assert len(got) == len(documented)
    for g, d in zip(got, documented):
        if "dask_worker" in d:      # the interpreter and the scheduler's address are this process's
            assert g.split()[1:3] == d.split()[1:3] and g.split()[4:] == d.split()[4:], (g, d)
        else:
            assert g == d


def test_run_until_error_extends_the_replicas_and_says_when_it_stops(tmp_path):
    """`--until-error` through the CLI: an unreachable target extends the 4 replicas to --max-duration, then says
    it did not converge and why; every round is in the ensemble's history."""
    res = granseg(["run", "test-II", "--periods", "2", "--duration", "1", "--replicas", "4", "--workers", "2",
                   "--until-error", "phi=1e-6", "--max-duration", "1.5", "--out", "e"], tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "not converged" in res.stdout and "time limit" in res.stdout
    rec = json.loads((tmp_path / "e" / "ensemble.json").read_text())
    rounds = [h for h in rec["history"] if h.get("event") == "until-error"]
    assert rounds[0]["action"].startswith("extend to 1.5") and rounds[-1]["action"] == "time limit"
    for r in rec["replicas"]:
        assert record(tmp_path / "e" / r["name"])["segments"][-1]["t_dagger"] == pytest.approx(1.5)
