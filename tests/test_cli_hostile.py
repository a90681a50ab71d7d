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
PATHS = [
]

# ---------------------------------------------------------------- engine settings and run sizes
SETTINGS = [
]

# ---------------------------------------------------------------- run directories given to analysis commands
RUNDIRS = [
]

# ---------------------------------------------------------------- messages that must be true
_RUN_CACHE = {}


def _reference_run(rel, *extra):
    """A real finished reference-DEM run (t-dagger 1, default frames) at `rel`: made once per session, copied."""
    def setup(d):
        key = tuple(extra)
        if key not in _RUN_CACHE:
            import tempfile
            src = Path(tempfile.mkdtemp(prefix="granseg-hostile-run-")) / "run"
            res = granseg(["run", "test-II", "--engine", "reference", "--duration", "1", *extra,
                           "--out", str(src)], src.parent)
            assert res.returncode == 0, res.stderr[-2000:]
            _RUN_CACHE[key] = src
        import shutil
        shutil.copytree(_RUN_CACHE[key], Path(d) / rel, symlinks=True)
    return setup


def _mkdir(rel):
    return lambda d: (Path(d) / rel).mkdir(parents=True)


_NO_BASE = 'name = "mine"\n[species.A]\nmaterial = "acrylic"\nradius = 0.0016\nnu = 0.1\nnu_window = 0.1\n'

MESSAGES = [
    # case files: say what the input is and what is actually missing
    Bad("case-is-a-directory", ["case", "show", "mycase"], ("mycase", "directory", "toml"), _mkdir("mycase")),
    Bad("case-toml-name-is-a-directory", ["theory", "x.toml", "--out", "t.csv"], ("x.toml", "directory"),
        _mkdir("x.toml")),
    Bad("case-without-base-lacks-species-B", ["case", "show", "mine.toml"], ("species.B", "base", "test-II"),
        _write("mine.toml", _NO_BASE)),
    Bad("case-without-base-lacks-tables", ["theory", "mine.toml", "--out", "t.csv"],
        ("experiment", "cell", "materials", "pairs", "base"), _write("mine.toml", "[species.A]\nradius = 0.0016\n")),
    Bad("case-empty-name", ["case", "show", ""], ("empty", "test-II")),
    Bad("case-binary-file", ["case", "show", "bin.toml"], ("bin.toml", "text"),
        lambda d: (Path(d) / "bin.toml").write_bytes(bytes(range(256)))),
    Bad("case-file-missing", ["mesh", "nosuch.toml", "--out", "m"], ("nosuch.toml", "does not exist")),
    Bad("crosscheck-case-is-a-directory", ["crosscheck", "mycase", "--engines", "reference,liggghts", "--out", "cc"],
        ("mycase", "directory"), _mkdir("mycase")),
    # analysis commands on folders that are not runs, or runs that cannot answer
    Bad("profiles-on-a-user-folder", ["profiles", "mydata"], ("mydata", "record.json", "granseg run"),
        _user_folder("mydata")),
    Bad("profiles-missing-dir", ["profiles", "nosuch"], ("nosuch", "not a directory")),
    Bad("render-missing-dir", ["render", "nosuch", "--frame", "last", "--out", "x.png"], ("nosuch", "directory")),
    Bad("compare-user-folder", ["compare", "mydata", "--theory", "--out", "fig.png"], ("mydata", "record.json"),
        _user_folder("mydata")),
    Bad("compare-run-and-missing", ["compare", "runs/r", "nosuch", "--out", "fig.png"], ("nosuch",),
        _reference_run("runs/r")),
    Bad("camera-without-frames-at-1/F", ["camera", "runs/r"], ("output_interval", "500 Hz"),
        _reference_run("runs/r")),
    Bad("development-on-a-window-run", ["development", "runs/r"], ("window", "track"), _reference_run("runs/r")),
    Bad("render-frame-out-of-range", ["render", "runs/r", "--frame", "999", "--out", "x.png"], ("999", "last"),
        _reference_run("runs/r")),
    Bad("render-frame-not-a-number", ["render", "runs/r", "--frame", "abc", "--out", "x.png"], ("abc", "last"),
        _reference_run("runs/r")),
    Bad("profiles-from-past-the-end", ["profiles", "runs/r", "--from", "100"], ("100", "--from"),
        _reference_run("runs/r")),
    # the demo refuses bad input before it writes anything
    Bad("demo-case-is-a-directory", ["demo", "--case", "mycase", "--out", "d"], ("mycase", "directory"),
        _mkdir("mycase")),
    Bad("demo-duration-nan", ["demo", "--duration", "nan", "--out", "d"], ("--duration", "nan")),
    Bad("demo-duration-not-a-number", ["demo", "--duration", "30s", "--out", "d"], ("--duration", "30s")),
    Bad("demo-crosscheck-duration-negative", ["demo", "--crosscheck-duration", "-1", "--out", "d"],
        ("--crosscheck-duration",)),
    Bad("demo-one-engine", ["demo", "--engines", "reference", "--out", "d"], ("--engines", "two")),
    Bad("demo-unknown-engine", ["demo", "--engines", "reference,nosuch", "--out", "d"], ("nosuch",)),
    Bad("demo-setting-for-an-engine-not-run", ["demo", "--engines", "reference,liggghts", "--set", "yade.np=2",
                                               "--out", "d"], ("yade", "--engines")),
    Bad("demo-out-is-a-file", ["demo", "--out", "notes.txt"], ("notes.txt", "file"), _write("notes.txt", "mine\n")),
    Bad("demo-setting-without-engine", ["demo", "--set", "skin=1", "--out", "d"], ("skin", "engine")),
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
