"""The CLI end to end against bad input and faults, the way a user meets them.

Every case runs `granseg` in a fresh process from an empty working directory and asserts:
- exit status 2 (130 for an interrupt);
- stderr is one line, `granseg: error: ...`, naming the field or file at fault (the words each case lists) and a fix;
- no traceback;
- nothing written and nothing deleted: snapshots (paths, content hashes, modes) of the working directory, which
  holds every `--out`, are identical before and after.

Cases are grouped by class (paths, settings, messages, ...); each group is a list of `Bad` rows.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pytest

REPO = Path(__file__).resolve().parents[1]
FIX_WORDS = ("fix", "use ", "give ", "choose", "remove", "set ", "lower", "raise", "pass ", "run ")


def granseg(args, cwd, env=None, timeout=600):
    """Run `granseg ARGS` in a new process in `cwd`; returns the CompletedProcess (text)."""
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in [e.get("PYTHONPATH")] if p])
    e.update(env or {})
    cmd = [sys.executable, "-c", "import sys; from wrapper.cli import main; sys.exit(main())", *args]
    return subprocess.run(cmd, cwd=str(cwd), env=e, capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def snapshot(root):
    """{relative path: (kind, sha256 or link target, mode)} of every entry below `root` (files, dirs, links)."""
    root = Path(root)
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            st = p.lstat()
            if p.is_symlink():
                out[rel] = ("link", os.readlink(p), st.st_mode)
            elif p.is_dir():
                out[rel] = ("dir", "", st.st_mode)
            else:
                out[rel] = ("file", hashlib.sha256(p.read_bytes()).hexdigest(), st.st_mode)
    return out


def assert_refused(res, words, status=2):
    """Exit `status`, one `granseg: error:` line naming each of `words` and a fix, no traceback."""
    err = res.stderr
    assert "Traceback" not in err and "Traceback" not in res.stdout, err[-3000:]
    assert res.returncode == status, f"exit {res.returncode}, stderr:\n{err[-3000:]}"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one message line, got {len(lines)}:\n{err[-3000:]}"
    msg = lines[0]
    assert msg.startswith("granseg: "), msg
    low = msg.lower()
    for w in words:
        assert w.lower() in low, f"message does not name {w!r}: {msg}"
    if status == 2:
        assert any(f in low for f in FIX_WORDS), f"message gives no fix: {msg}"


@dataclass
class Bad:
    """One bad input: `args` of granseg (run in an empty folder prepared by `setup(folder)`), the `words` its
    message must contain, optional environment."""
    id: str
    args: list
    words: tuple = ()
    setup: Callable | None = None
    env: dict = field(default_factory=dict)
    marks: tuple = ()


def _write(rel, text):
    def setup(d):
        p = Path(d) / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return setup


def _user_folder(rel):
    """A folder holding a file of the user's (not written by granseg)."""
    return _write(f"{rel}/notes.txt", "my own data\n")


# ---------------------------------------------------------------- case files and names
CASES = [
    Bad("unknown-case", ["case", "show", "no-such-case"], ("no-such-case", "test-II")),
    Bad("negative-radius", ["case", "show", "bad.toml"], ("radius",),
        _write("bad.toml", 'base = "test-II"\n[species.A]\nradius = -0.0016\n')),
    Bad("nu-above-rcp", ["case", "show", "bad.toml"], ("nu",),
        _write("bad.toml", 'base = "test-II"\n[species.A]\nnu_window = 0.70\n')),
    Bad("unknown-pair", ["case", "show", "bad.toml"], ("pairs",),
        _write("bad.toml", 'base = "test-II"\n[pairs.acrylic-wood]\ne = 0.9\n')),
    Bad("typo-field", ["case", "show", "bad.toml"], ("radiuss",),
        _write("bad.toml", 'base = "test-II"\n[species.A]\nradiuss = 0.0016\n')),
    Bad("toml-syntax", ["case", "show", "bad.toml"], ("bad.toml",), _write("bad.toml", "base = \n")),
]

# ---------------------------------------------------------------- paths and output folders
def _granseg_run(rel, user_file=None):
    """A finished granseg run directory (a short real reference run: 6 frames), optionally with a user's file
    dropped in."""
    def setup(d):
        from wrapper.cases import load_case
        from wrapper.runner import run
        rd = run(load_case("test-II"), "reference", t_dagger=0.05, out=Path(d) / rel, progress=False,
                 knobs={"output_dtdagger": 0.01, "vtk": False})
        if user_file:
            (rd.path / user_file).write_text("the user's own notes\n")
    return setup


def _file(rel):
    return _write(rel, "a user's file\n")


def _frames_setup(mutate):
    """A real granseg run directory "r" with 6 frames, then `mutate(run)` damages them."""
    def setup(d):
        from wrapper.rundir import RunDir
        _granseg_run("r")(d)
        mutate(RunDir.open(Path(d) / "r"))
    return setup


def _truncate_last(rd):
    p = rd.frame_paths()[-1]
    p.write_bytes(p.read_bytes()[:100])


def _foreign_frame(rd):
    import numpy as np
    np.savez(rd.frame_paths()[-1], t=rd.times[-1], positions=np.zeros((4, 3)))


def _reorder(rd):
    import shutil as sh
    sh.copy(rd.frame_paths()[0], rd.frames_dir / "frame_000006.npz")


RUN = ["run", "test-II", "--duration", "0.05"]
PATHS = [
    Bad("out-dot", RUN + ["--out", "."], ("working directory",)),
    Bad("out-parent", RUN + ["--out", ".."], ("working directory",)),
    Bad("out-home", RUN + ["--out", "~"], ("home",), env={"HOME": "/root"}),
    Bad("out-root", RUN + ["--out", "/"], ("root",)),
    Bad("out-is-file", RUN + ["--out", "f.txt"], ("f.txt", "existing file"), _file("f.txt")),
    Bad("out-under-file", RUN + ["--out", "f.txt/run"], ("f.txt", "under the existing file"), _file("f.txt")),
    Bad("out-user-folder", RUN + ["--out", "mine"], ("notes.txt", "did not write"), _user_folder("mine")),
    Bad("out-user-folder-overwrite", RUN + ["--out", "mine", "--overwrite"], ("notes.txt", "did not write"),
        _user_folder("mine")),
    Bad("out-existing-run", RUN + ["--out", "r"], ("--overwrite",), _granseg_run("r")),
    Bad("out-run-with-user-file-overwrite", RUN + ["--out", "r", "--overwrite"], ("mine.ipynb", "did not write"),
        _granseg_run("r", "mine.ipynb")),
    Bad("deck-out-user-folder", ["deck", "test-II", "--out", "mine"], ("notes.txt",), _user_folder("mine")),
    Bad("rerun-out-user-folder", ["rerun", "r", "--out", "mine"], ("notes.txt",),
        lambda d: (_granseg_run("r")(d), _user_folder("mine")(d))),
    Bad("mesh-out-user-folder", ["mesh", "test-II", "--scene", "window", "--out", "mine"], ("notes.txt",),
        _user_folder("mine")),
    Bad("mesh-out-under-file", ["mesh", "test-II", "--scene", "window", "--out", "f.txt/m"], ("under the existing",),
        _file("f.txt")),
    Bad("theory-out-is-folder", ["theory", "test-II", "--out", "mine"], ("is a folder",), _user_folder("mine")),
    Bad("theory-out-under-file", ["theory", "test-II", "--out", "f.txt/th.csv"], ("under the existing file",),
        _file("f.txt")),
    Bad("profiles-out-dir-user-folder", ["profiles", "r", "--slices", "4", "--out-dir", "mine"], ("notes.txt",),
        lambda d: (_granseg_run("r")(d), _user_folder("mine")(d))),
    Bad("case-name-escapes", RUN[:1] + ["c.toml", "--duration", "0.05"], ("name",),
        _write("c.toml", 'base = "test-II"\nname = "../../escaped"\n')),
    Bad("case-name-absolute", RUN[:1] + ["c.toml", "--duration", "0.05"], ("name",),
        _write("c.toml", 'base = "test-II"\nname = "/tmp/x"\n')),
    Bad("case-file-name-dot", ["case", "show", ".hidden.toml"], ("name",),
        _write(".hidden.toml", 'base = "test-II"\nname = ".hidden"\n')),
]

# ---------------------------------------------------------------- run directories given to commands
RUNDIRS = [
    Bad("extend-not-a-run", ["extend", "mine", "--duration", "1"], ("mine", "record.json"), _user_folder("mine")),
    Bad("extend-missing", ["extend", "nope", "--duration", "1"], ("nope", "not a directory")),
    Bad("extend-a-file", ["extend", "f.txt", "--duration", "1"], ("f.txt", "is a file"), _file("f.txt")),
    Bad("extend-nan", ["extend", "r", "--duration", "nan"], ("--duration", "finite"), _granseg_run("r")),
    Bad("extend-not-longer", ["extend", "r", "--duration", "0"], ("--duration", "t-dagger"), _granseg_run("r")),
    Bad("status-not-a-run", ["status", "mine"], ("record.json",), _user_folder("mine")),
    Bad("record-not-json", ["status", "r"], ("record.json", "not valid JSON"),
        lambda d: (_granseg_run("r")(d), (Path(d) / "r" / "record.json").write_text("{oops"))),
    Bad("record-foreign-format", ["status", "r"], ("record.json", "format"),
        lambda d: (_granseg_run("r")(d), (Path(d) / "r" / "record.json").write_text('{"format": "x"}'))),
    Bad("profiles-truncated-frame", ["profiles", "r", "--slices", "4"], ("frame_000005.npz", "not a complete"),
        _frames_setup(_truncate_last)),
    Bad("profiles-foreign-frame", ["profiles", "r", "--slices", "4"], ("frame_000005.npz", "not a complete"),
        _frames_setup(_foreign_frame)),
    Bad("profiles-reordered-frames", ["profiles", "r", "--slices", "4"], ("frame_000006.npz", "out of order"),
        _frames_setup(_reorder)),
    Bad("render-truncated-frame", ["render", "r", "--frame", "last", "--out", "x.png"], ("frame_000005.npz",),
        _frames_setup(_truncate_last)),
]

# ---------------------------------------------------------------- engine settings and run sizes
SETTINGS = [
]


# ---------------------------------------------------------------- messages that must be true
MESSAGES = [
]

ALL = CASES + PATHS + SETTINGS + RUNDIRS + MESSAGES


@pytest.mark.parametrize("bad", [pytest.param(b, id=b.id, marks=list(b.marks)) for b in ALL])
def test_bad_input_is_refused_cleanly(bad, tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    if bad.setup:
        bad.setup(work)
    before = snapshot(work)
    res = granseg(bad.args, work, env=bad.env)
    assert_refused(res, bad.words)
    assert snapshot(work) == before, "granseg wrote or deleted files in the working directory"


def test_enough_bad_inputs_are_covered():
    assert len(ALL) >= 60
