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
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pytest

FIX_WORDS = ("fix", "use ", "give ", "choose", "remove", "set ", "lower", "raise", "pass ", "run ")


def granseg(args, cwd, env=None, timeout=600):
    """Run `granseg ARGS` in a new process in `cwd`; returns the CompletedProcess (text)."""
    e = dict(os.environ)
    e.update(env or {})
    cmd = [sys.executable, "-c", "import sys; from granseg.cli import main; sys.exit(main())", *args]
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
    Bad("gravity-unknown-model", ["case", "show", "bad.toml"], ("gravity.model", "parabola"),
        _write("bad.toml", 'base = "test-II"\n[gravity]\nmodel = "moon"\n')),
    Bad("gravity-table-bad-row", ["case", "show", "bad.toml"], ("acc.csv", "line 2", "columns"),
        lambda d: (_write("bad.toml", 'base = "test-II"\n[gravity]\nmodel = "table"\nfile = "acc.csv"\n')(d),
                   _write("acc.csv", "0 0 0 0\n1 0 0\n")(d))),
    Bad("settle-replicas-zero", ["settle", "test-II", "--replicas", "0"], ("--replicas", ">= 1")),
    Bad("settle-not-a-parabola", ["settle", "c.toml"], ("[gravity]", "parabola"),
        _write("c.toml", 'base = "test-II"\n[gravity]\nmodel = "constant"\ng = [0, -0.1, 0]\n')),
    Bad("gravity-in-yade", ["run", "g.toml", "--engine", "yade", "--duration", "0.05"], ("[gravity]", "YADE"),
        _write("g.toml", 'base = "test-II"\n[gravity]\nmodel = "parabola"\n'), marks=(pytest.mark.yade,)),
    Bad("gravity-and-constant-setting", ["run", "g.toml", "--duration", "0.05", "--set", "gravity_y=0.1"],
        ("gravity_x/y/z", "[gravity]"), _write("g.toml", 'base = "test-II"\n[gravity]\nmodel = "parabola"\n')),
]

# ---------------------------------------------------------------- paths and output folders
def _granseg_run(rel, user_file=None):
    """A finished granseg run directory (a short real reference run: 6 frames), optionally with a user's file
    dropped in."""
    def setup(d):
        from granseg.cases import load_case
        from granseg.runner import run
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
        from granseg.rundir import RunDir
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
    Bad("demo-out-user-folder", ["demo", "--quick", "--out", "mine"], ("notes.txt", "did not write"),
        _user_folder("mine")),
    Bad("demo-out-dot", ["demo", "--quick", "--out", "."], ("working directory",)),
    Bad("crosscheck-out-user-folder", ["crosscheck", "test-II", "--engines", "reference,liggghts", "--duration",
                                       "0.5", "--out", "mine"], ("notes.txt", "did not write"), _user_folder("mine")),
    Bad("option-typo", RUN + ["--duraton", "5"], ("--duraton", "did you mean", "--duration")),
    Bad("option-not-a-number", RUN + ["--periods", "two"], ("--periods", "invalid int")),
    Bad("unknown-engine", RUN + ["--engine", "lammps"], ("--engine", "lammps", "reference")),
    Bad("unknown-command", ["runn", "test-II"], ("runn", "run")),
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
    Bad("theory-segregation-missing", ["theory", "test-II", "--segregation-from", "nope", "--out", "t.csv"],
        ("nope", "not a directory")),
    Bad("theory-segregation-not-a-run", ["theory", "test-II", "--segregation-from", "mine", "--out", "t.csv"],
        ("mine", "record.json"), _user_folder("mine")),
    Bad("theory-segregation-and-nu", ["theory", "test-II", "--segregation-from", "r", "--nu", "0.2", "0.05", "--out",
                                      "t.csv"], ("--nu", "--segregation-from"), _granseg_run("r")),
    Bad("extend-a-file", ["extend", "f.txt", "--duration", "1"], ("f.txt", "is a file"), _file("f.txt")),
    Bad("extend-nan", ["extend", "r", "--duration", "nan"], ("--duration", "finite"), _granseg_run("r")),
    Bad("extend-not-a-number", ["extend", "r", "--duration", "abc"], ("--duration",), _granseg_run("r")),
    Bad("deck-duration-inf", ["deck", "test-II", "--duration", "inf", "--out", "d"], ("--duration",)),
    Bad("deck-seed-negative", ["deck", "test-II", "--seed", "-3", "--out", "d"], ("--seed",)),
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
    Bad("profiles-ensemble-without-frames", ["profiles", "ens"], ("ens", "no replica holds frames"),
        _write("ens/ensemble.json", '{"format": "granseg-ensemble/1", "n_replicas": 2, "replicas": '
                                    '[{"name": "replica-000", "seed": 1}, {"name": "replica-001", "seed": 2}]}')),
    Bad("profiles-ensemble-foreign-format", ["profiles", "ens"], ("ensemble.json", "format"),
        _write("ens/ensemble.json", '{"format": "x"}')),
    # the settling analysis: a run too short for blocks and a late part, options checked before any run is read
    Bad("settling-too-short", ["settling", "r"], ("too short", "late-time part", "--block"), _granseg_run("r")),
    Bad("settling-several-without-out-dir", ["settling", "a", "b"], ("2 run directories", "--out-dir")),
    Bad("settling-tol-not-a-number", ["settling", "r", "--tol", "phi=abc"], ("--tol", "'abc'", "not a number")),
    Bad("settling-unknown-quantity", ["settling", "r", "--check", "phi,temperature"], ("--check", "temperature")),
]

# ---------------------------------------------------------------- engine settings and run sizes
_HUGE = _write("huge.toml", 'base = "test-II"\n[cell]\nZ = 100.0\n')   # a 4 m deep window: ~1.8 million spheres
_DENSE = _write("dense.toml", 'base = "test-II"\n[species.A]\nnu_window = 0.40\n[species.B]\nnu_window = 0.22\n')
_RUN = ["run", "test-II"]
_LIG = ["run", "test-II", "--engine", "liggghts"]
_YADE = ["run", "test-II", "--engine", "yade"]
SETTINGS = [
    # homogeneous shear box
    Bad("shear-nu-jammed", ["shear", "test-II", "--nu", "0.6", "--shear-rate", "100"], ("--nu", "0.5")),
    Bad("shear-lattice-too-small", ["shear", "test-II", "--nu", "0.45", "--shear-rate", "100", "--n", "300"],
        ("--n 500",)),
    # durations, seeds, periods (every command that takes them)
    Bad("duration-nan", _RUN + ["--duration", "nan"], ("--duration", "finite")),
    Bad("duration-inf", _RUN + ["--duration", "inf"], ("--duration", "finite")),
    Bad("duration-negative", _RUN + ["--duration", "-1"], ("--duration", "> 0")),
    Bad("duration-zero-liggghts", _LIG + ["--duration", "0"], ("--duration",)),
    Bad("seed-negative", _RUN + ["--seed", "-5"], ("--seed", ">= 0")),
    Bad("seed-not-a-number", _RUN + ["--seed", "abc"], ("--seed",)),
    Bad("duration-with-unit", _RUN + ["--duration", "30s"], ("--duration", "t-dagger")),
    Bad("periods-zero", _RUN + ["--periods", "0"], ("--periods",)),
    Bad("crosscheck-duration-nan", ["crosscheck", "test-II", "--duration", "nan"], ("--duration",)),
    Bad("crosscheck-duration-inf", ["crosscheck", "test-II", "--duration", "inf"], ("--duration",)),
    Bad("crosscheck-seed-negative", ["crosscheck", "test-II", "--seed", "-5"], ("--seed",)),
    Bad("crosscheck-from-past-end", ["crosscheck", "test-II", "--duration", "2", "--from", "5"], ("--from",)),
    Bad("crosscheck-replicas-zero", ["crosscheck", "test-II", "--replicas", "0"], ("--replicas", ">= 1")),
    Bad("crosscheck-replicas-word", ["crosscheck", "test-II", "--replicas", "many"], ("--replicas",)),
    Bad("crosscheck-scene-unknown", ["crosscheck", "test-II", "--scene", "box"], ("--scene", "track")),
    Bad("crosscheck-track-replicas", ["crosscheck", "test-II", "--scene", "track", "--replicas", "2"],
        ("--replicas", "track")),
    Bad("crosscheck-track-bin-width", ["crosscheck", "test-II", "--scene", "track", "--bin-width", "0"],
        ("--bin-width",)),
    Bad("crosscheck-track-from-past-end", ["crosscheck", "test-II", "--scene", "track", "--from", "3"],
        ("--from", "--duration")),
    Bad("crosscheck-track-yade", ["crosscheck", "test-II", "--scene", "track", "--engines", "reference,yade"],
        ("yade", "track")),
    Bad("bench-accuracy-replicas-zero", ["bench", "accuracy", "--out", "b", "--replicas", "0"], ("--replicas",)),
    # the temperature-gradient box: every option checked before anything runs
    Bad("gradient-nu-too-dense", ["gradient", "test-II", "--nu", "0.7"], ("--nu", "volume fraction")),
    Bad("gradient-e-above-1", ["gradient", "test-II", "--e", "1.2"], ("--e",)),
    Bad("gradient-box-too-small", ["gradient", "test-II", "--size", "2", "12"], ("--size", "diameters")),
    Bad("gradient-from-past-end", ["gradient", "test-II", "--duration", "5", "--from", "9"], ("--from", "--duration")),
    Bad("gradient-wall-gap-no-bulk", ["gradient", "test-II", "--wall-gap", "7"], ("--wall-gap", "bulk")),
    # booleans: only true/false, 1/0, yes/no, on/off
    Bad("side-walls-maybe", _RUN + ["--set", "side_walls=maybe"], ("side_walls", "true/false", "yes/no")),
    Bad("track-side-walls-false", ["run", "test-II", "--engine", "reference", "--scene", "track", "--set",
                                   "side_walls=false"], ("side_walls", "--scene track")),
    # the observed series (the camera's images of the track's observation region): the track's only; the track's
    # default engine is the reference DEM (its setting is checked)
    Bad("observed-series-on-the-window", _RUN + ["--set", "observed_interval=0.002"],
        ("observed_interval", "--scene track")),
    Bad("track-default-engine-reference", ["run", "test-II", "--scene", "track", "--set", "observed_margin=-1"],
        ("'reference'", "observed_margin")),
    Bad("liggghts-vtk-maybe", _LIG + ["--set", "vtk=maybe"], ("vtk", "true/false")),
    Bad("yade-rod-calibration-2", _YADE + ["--set", "rod_calibration=2"], ("rod_calibration", "true/false")),
    Bad("yade-rod-shape-unknown", _YADE + ["--set", "rod_shape=round"], ("rod_shape", "cylinder", "facets")),
    # numbers: finite, in range, whole where counted
    Bad("overlap-tolerance-zero", _RUN + ["--set", "overlap_tolerance=0"], ("overlap_tolerance", "> 0")),
    Bad("overlap-tolerance-half", _RUN + ["--set", "overlap_tolerance=0.5"], ("overlap_tolerance", "< 0.5")),
    Bad("output-interval-nan", _RUN + ["--set", "output_interval=nan"], ("output_interval", "finite")),
    Bad("liggghts-output-interval-nan", _LIG + ["--set", "output_interval=nan"], ("output_interval", "finite")),
    Bad("liggghts-output-dtdagger-negative", _LIG + ["--set", "output_dtdagger=-1"], ("output_dtdagger",)),
    Bad("string-for-number", _RUN + ["--set", "skin=big"], ("skin", "not a number")),
    Bad("integer-not-whole", _RUN + ["--set", "vtk_every_frames=1.5"], ("vtk_every_frames", "whole")),
    Bad("overlap-fail-factor-one", _RUN + ["--set", "overlap_fail_factor=1"], ("overlap_fail_factor", "> 1")),
    Bad("liggghts-overlap-fraction", _LIG + ["--set", "overlap_fraction=0.3"], ("overlap_fraction", "< 0.2")),
    Bad("liggghts-residual-accel-two", _LIG + ["--set", "residual_accel=0 1"], ("residual_accel", "three")),
    Bad("liggghts-window-chain-choice", _LIG + ["--set", "window_chain=rotating"], ("window_chain", "moving")),
    Bad("yade-panel-fraction", _YADE + ["--set", "panel_fraction=0.7"], ("panel_fraction", "< 0.5")),
    Bad("max-output-gb-zero", _RUN + ["--set", "max_output_gb=0"], ("max_output_gb",)),
    Bad("calibrate-setting-out-of-range", ["calibrate", "--engine", "reference", "--out", "cal", "--set",
                                           "reference:overlap_tolerance=0.5"], ("overlap_tolerance", "< 0.5")),
    Bad("calibrate-setting-of-engine-not-run", ["calibrate", "--engine", "reference", "--out", "cal", "--set",
                                                "yade:np=2"], ("yade", "--engine")),
    Bad("calibrate-direction", ["calibrate", "--engine", "reference", "--out", "cal", "--direction", "radial"],
        ("--direction", "curvature")),
    Bad("calibrate-position-out-of-range", ["calibrate", "--engine", "reference", "--out", "cal", "--position",
                                            "0,95"], ("--position", "90")),
    Bad("calibrate-regime-not-a-run", ["calibrate", "--engine", "reference", "--out", "cal", "--regime", "nowhere"],
        ("--regime", "nowhere", "impacts.npz")),
    # unknown names: did you mean
    Bad("typo-setting", _RUN + ["--set", "overlap_tolerence=0.01"], ("overlap_tolerence", "did you mean",
                                                                     "'overlap_tolerance'")),
    Bad("liggghts-typo-setting", _LIG + ["--set", "chian=spheres"], ("chian", "did you mean 'chain'")),
    Bad("crosscheck-setting-typo", ["crosscheck", "test-II", "--set", "liggghts.skinn=1"], ("skinn", "'skin'")),
    Bad("crosscheck-bool", ["crosscheck", "test-II", "--set", "reference.side_walls=maybe"], ("side_walls",)),
    Bad("crosscheck-engine-not-run", ["crosscheck", "test-II", "--set", "yade.np=1"], ("yade", "--engines")),
    # cores
    Bad("np-zero", _LIG + ["--np", "0"], ("--np", ">= 1")),
    Bad("np-oversubscribed", _LIG + ["--np", "64"], ("--np", "cores", "--oversubscribe")),
    Bad("yade-np-oversubscribed", _YADE + ["--set", "np=64"], ("np", "--oversubscribe")),
    Bad("np-for-reference", _RUN + ["--np", "2"], ("--np", "reference")),
    # sizes: output volume and sphere count, refused with the estimate and the setting to change
    Bad("output-volume-reference", _RUN + ["--set", "output_interval=1e-9"], ("GB", "output_interval",
                                                                                "max_output_gb")),
    Bad("output-volume-liggghts", _LIG + ["--set", "output_interval=1e-9"], ("GB", "output_interval",
                                                                               "max_output_gb")),
    Bad("output-volume-yade", _YADE + ["--set", "n_frames=1000000000"], ("GB", "n_frames", "max_output_gb")),
    Bad("huge-case-max-spheres", ["run", "huge.toml"], ("spheres", "max_spheres"), _HUGE),
    Bad("huge-case-max-spheres-liggghts", ["run", "huge.toml", "--engine", "liggghts"], ("max_spheres",), _HUGE),
    # the packing failure names a case field the user can change (no setting the CLI rejects)
    Bad("packing-fails-names-case-field", ["run", "dense.toml", "--periods", "1"], ("nu_window", "lower"), _DENSE),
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
    Bad("camera-source-observed-on-a-window-run", ["camera", "runs/r", "--source", "observed"],
        ("no observed series", "frames"), _reference_run("runs/r")),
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
    Bad("demo-track-duration-zero", ["demo", "--track-duration", "0", "--out", "d"], ("--track-duration",)),
    Bad("demo-track-duration-inf", ["demo", "--track-duration", "inf", "--out", "d"], ("--track-duration", "inf")),
    Bad("demo-one-engine", ["demo", "--engines", "reference", "--out", "d"], ("--engines", "two")),
    Bad("demo-unknown-engine", ["demo", "--engines", "reference,nosuch", "--out", "d"], ("nosuch",)),
    Bad("demo-setting-for-an-engine-not-run", ["demo", "--engines", "reference,liggghts", "--set", "yade.np=2",
                                               "--out", "d"], ("yade", "--engines")),
    Bad("demo-out-is-a-file", ["demo", "--out", "notes.txt"], ("notes.txt", "file"), _write("notes.txt", "mine\n")),
    Bad("demo-setting-without-engine", ["demo", "--set", "skin=1", "--out", "d"], ("skin", "engine")),
]

_SW = ["sweep", "test-II", "--out", "sw"]
SWEEPS = [
    # --vary input is refused before any run starts or anything is written
    Bad("sweep-without-vary", _SW, ("--vary",)),
    Bad("sweep-vary-without-values", _SW + ["--vary", "experiment.U"], ("--vary", "experiment.U", "KEY=V1")),
    Bad("sweep-vary-empty-value", _SW + ["--vary", "experiment.U=0.8,,1.0"], ("--vary", "empty")),
    Bad("sweep-vary-value-twice", _SW + ["--vary", "experiment.U=0.8,0.8"], ("experiment.U", "0.8", "twice")),
    Bad("sweep-vary-key-twice", _SW + ["--vary", "experiment.U=0.8", "--vary", "experiment.U=1"],
        ("experiment.U", "twice")),
    Bad("sweep-vary-whole-table", _SW + ["--vary", "species=1,2"], ("species", "field")),
    Bad("sweep-vary-bad-key-name", _SW + ["--vary", "experiment U=1"], ("--vary", "experiment U")),
    Bad("sweep-vary-unknown-case-field", _SW + ["--vary", "species.B.nuu=0.1"], ("species.B.nuu", "known")),
    Bad("sweep-vary-not-a-number", _SW + ["--vary", "experiment.U=0.8,fast"], ("experiment.U", "fast")),
    Bad("sweep-vary-negative-speed", _SW + ["--vary", "experiment.U=0.8,-1"], ("experiment.U", "-1")),
    Bad("sweep-vary-above-close-packing", _SW + ["--vary", "species.B.nu_window=0.05,0.5"],
        ("nu_window", "0.5", "packing")),
    Bad("sweep-vary-unknown-pair", _SW + ["--vary", "pairs.acrylic-foo.e=0.9"], ("acrylic-foo", "materials")),
    Bad("sweep-vary-unknown-setting", _SW + ["--vary", "skinn=1,2"], ("skinn", "skin")),
    Bad("sweep-vary-setting-out-of-range", _SW + ["--vary", "overlap_tolerance=0.01,0.7"],
        ("overlap_tolerance", "0.7", "range")),
    Bad("sweep-vary-and-set-one-key", _SW + ["--vary", "skin=1,1.2", "--set", "skin=1"], ("skin", "--set")),
    Bad("sweep-replicas-zero", _SW + ["--vary", "skin=1,1.2", "--replicas", "0"], ("--replicas",)),
    Bad("sweep-from-after-the-end", _SW + ["--vary", "skin=1,1.2", "--duration", "2", "--from", "5"],
        ("--from", "--duration")),
    Bad("sweep-out-holds-a-run", ["sweep", "test-II", "--vary", "skin=1,1.2", "--out", "runs/r"],
        ("runs/r", "not a sweep"), _reference_run("runs/r")),
]

# ---------------------------------------------------------------- ensembles (--replicas) and Dask execution
def _ensemble(rel, n=2, drop=None):
    """A finished ensemble of `n` real short reference runs (each task executed in this process, no cluster),
    optionally with one replica's folder removed."""
    def setup(d):
        from granseg.cases import load_case
        from granseg.ensemble import plan_ensemble
        from granseg.execution import execute
        _, tasks = plan_ensemble(load_case("test-II"), "reference", n, t_dagger=0.05, out=Path(d) / rel,
                                 knobs={"output_dtdagger": 0.01, "vtk": False}, command=["granseg"])
        for t in tasks:
            assert execute(t).ok
        if drop:
            import shutil
            shutil.rmtree(Path(d) / rel / drop)
    return setup


_ENS = ["run", "test-II", "--duration", "0.05", "--out", "e"]
_CLUSTER = 'type = "slurm"\njobs = 2\n[cluster.options]\ncores = 1\nmemory = "2GB"\n'
ENSEMBLES = [
    Bad("replicas-zero", [*_ENS, "--replicas", "0"], ("--replicas", ">= 1")),
    Bad("replicas-not-a-number", [*_ENS, "--replicas", "two"], ("--replicas", "two")),
    Bad("replicas-fraction", [*_ENS, "--replicas", "2.5"], ("--replicas", "2.5")),
    Bad("workers-zero", [*_ENS, "--replicas", "2", "--workers", "0"], ("--workers", ">= 1")),
    Bad("workers-without-replicas", [*_ENS, "--workers", "2"], ("--workers", "--replicas")),
    Bad("workers-with-scheduler", [*_ENS, "--replicas", "2", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
        ("--workers", "local cluster")),
    Bad("scheduler-and-cluster", [*_ENS, "--replicas", "2", "--scheduler", "tcp://127.0.0.1:1", "--cluster",
                                  "c.toml"], ("--scheduler", "--cluster"), _write("c.toml", "[cluster]\n" + _CLUSTER)),
    Bad("scheduler-unreachable", [*_ENS, "--replicas", "2", "--scheduler", "tcp://127.0.0.1:1"],
        ("--scheduler", "127.0.0.1:1", "connect")),
    Bad("scheduler-not-an-address", [*_ENS, "--replicas", "2", "--scheduler", "nonsense:::"],
        ("--scheduler", "nonsense")),
    Bad("cluster-file-missing", [*_ENS, "--replicas", "2", "--cluster", "nosuch.toml"], ("--cluster", "nosuch.toml")),
    Bad("cluster-not-toml", [*_ENS, "--replicas", "2", "--cluster", "c.toml"], ("c.toml", "TOML"),
        _write("c.toml", "[cluster\n")),
    Bad("cluster-keys-above-the-table", [*_ENS, "--replicas", "2", "--cluster", "c.toml"],
        ("c.toml", "type", "[cluster]"), _write("c.toml", _CLUSTER)),
    Bad("cluster-no-table", [*_ENS, "--replicas", "2", "--cluster", "c.toml"], ("c.toml", "[cluster]"),
        _write("c.toml", "# empty\n")),
    Bad("cluster-no-type", [*_ENS, "--replicas", "2", "--cluster", "c.toml"], ("c.toml", "type"),
        _write("c.toml", "[cluster]\njobs = 2\n")),
    Bad("cluster-unknown-type", [*_ENS, "--replicas", "2", "--cluster", "c.toml"], ("cluster.type", "kubernetes"),
        _write("c.toml", '[cluster]\ntype = "kubernetes"\n')),
    Bad("cluster-jobs-zero", [*_ENS, "--replicas", "2", "--cluster", "c.toml"], ("cluster.jobs",),
        _write("c.toml", '[cluster]\ntype = "slurm"\njobs = 0\n')),
    Bad("cluster-typo-key", [*_ENS, "--replicas", "2", "--cluster", "c.toml"], ("c.toml", "job"),
        _write("c.toml", '[cluster]\ntype = "slurm"\njob = 2\n')),
    Bad("cluster-without-its-batch-system", [*_ENS, "--replicas", "2", "--cluster", "c.toml"],
        ("c.toml", "sbatch", "login node"), _write("c.toml", "[cluster]\n" + _CLUSTER)),
    Bad("until-error-few-replicas", [*_ENS, "--replicas", "2", "--until-error", "phi=0.05"],
        ("--until-error", "4 replicas")),
    Bad("until-error-engine-cannot-extend", [*_ENS, "--engine", "yade", "--replicas", "4", "--until-error",
                                             "phi=0.05"], ("--until-error", "yade")),
    Bad("max-duration-without-until-error", [*_ENS, "--replicas", "4", "--max-duration", "10"],
        ("--max-duration", "--until-error")),
    Bad("ensemble-over-a-single-run", ["run", "test-II", "--duration", "0.05", "--replicas", "2", "--out", "r"],
        ("r", "single run", "--overwrite"), _granseg_run("r")),
    Bad("ensemble-over-another-ensemble", [*_ENS, "--replicas", "3", "--set", "output_dtdagger=0.01", "--set",
                                           "vtk=false"], ("another ensemble", "--overwrite"), _ensemble("e")),
    Bad("single-run-over-an-ensemble", ["run", "test-II", "--duration", "0.05", "--out", "e"],
        ("e", "holds an ensemble", "--replicas"), _ensemble("e")),
    Bad("ensemble-record-not-json", ["status", "e"], ("ensemble.json", "JSON"),
        _write("e/ensemble.json", "{oops")),
    Bad("ensemble-record-foreign-format", ["status", "e"], ("ensemble.json", "format"),
        _write("e/ensemble.json", '{"format": "x"}')),
    Bad("extend-ensemble-not-longer", ["extend", "e", "--duration", "0.05"], ("--duration", "reached"),
        _ensemble("e")),
    Bad("extend-ensemble-missing-replica", ["extend", "e", "--duration", "1"], ("replica-001", "never run"),
        _ensemble("e", drop="replica-001")),
    Bad("extend-ensemble-workers-zero", ["extend", "e", "--duration", "1", "--workers", "0"], ("--workers",),
        _ensemble("e")),
    Bad("extend-run-with-workers", ["extend", "r", "--duration", "1", "--workers", "2"], ("--workers", "one run"),
        _granseg_run("r")),
    Bad("rerun-an-ensemble", ["rerun", "e", "--out", "n"], ("ensemble", "replica-000"), _ensemble("e")),
]


# ---------------------------------------------------------------- the window seeded from a track run
def _track_run(rel, case="test-II"):
    """A track run directory with 3 frames (t-dagger 0, 0.5, 1) of a few spheres in the lower straight, written
    frame by frame (the reader does not care which engine made it)."""
    def setup(d):
        import numpy as np
        from granseg.cases import load_case
        from granseg.geometry import track_scene
        from granseg.rundir import RunDir
        c = load_case(case)
        sc = track_scene(c)
        rd = RunDir.create(Path(d) / rel, case=c, engine="synthetic", scene=sc, seed=1, command=["test"])
        x = np.array([[0.30 + 0.01 * k, -sc.Rc - 0.5 * sc.Y, 0.0] for k in range(3)])
        for k in range(3):
            rd.write_frame(0.5 * k * c.time_scale, x, np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3, np.int8),
                           np.full(3, c.species[0].radius), np.arange(1, 4))
        rd.finish("complete")
    return setup


FROM_TRACK = [
    Bad("from-track-not-a-track-run", ["run", "test-II", "--from-track", "r", "--duration", "0.01", "--out", "w"],
        ("--from-track", "not a track run"), _granseg_run("r")),
    Bad("from-track-missing", ["run", "test-II", "--from-track", "nope", "--duration", "0.01", "--out", "w"],
        ("--from-track", "nope")),
    Bad("from-track-at-outside", ["run", "test-II", "--from-track", "t", "--at", "5", "--duration", "0.01", "--out",
                                  "w"], ("--at", "outside", "1"), _track_run("t")),
    Bad("from-track-at-not-a-number", ["run", "test-II", "--from-track", "t", "--at", "late", "--out", "w"],
        ("--at", "late")),
    Bad("from-track-scene-track", ["run", "test-II", "--scene", "track", "--from-track", "t", "--out", "w"],
        ("--from-track", "--scene window")),
    Bad("from-track-replicas", ["run", "test-II", "--from-track", "t", "--replicas", "3", "--out", "w"],
        ("--from-track", "--replicas")),
    Bad("at-without-from-track", ["run", "test-II", "--at", "3", "--out", "w"], ("--at", "--from-track")),
    Bad("from-track-other-case", ["run", "test-I", "--from-track", "t", "--duration", "0.01", "--out", "w"],
        ("--from-track", "test-II"), _track_run("t")),
    Bad("observed-not-a-track-run", ["observed", "r"], ("r", "not a track run"), _granseg_run("r")),
]

ALL = CASES + PATHS + SETTINGS + RUNDIRS + MESSAGES + SWEEPS + ENSEMBLES + FROM_TRACK


#: rows run at once: each row is still its own granseg process in its own empty folder; most of a row's time is the
#: interpreter's start-up and imports, which two cores overlap
PARALLEL_ROWS = 2


def _attempt(bad, root):
    """(CompletedProcess, snapshot before, snapshot after) of one row run in a new folder below `root`."""
    work = root / "work"
    work.mkdir()
    if bad.setup:
        bad.setup(work)
    before = snapshot(work)
    res = granseg(bad.args, work, env=bad.env)
    return res, before, snapshot(work)


@pytest.fixture(scope="module")
def attempts(request, tmp_path_factory):
    """{row id: future of _attempt} for every row selected in this session, started PARALLEL_ROWS at a time."""
    rows = [it.callspec.params["bad"] for it in request.session.items
            if getattr(it, "originalname", "") == "test_bad_input_is_refused_cleanly" and it.module is request.module]
    pool = ThreadPoolExecutor(PARALLEL_ROWS)
    futures = {b.id: pool.submit(_attempt, b, tmp_path_factory.mktemp("row")) for b in rows}
    yield futures
    pool.shutdown(wait=True, cancel_futures=True)


@pytest.mark.parametrize("bad", [pytest.param(b, id=b.id, marks=list(b.marks)) for b in ALL])
def test_bad_input_is_refused_cleanly(bad, attempts):
    res, before, after = attempts[bad.id].result()
    assert_refused(res, bad.words)
    assert after == before, "granseg wrote or deleted files in the working directory"


def test_enough_bad_inputs_are_covered():
    assert len(ALL) >= 60
