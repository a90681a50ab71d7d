"""Interrupts and kills of `granseg run`, with the real engines: Ctrl-C (SIGINT to the process group, as a terminal
sends it), SIGTERM to granseg, and SIGKILL of granseg (no chance to clean up: the kernel's death signal must take
the engine down). granseg runs in its own session from an empty working directory that must stay empty."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from granseg.rundir import RunDir

GRANSEG = [sys.executable, "-c", "import sys; from granseg.cli import main; sys.exit(main())"]

#: (engine, duration t-dagger, settings, text in log.txt that shows the engine is stepping)
ENGINES = {
    "reference": (20.0, ["output_dtdagger=0.25", "vtk=false"], None),
    "liggghts": (5.0, ["vtk=false"], "Step"),
    "yade": (5.0, ["rod_calibration=false", "vtk=false", "n_frames=50"], "GRANSEG-PROGRESS"),
}


class Started:
    def __init__(self, tmp_path, engine, extra=()):
        duration, sets, self.marker = ENGINES[engine]
        self.cwd = tmp_path / "cwd"
        self.cwd.mkdir()
        self.out = tmp_path / "run"
        self.stderr_path = tmp_path / "stderr.txt"
        cmd = GRANSEG + ["run", "test-II", "--engine", engine, "--duration", str(duration), "--out", str(self.out)]
        for s in sets:
            cmd += ["--set", s]
        env = dict(os.environ)
        with open(self.stderr_path, "w") as err, open(tmp_path / "stdout.txt", "w") as out:
            # own session: signalling the group below is what a terminal does on Ctrl-C
            self.proc = subprocess.Popen(cmd + list(extra), cwd=self.cwd, env=env, stdout=out, stderr=err,
                                         stdin=subprocess.DEVNULL, start_new_session=True)

    def wait_running(self, timeout=90, n_procs=None):
        """Until the engine steps: a second frame (reference) or the marker in log.txt and an engine process; with
        n_procs, until that many engine processes run (mpirun and its ranks)."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            assert self.proc.poll() is None, f"granseg ended early: {self.stderr_path.read_text()[-2000:]}"
            if n_procs is not None:
                if len(self.engine_pids()) >= n_procs:
                    time.sleep(1.0)
                    return
            elif self.marker is None:
                if (self.out / "frames" / "frame_000001.npz").exists():
                    return
            else:
                log = self.out / "log.txt"
                if log.exists() and self.marker in log.read_text(errors="replace") and self.engine_pids():
                    time.sleep(1.0)   # a few steps more, so the first snapshot is surely on disk
                    return
            time.sleep(0.1)
        raise AssertionError(f"the engine did not start within {timeout} s")

    def engine_pids(self):
        """Live processes (not zombies: their cmdline is empty) naming the run directory, granseg excluded."""
        key = str(self.out).encode()
        pids = []
        for d in Path("/proc").iterdir():
            if not d.name.isdigit() or int(d.name) == self.proc.pid:
                continue
            try:
                if key in (d / "cmdline").read_bytes():
                    pids.append(int(d.name))
            except OSError:
                pass
        return pids

    def finish(self, timeout=60):
        rc = self.proc.wait(timeout=timeout)
        return rc, self.stderr_path.read_text(errors="replace")

    def no_engine_left(self, within=5.0):
        t0 = time.monotonic()
        while self.engine_pids() and time.monotonic() - t0 < within:
            time.sleep(0.1)
        left = self.engine_pids()
        for p in left:   # do not leave them running for the next test
            os.kill(p, signal.SIGKILL)
        return not left


def check_interrupted(st, rc, err, signame=None):
    assert rc == 130, err[-2000:]
    assert "Traceback" not in err and "SystemError" not in err, err[-3000:]
    # tqdm redraws with \r; our own output is the lines starting with "granseg:"
    msgs = [ln for ln in err.replace("\r", "\n").splitlines() if ln.startswith("granseg:")]
    assert len(msgs) == 1, msgs
    assert "interrupted" in msgs[0] and str(st.out) in msgs[0], msgs[0]
    if signame:
        assert signame in msgs[0]
    record = json.loads((st.out / "record.json").read_text())
    assert record["status"] == "interrupted", record["status"]
    rd = RunDir.open(st.out)
    assert rd.n_frames >= 1
    for i in range(rd.n_frames):
        fr = rd.frame(i)
        assert fr.x.shape[1] == 3 and len(fr.x) > 0
    assert f"{rd.n_frames} frame{'' if rd.n_frames == 1 else 's'} kept" in msgs[0], msgs[0]
    assert not any(st.cwd.iterdir()), f"granseg left files in the working directory: {list(st.cwd.iterdir())}"
    return msgs[0]


def interrupt_group(tmp_path, engine):
    st = Started(tmp_path, engine)
    try:
        st.wait_running()
        os.killpg(st.proc.pid, signal.SIGINT)
        rc, err = st.finish()
    finally:
        if st.proc.poll() is None:
            os.killpg(st.proc.pid, signal.SIGKILL)
    assert st.no_engine_left(), "an engine process outlived granseg"
    return st, check_interrupted(st, rc, err)


def test_ctrl_c_reference_records_interrupted(tmp_path):
    st, msg = interrupt_group(tmp_path, "reference")
    # the kernel stopped between chunks, with every frame before the interrupt on disk (frames every 0.25 t-dagger)
    rd = RunDir.open(st.out)
    assert rd.n_frames >= 2 and rd.n_frames < 81
    assert "recorded as interrupted" in msg


@pytest.mark.liggghts
def test_ctrl_c_liggghts_records_interrupted(tmp_path):
    st, msg = interrupt_group(tmp_path, "liggghts")
    # the extend advice is given only where a complete restart file exists; an early interrupt has none yet
    assert "granseg extend" not in msg or list((st.out / "restart").glob("window_*.restart"))


@pytest.mark.yade
def test_ctrl_c_yade_records_interrupted(tmp_path):
    st, msg = interrupt_group(tmp_path, "yade")
    assert "granseg extend" not in msg    # YADE runs cannot be continued


@pytest.mark.parametrize("engine", [pytest.param("liggghts", marks=pytest.mark.liggghts),
                                    pytest.param("yade", marks=pytest.mark.yade)])
def test_sigterm_to_granseg_records_interrupted(tmp_path, engine):
    st = Started(tmp_path, engine)
    try:
        st.wait_running()
        os.kill(st.proc.pid, signal.SIGTERM)   # granseg alone: it has to stop the engine itself
        rc, err = st.finish()
    finally:
        if st.proc.poll() is None:
            os.killpg(st.proc.pid, signal.SIGKILL)
    assert st.no_engine_left(within=1.0), "granseg returned before its engine had ended"
    check_interrupted(st, rc, err, signame="SIGTERM")


@pytest.mark.parametrize("engine,np_", [pytest.param("liggghts", 1, marks=pytest.mark.liggghts),
                                        pytest.param("liggghts", 2, marks=pytest.mark.liggghts),
                                        pytest.param("yade", 1, marks=pytest.mark.yade)])
def test_sigkill_of_granseg_takes_the_engine_down(tmp_path, engine, np_):
    st = Started(tmp_path, engine, extra=["--np", str(np_)] if np_ > 1 else [])
    try:
        # MPI: mpirun and both ranks (on a busy machine the ranks can take long over the mesh set-up)
        st.wait_running(n_procs=3 if np_ > 1 else None)
        pids = st.engine_pids()
        assert len(pids) >= (3 if np_ > 1 else 1)
        os.kill(st.proc.pid, signal.SIGKILL)   # no clean-up possible: only the kernel's death signal acts
        st.proc.wait(timeout=10)
        assert st.no_engine_left(within=5.0), f"engine processes {pids} outlived a SIGKILLed granseg"
    finally:
        if st.proc.poll() is None:
            os.killpg(st.proc.pid, signal.SIGKILL)
    assert not any(st.cwd.iterdir())


def test_sigterm_and_sighup_to_granseg_record_interrupted_reference(tmp_path):
    for sig in (signal.SIGTERM, signal.SIGHUP):
        sub = tmp_path / sig.name
        sub.mkdir()
        st = Started(sub, "reference")
        try:
            st.wait_running()
            os.kill(st.proc.pid, sig)
            rc, err = st.finish()
        finally:
            if st.proc.poll() is None:
                os.killpg(st.proc.pid, signal.SIGKILL)
        check_interrupted(st, rc, err, signame=sig.name)   # stderr is a file, not a terminal: the line is kept


# ---------------------------------------------------------------- the pieces, without a granseg run
def _children(pid):
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(d.name))
    return out


def test_death_signal_takes_the_child_down_with_its_parent(tmp_path):
    code = ("import sys; from granseg.engines.process import run_process; "
            f"run_process(['sleep', '60'], {str(tmp_path)!r}, {str(tmp_path / 'log.txt')!r})")
    parent = subprocess.Popen([sys.executable, "-c", code])
    try:
        t0 = time.monotonic()
        while not _children(parent.pid) and time.monotonic() - t0 < 20:
            time.sleep(0.05)
        kids = _children(parent.pid)
        assert kids, "run_process did not start its child"
        parent.kill()
        parent.wait()
        t0 = time.monotonic()
        alive = kids
        while alive and time.monotonic() - t0 < 3:
            alive = [k for k in kids if Path(f"/proc/{k}/cmdline").exists()
                     and Path(f"/proc/{k}/cmdline").read_bytes()]
            time.sleep(0.05)
        for k in alive:
            os.kill(k, signal.SIGKILL)
        assert not alive, "the child outlived its SIGKILLed parent"
    finally:
        if parent.poll() is None:
            parent.kill()


def test_timeout_stops_and_reports(tmp_path):
    from granseg.engines.process import run_process
    fin = run_process(["sh", "-c", "echo started; exec sleep 30"], tmp_path, tmp_path / "log.txt", timeout=0.5,
                      grace=2.0)
    assert fin.timed_out and fin.elapsed_s < 5 and fin.returncode == -signal.SIGTERM
    assert (tmp_path / "log.txt").read_text() == "started\n"


def test_lines_are_followed_to_the_end(tmp_path):
    from granseg.engines.process import run_process
    seen = []
    fin = run_process(["sh", "-c", "for i in 1 2 3; do echo line $i; sleep 0.3; done; printf tail"], tmp_path,
                      tmp_path / "log.txt", on_line=seen.append)
    assert fin.returncode == 0 and not fin.timed_out
    assert seen == ["line 1", "line 2", "line 3", "tail"]


@pytest.mark.liggghts
def test_liggghts_version_leaves_the_working_directory_alone(tmp_path, monkeypatch):
    from granseg.engines import liggghts_io as liggghts
    monkeypatch.chdir(tmp_path)
    liggghts._probe.cache_clear()
    assert "LIGGGHTS" in liggghts.liggghts_version()
    assert not any(tmp_path.iterdir())   # `liggghts -h` alone writes log.liggghts here


@pytest.mark.yade
def test_yade_version_leaves_the_working_directory_alone(tmp_path, monkeypatch):
    from granseg.engines import yade
    monkeypatch.chdir(tmp_path)
    yade._probe.cache_clear()
    assert yade.YadeEngine().version()
    assert not any(tmp_path.iterdir())


def test_stop_hook_ends_the_kernel_between_chunks_without_changing_the_trajectory():
    from reference_dem import Box, simulate
    from test_reference_dem import lattice_state, sphere_mass
    x, v, w, r, sp = lattice_state(5, 0.025, [1.6e-3, 1.98e-3], seed=4)
    m = sphere_mass(r)
    pair = np.empty((2, 2, 3))
    pair[:] = (0.9, 0.1, 0.3)
    times = np.linspace(0, 0.05, 11)

    def frames_of(stop):
        got = []
        res = simulate(x, v, w, r, m, sp, Box(0.025, 0.025, 0.025), pair, t_end=0.05, output_times=times,
                       max_chunk=0.002, stop=stop,
                       callback=lambda t, x_, v_, w_, st: got.append((t, x_.copy(), v_.copy(), w_.copy())))
        return res, got

    full_res, full = frames_of(None)
    assert full_res.ok and len(full) == 11
    polls = []
    res, part = frames_of(lambda: polls.append(1) or len(polls) > 12)   # stop at the 13th poll (0.002 s chunks)
    assert res.status == "interrupted" and "interrupted" in res.message
    assert 0 < res.t < 0.05 and 1 <= len(part) < 11
    for (ta, xa, va, wa), (tb, xb, vb, wb) in zip(part, full):
        assert ta == tb
        np.testing.assert_array_equal(xa, xb)
        np.testing.assert_array_equal(va, vb)
        np.testing.assert_array_equal(wa, wb)
