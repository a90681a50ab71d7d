"""The one way granseg runs an external engine process (LIGGGHTS, YADE and their version probes), and the
signal handling that turns kills and interrupts into a recorded "interrupted" run.

What `run_process` guarantees:
- The engine's stdout and stderr go to a log file, never a pipe (a pipe whose reader died blocks or kills the
  writer); `on_line` follows that file (or another one the engine writes, e.g. the LIGGGHTS screen file).
- On Linux the child asks the kernel for SIGTERM when granseg dies (prctl PR_SET_PDEATHSIG), so SIGKILL of
  granseg, or any death without clean-up, never leaves an engine running. SIGTERM rather than SIGKILL: serial
  LIGGGHTS catches it and quits within ~0.1 s, and `mpirun` takes its ranks down with it (measured, Open MPI 4.1.4,
  `stdbuf -oL mpirun -np 2 liggghts`: with SIGTERM, SIGHUP or SIGKILL as death signal every rank was gone within
  3 s; without a death signal mpirun and both ranks kept running). The death signal survives exec (stdbuf,
  mpirun) and fires when the *thread* that started the child exits; run_process waits for the child in that
  thread, so that thread cannot exit first.
- The child stays in granseg's process group, so a terminal's Ctrl-C reaches the engine and granseg alike.
- On KeyboardInterrupt (or any other exception) while it waits, the child gets SIGTERM, then SIGKILL after a grace
  period (at once on a second Ctrl-C), and is waited for before the exception goes on.
"""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

#: seconds between SIGTERM and SIGKILL when granseg stops an engine
GRACE_S = 10.0
#: seconds between looks at the process and its log (progress lines are followed at this rate)
POLL_S = 0.25

_PR_SET_PDEATHSIG = 1
_prctl = None
if sys.platform.startswith("linux"):
    try:
        import ctypes
        _prctl = ctypes.CDLL(None, use_errno=True).prctl
        _prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong]
        _prctl.restype = ctypes.c_int
    except (OSError, AttributeError):   # no libc prctl (unusual libc): children then die with granseg only on Ctrl-C
        _prctl = None


def _death_signal_preexec(parent_pid):
    """preexec_fn for Popen: in the child, before exec, ask for SIGTERM when the parent dies. Resolved beforehand;
    the child calls one C function and os.getppid only."""
    if _prctl is None:
        return None

    def preexec():
        _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent_pid:   # the parent died before prctl took effect
            os._exit(1)
    return preexec


@dataclass
class Finished:
    """Outcome of run_process: returncode (negative = killed by that signal), elapsed_s [s] of wall time,
    timed_out (True when granseg stopped the process at `timeout`)."""
    returncode: int
    elapsed_s: float
    timed_out: bool = False


class _Follower:
    """Calls on_line(line) for each complete new line of a growing text file; flush() passes the rest."""

    def __init__(self, path, on_line):
        self.path, self.on_line, self.pos, self.buf = Path(path), on_line, 0, ""

    def poll(self):
        if self.on_line is None:
            return
        try:
            with open(self.path, "r", errors="replace") as fh:
                fh.seek(self.pos)
                chunk = fh.read()
                self.pos = fh.tell()
        except OSError:
            return
        self.buf += chunk
        *lines, self.buf = self.buf.split("\n")
        for ln in lines:
            self.on_line(ln)

    def flush(self):
        self.poll()
        if self.on_line is not None and self.buf:
            self.on_line(self.buf)
            self.buf = ""


def stop_process(proc, grace=GRACE_S):
    """SIGTERM `proc`, SIGKILL it after `grace` s (or on a further KeyboardInterrupt), and wait for it."""
    if proc.poll() is not None:
        return proc.returncode
    try:
        proc.terminate()
        try:
            return proc.wait(timeout=grace)
        except subprocess.TimeoutExpired:
            pass
    except KeyboardInterrupt:   # a second Ctrl-C: do not wait out the grace period
        pass
    proc.kill()
    while True:
        try:
            return proc.wait()
        except KeyboardInterrupt:   # SIGKILL cannot be refused: the wait is short, finish it
            continue


def run_process(argv, cwd, log_path, on_line=None, follow=None, timeout=None, env=None, append=False,
                grace=GRACE_S):
    """Run `argv` in the directory `cwd` with stdout and stderr written to `log_path`; return a Finished.

    on_line(line): called for each new line of `follow` (default: log_path) while the process runs, and for the
    remaining lines after it ends. timeout [s]: stop the process past it and return timed_out=True. env: the
    environment (default: granseg's). append: add to log_path instead of replacing it. stdin is /dev/null.
    Raises FileNotFoundError / PermissionError if argv[0] cannot be started; on KeyboardInterrupt or any other
    exception the process is stopped (stop_process) and waited for before the exception propagates.
    Any thread may call it (the death signal is tied to this thread, which waits for the child), but only in the
    main thread does Ctrl-C raise here; elsewhere the engine still gets the terminal's SIGINT itself.
    """
    cwd = Path(cwd).resolve()
    log_path = Path(log_path).resolve()
    follower = _Follower(follow or log_path, on_line)
    t0 = time.perf_counter()
    with open(log_path, "a" if append else "w") as out:
        proc = subprocess.Popen([str(a) for a in argv], cwd=str(cwd), stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=env, preexec_fn=_death_signal_preexec(os.getpid()))
        try:
            while True:
                try:
                    rc = proc.wait(timeout=POLL_S)
                except subprocess.TimeoutExpired:
                    rc = None
                if rc is not None:
                    break
                follower.poll()
                if timeout is not None and time.perf_counter() - t0 > timeout:
                    stop_process(proc, grace)
                    follower.flush()
                    return Finished(proc.returncode, time.perf_counter() - t0, timed_out=True)
        except BaseException:
            stop_process(proc, grace)
            raise
    follower.flush()
    return Finished(rc, time.perf_counter() - t0)


def probe_output(argv, timeout=60.0, env=None):
    """stdout + stderr of a short probe such as `liggghts -h` or `yade --version`, run in a temporary directory
    (engines write logs into their working directory; the user's must stay untouched). '' if it cannot run."""
    import tempfile
    with tempfile.TemporaryDirectory(prefix="granseg-probe-") as tmp:
        log = Path(tmp) / "probe.txt"
        try:
            fin = run_process(argv, tmp, log, timeout=timeout, env=env, grace=2.0)
        except OSError:
            return ""
        if fin.timed_out:
            return ""
        return log.read_text(errors="replace")


# ---------------------------------------------------------------- signals -> a clean interrupt
#: signals that stop a run as an interrupt (recorded "interrupted"), not as a crash
INTERRUPT_SIGNALS = tuple(s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None), getattr(signal, "SIGHUP", None))
                          if s is not None)


def _hangup_silences_terminal(signum):
    """After SIGHUP the terminal is usually gone: writing to it fails (EIO) and would turn the orderly interrupt
    into a crash. Point stdout/stderr that are terminals at /dev/null."""
    if signum != getattr(signal, "SIGHUP", None):
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
    except OSError:
        return
    for fd in (1, 2):
        try:
            if os.isatty(fd):
                os.dup2(null, fd)
        except OSError:
            pass
    os.close(null)


def interrupt_signal(exc):
    """'SIGTERM' or 'SIGHUP' for a KeyboardInterrupt raised by those signals' handlers ('' for Ctrl-C)."""
    sig = str(exc.args[0]) if exc.args else ""
    return sig if sig in ("SIGTERM", "SIGHUP") else ""


def _raise_interrupt(signum, frame):
    _hangup_silences_terminal(signum)
    raise KeyboardInterrupt(signal.Signals(signum).name)


@contextlib.contextmanager
def signals_interrupt():
    """While active (CLI entry only), SIGTERM and SIGHUP raise KeyboardInterrupt like Ctrl-C does, so a killed
    run records its state. Signals that are ignored (nohup, background jobs) stay ignored. Main thread only (a
    no-op elsewhere); the previous handlers come back on exit."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}
    for s in INTERRUPT_SIGNALS:
        if s == signal.SIGINT:
            continue   # Python's default already raises KeyboardInterrupt
        prev = signal.getsignal(s)
        if prev is signal.SIG_IGN:
            continue
        old[s] = signal.signal(s, _raise_interrupt)
    try:
        yield
    finally:
        for s, prev in old.items():
            signal.signal(s, prev)


class DeferredInterrupt:
    """Context manager for in-process kernels that must not be interrupted mid-call (numba): while active,
    SIGINT, SIGTERM and SIGHUP only set a flag; the kernel loop polls `requested` (or calls the object) between
    chunks and stops cleanly, and the caller then raises KeyboardInterrupt(signal_name). Ignored
    signals stay ignored; outside the main thread it does nothing (signals reach the main thread only)."""

    def __init__(self):
        self.signum = None
        self._old = {}

    @property
    def requested(self):
        return self.signum is not None

    def __call__(self):
        return self.requested

    def _handler(self, signum, frame):
        # never raise here: an exception raised inside a numba call comes out as a SystemError traceback. A kernel
        # chunk is short (the reference adapter: at most 0.1 t-dagger, ~0.5 s), so a flag is soon seen.
        if self.signum is None:
            self.signum = signum
        _hangup_silences_terminal(signum)

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in INTERRUPT_SIGNALS:
                if signal.getsignal(s) is signal.SIG_IGN:
                    continue
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, prev in self._old.items():
            signal.signal(s, prev)
        self._old = {}
        return False

    @property
    def signal_name(self):
        """'SIGINT', 'SIGTERM', ... of the first signal caught ('SIGINT' if none)."""
        return signal.Signals(self.signum or signal.SIGINT).name
