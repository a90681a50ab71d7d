"""The front door: the README's "Using it" commands, verbatim, from a fresh working directory, with the README's own
relative paths (`--out runs/ref`, ...), and the quick demo with a relative `--out`.

Every other test uses absolute temporary paths; a relative path handed to an engine running in another working
directory broke YADE and the demo once while the suite passed. These tests run `granseg` as a user does: a new
process whose working directory is an empty temporary folder.

The commands are read from README.md, so the test follows the README as it changes:
- each line `granseg ...` of the first code block under "## Using it"; a trailing `# comment` is dropped, and so
  is an optional part in brackets (`[--np 2]`);
- the ONLY change made to a line is its duration: `--duration` is replaced (or appended, if the line has none)
  by a short value (SHORT_DURATION), so that the suite stays fast. Paths and every other argument stay as written;
- the lines that cannot run in the suite are listed in NOT_RUN with their reason, and marked in the README with
  "not run in the test suite"; test_every_readme_line_is_run_or_listed fails on a README line that is neither run
  nor listed, so a new line cannot be skipped silently.
"""
from __future__ import annotations

import html.parser
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
MARK = "not run in the test suite"

#: README lines (as parsed: comment and [optional] parts dropped) that the suite cannot run, and why
NOT_RUN = {
    "granseg run test-II --engine liggghts --scene track --duration 5 --out runs/track":
        "full track, 27,341 grains and 19,584 chain rods on 2 LIGGGHTS ranks: 0.1 t-dagger alone took 95 s on "
        "the 2-core machine (5 t-dagger: far beyond the suite's budget)",
    "granseg development runs/track":
        "needs runs/track, the full-track run above (not run); flow development is tested on a short track run in "
        "tests/test_analysis_development.py",
}

#: t-dagger replacing the README's --duration, per engine: the shortest runs whose later lines still work
#: (LIGGGHTS writes a frame every 0.5 t-dagger and at the end, and the profiles need 2 frames in the second half)
SHORT_DURATION = {"reference": 2.0, "liggghts": 0.6, "yade": 0.3}
#: the cross-check runs every engine for one duration: LIGGGHTS' minimum
SHORT_CROSSCHECK = 0.6
#: `extend` gives a new total: twice the shortened reference run it continues (the README extends runs/ref)
SHORT_EXTEND = 2 * SHORT_DURATION["reference"]
#: the gradient box (reference DEM, a few hundred spheres): enough frames for its block errors
SHORT_GRADIENT = 20.0
#: the quick demo (`make demo-quick`), shortened the same way; the cross-check on reference and LIGGGHTS (YADE's
#: cross-check from a relative path runs in the README's crosscheck line above). The track is Test II's whole bed
#: (27,341 spheres): 0.6 t-dagger gives the 2 late frames Fig 3 needs
DEMO_ARGS = ["demo", "--quick", "--engines", "reference,liggghts", "--track-duration", "0.6", "--duration", "2",
             "--crosscheck-duration", "0.6", "--out", "granseg-demo-quick"]


def readme_lines():
    """[(command as parsed, marked 'not run' in the README)] of the "Using it" code block, in README order."""
    text = README.read_text()
    m = re.search(r"^## Using it\s*$(.*?)^```[^\n]*\n(.*?)^```", text, re.S | re.M)
    assert m, "README.md has no code block under '## Using it'"
    out = []
    for raw in m.group(2).splitlines():
        if not raw.strip():
            continue
        cmd, _, comment = raw.partition("#")
        cmd = re.sub(r"\s*\[[^\]]*\]", "", cmd)     # optional parts, e.g. [--np 2]
        out.append((" ".join(shlex.split(cmd)), MARK in comment))
    return out


def shortened(cmd):
    """The argument list of a README command with only its duration shortened (see the module docstring)."""
    args = shlex.split(cmd)[1:]
    if args[0] in ("run", "sweep"):
        engine = args[args.index("--engine") + 1] if "--engine" in args else "reference"   # every scene's default
        short = SHORT_DURATION[engine]
    elif args[0] == "crosscheck":
        short = SHORT_CROSSCHECK
    elif args[0] == "extend":
        short = SHORT_EXTEND
    elif args[0] == "gradient":
        short = SHORT_GRADIENT
    else:
        return args
    if "--duration" in args:
        i = args.index("--duration")
        return args[:i + 1] + [f"{short:g}"] + args[i + 2:]
    return args + ["--duration", f"{short:g}"]


def granseg(args, cwd, timeout=900):
    """`granseg ARGS` in a new process in `cwd` (this checkout's code); returns the CompletedProcess (text)."""
    env = dict(os.environ)
    cmd = [sys.executable, "-c", "import sys; from granseg.cli import main; sys.exit(main())", *args]
    return subprocess.run(cmd, cwd=str(cwd), env=env, capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def _out_of(args):
    return args[args.index("--out") + 1] if "--out" in args else None


def test_every_readme_line_is_run_or_listed():
    """Each README line parses as a granseg command; the ones marked 'not run' are exactly those in NOT_RUN."""
    from granseg.cli import build_parser
    lines = readme_lines()
    assert len(lines) >= 10, lines
    parser = build_parser()
    for cmd, _ in lines:
        assert cmd.startswith("granseg "), f"README 'Using it' line is not a granseg command: {cmd}"
        parser.parse_args(shlex.split(cmd)[1:])   # an unknown option or command exits here (SystemExit)
    marked = {cmd for cmd, m in lines if m}
    readme = {cmd for cmd, _ in lines}
    assert set(NOT_RUN) <= readme, f"NOT_RUN lists lines the README no longer has: {set(NOT_RUN) - readme}"
    assert marked == set(NOT_RUN), (f"README lines marked '{MARK}' and NOT_RUN differ: marked only "
                                    f"{marked - set(NOT_RUN)}, listed only {set(NOT_RUN) - marked}")
    assert all(len(reason) > 20 for reason in NOT_RUN.values())


def test_shortening_changes_only_the_duration():
    assert shortened("granseg run test-II --engine liggghts --duration 20 --out runs/lig") == \
        ["run", "test-II", "--engine", "liggghts", "--duration", "0.6", "--out", "runs/lig"]
    assert shortened("granseg run test-II --out runs/x") == ["run", "test-II", "--out", "runs/x", "--duration", "2"]
    assert shortened("granseg extend runs/ref --duration 300") == ["extend", "runs/ref", "--duration", "4"]
    assert shortened("granseg profiles runs/ref") == ["profiles", "runs/ref"]


@pytest.mark.liggghts
@pytest.mark.yade
def test_readme_commands_run_verbatim_from_a_fresh_cwd(tmp_path):
    """Every runnable README line, in README order, in one fresh working directory (later lines read the runs
    of earlier ones), exits 0 and writes what it names."""
    cwd = tmp_path / "user"
    cwd.mkdir()
    timings = []
    for cmd, _ in readme_lines():
        if cmd in NOT_RUN:
            continue
        args = shortened(cmd)
        t0 = time.perf_counter()
        res = granseg(args, cwd)
        timings.append((time.perf_counter() - t0, " ".join(args)))
        assert res.returncode == 0, f"README line failed: granseg {' '.join(args)}\n{res.stderr[-4000:]}"
        assert "Traceback" not in res.stderr, res.stderr[-4000:]
        out = _out_of(args)
        if out:
            assert (cwd / out).exists(), f"granseg {' '.join(args)} did not write {out}"
        if args[0] == "run":   # a finished run or ensemble, read back through the relative path the README gives
            from granseg.ensemble import Ensemble, is_ensemble
            from granseg.rundir import RunDir
            if is_ensemble(cwd / out):
                ens = Ensemble.open(cwd / out)
                assert ens.is_complete and ens.n_replicas == int(args[args.index("--replicas") + 1]), out
                continue
            rd = RunDir.open(cwd / out)
            assert rd.is_complete and rd.n_frames >= 2, (out, rd.record.get("message"))
    # what the README's comments promise
    assert (cwd / "runs/ref/profiles.csv").is_file() and (cwd / "runs/cam/camera.csv").is_file()
    assert (cwd / "runs/crosscheck-test-II/crosscheck_summary.csv").is_file()
    assert '"error": "replica"' in (cwd / "runs/ens/profiles.json").read_text()
    assert (cwd / "sweeps/nuB-e/results.csv").is_file() and (cwd / "sweeps/nuB-e/plots/map-seg_B.png").is_file()
    assert (cwd / "runs/shear/shear.json").is_file() and (cwd / "runs/grad/gradient.csv").is_file()
    assert list((cwd / "calib").glob("*.csv")), "calibrate wrote no CSV"
    from granseg.rundir import RunDir
    ref, again = RunDir.open(cwd / "runs/ref"), RunDir.open(cwd / "runs/ref-again")
    assert [s["status"] for s in ref.record["segments"]] == ["complete", "complete"]
    assert ref.n_frames == again.n_frames and np.array_equal(ref.frame(-1).x, again.frame(-1).x)
    print("\n".join(f"{t:6.1f} s  granseg {c}" for t, c in timings))


class _Links(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.links = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img" and a.get("src"):
            self.links.append(a["src"])
        if tag == "a" and a.get("href"):
            self.links.append(a["href"])


def report_links(path):
    """Every <img src> and <a href> of an HTML report."""
    p = _Links()
    p.feed(Path(path).read_text())
    return p.links


@pytest.mark.liggghts
def test_quick_demo_from_a_fresh_cwd_with_a_relative_out(tmp_path):
    """The quick demo, with the cross-check on reference and LIGGGHTS and both durations shortened (DEMO_ARGS),
    run with a relative --out: the report exists, holds every section, and every image it links exists."""
    cwd = tmp_path / "user"
    cwd.mkdir()
    res = granseg(DEMO_ARGS, cwd)
    assert res.returncode == 0, res.stderr[-4000:]
    report = cwd / "granseg-demo-quick" / "report.html"
    assert report.is_file()
    text = report.read_text()
    for token in ("Resolved case", "Fig 3: development", "Figs 4 and 5", "Fig 6 caption",
                  "Fig 6: the window against the kinetic theory", "Engines cross-check", "Speed of each engine",
                  "Rendered frames"):
        assert token in text, token
    assert "FAILED" not in text
    links = report_links(report)
    imgs = [u for u in links if u.endswith(".png")]
    assert len(imgs) >= 8, links
    for u in links:
        assert not os.path.isabs(u), f"report links an absolute path {u}: it breaks when the folder moves"
        assert (report.parent / u).exists(), f"report links a missing file: {u}"
