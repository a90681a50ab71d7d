"""LIGGGHTS input and output shared by every deck (the periodic window, the full track, single impacts).

Deck rendering (Jinja templates in granseg.templates/liggghts, the `_contacts.j2` partial from HookeParams),
LAMMPS data files, `dump custom` parsing, the LIGGGHTS command line and process call (through
granseg.engines.process.run_process), screen diagnosis and `Loop time` parsing, and the settings both decks read.
The window adapter (liggghts.py) and the track deck (liggghts_track.py) import this module; it imports neither.

Command: $GRANSEG_LIGGGHTS_COMMAND (e.g. "srun liggghts") or `liggghts`; `np` > 1 prefixes
`mpirun --allow-run-as-root --bind-to none -np N` (plus `--oversubscribe` beyond the core count) unless the command
already starts with an MPI launcher. Everything runs under `stdbuf -oL` with `-screen FILE` (LIGGGHTS errors can
be lost when stdout is a pipe, and `-screen none` crashes on STL input; engine_facts.md).
"""
from __future__ import annotations

import functools
import os
import re
import shlex
import shutil
from pathlib import Path

import numpy as np

from ..errors import EngineError, EngineNotFound, InstabilityError
from .hooke import TYPE_KEYS
from .process import probe_output, run_process
from .settings import Setting

DONE_MARKER = "GRANSEG_DECK_COMPLETE"   # printed by the last line of every deck (templates/liggghts/_done.j2)
MPI_LAUNCHERS = ("mpirun", "mpiexec", "srun", "aprun", "orterun")

#: settings both LIGGGHTS scenes read (the window and track declarations include these same objects)
SHARED_SETTINGS = [
    Setting("output_interval", "float", None, "time between frames; default output_dtdagger x Y / U", "s", gt=0,
            optional=True),
    Setting("output_dtdagger", "float", 0.5, "time between frames in units of Y / U", gt=0),
    Setting("vtk", "bool", True, "write VTK (.vtu/.vtk) dumps of grains and meshes"),
    Setting("vtk_every_frames", "int", 10, "one VTK dump every this many frames", ge=1),
    Setting("residual_accel", "vector3", (0.0, 0.0, 0.0),
            "constant residual acceleration 'ax ay az' on the grains (KC-135 ~ 0.1), off by default", "m/s^2"),
    Setting("skin", "float", 0.5, "neighbour skin in units of the larger radius", gt=0),
    Setting("mesh_n_arc", "int", 8, "facets per rod half circle in the STL meshes", ge=2),
]


# ---------------------------------------------------------------- templates
def _jinja_env():
    import jinja2
    from granseg.templates import template_dir
    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(template_dir() / "liggghts")),
                              undefined=jinja2.StrictUndefined, keep_trailing_newline=True)


def render_template(name, **ctx):
    """Render templates/liggghts/<name> with the context `ctx` (StrictUndefined: a missing value is an error)."""
    return _jinja_env().get_template(name).render(template=name, **ctx)


def contact_context(params):
    """Template context of the `_contacts.j2` partial from `contact.HookeParams`."""
    k = params.knobs
    if k["contact_time"]:
        rule = f"a prescribed contact time tc = {float(k['contact_time']):.6g} s"
    else:
        rule = (f"the largest overlap {k['overlap_fraction']:.4g} x (smaller sphere radius) at a normal impact speed "
                f"of {params.v_ref:.6g} m/s")
    lines = []
    for p in params.pairs:
        i, j = p.i, p.j
        lines.append(
            f"{i + 1}-{j + 1} {p.a}-{p.b}: e={p.impact.e:g} mu_f={p.impact.mu_f:g} beta0={p.impact.beta0:g} "
            f"coefficientFriction={params.mu[i, j]:.5g} "
            f"meff={params.meff[i, j]:.6g} kg kn={params.kn[i, j]:.6g} N/m kt={params.kt[i, j]:.6g} N/m "
            f"gamman={params.gamman[i, j]:.6g} 1/s gammat={params.gammat[i, j]:.6g} 1/s "
            f"zeta_n={params.zeta_n[i, j]:.5f} zeta_t={params.zeta_t[i, j]:.5f} tc={params.tc[i, j]:.6g} s "
            f"max_overlap={params.max_overlap[i, j]:.4g} m")
    return dict(types=list(TYPE_KEYS), n=params.n_types, kn_rule=rule, pair_lines=lines, notes=params.notes,
                tc_min=params.tc_min, dt=params.dt, steps_per_contact=k["steps_per_contact"],
                kn=params.matrix_string("kn"), kt=params.matrix_string("kt"), gamman=params.matrix_string("gamman"),
                gammat=params.matrix_string("gammat"), mu=params.matrix_string("mu"))


def deck_header(case, title, lines=()):
    """Template context of a deck's header: title, case name and digest, extra comment lines."""
    return dict(title=title, case_name=case.name, case_digest=case.digest(), header_lines=list(lines))


# ---------------------------------------------------------------- running the binary
def base_command():
    """The LIGGGHTS command as a list: $GRANSEG_LIGGGHTS_COMMAND or `liggghts`."""
    raw = os.environ.get("GRANSEG_LIGGGHTS_COMMAND", "").strip() or "liggghts"
    return shlex.split(raw)


def check_binary(cmd=None):
    """Raise EngineNotFound naming the apt package if the LIGGGHTS command (and, behind an MPI launcher, the binary
    given last) is not on PATH."""
    cmd = cmd or base_command()
    words = [cmd[0]] + ([cmd[-1]] if Path(cmd[0]).name in MPI_LAUNCHERS and len(cmd) > 1 else [])
    for c in words:
        if shutil.which(c) is None:
            via = " (from $GRANSEG_LIGGGHTS_COMMAND)" if os.environ.get("GRANSEG_LIGGGHTS_COMMAND") else ""
            raise EngineNotFound(f"engine 'liggghts': command '{c}'{via} not found on PATH. Fix: "
                                 "`apt-get install liggghts` (Debian/Ubuntu package 'liggghts', LIGGGHTS-PUBLIC 3.8)"
                                 + (" and openmpi-bin for mpirun" if Path(c).name in MPI_LAUNCHERS else "")
                                 + ", or set GRANSEG_LIGGGHTS_COMMAND to the full command")


def mpi_command(np_ranks, cmd=None):
    """Command list for `np_ranks` MPI ranks (root-safe, unbound; oversubscribe beyond the core count)."""
    cmd = list(cmd or base_command())
    if np_ranks is None or int(np_ranks) <= 1 or Path(cmd[0]).name in MPI_LAUNCHERS:
        return cmd
    n = int(np_ranks)
    # --bind-to none: on a shared machine, ranks pinned to busy cores stall each other's busy-polling
    pre = ["mpirun", "--allow-run-as-root", "--bind-to", "none", "-np", str(n)]
    if n > (os.cpu_count() or 1):
        pre.append("--oversubscribe")
    return pre + cmd


def processors_grid(n, lengths, prefer=(2, 0, 1)):
    """Processor grid (px, py, pz) for n ranks over a box of edge lengths (Lx, Ly, Lz) [m].

    Minimises the total sub-domain surface (communication) per rank; ties go to cutting the axes in `prefer`
    order (z first: no moving mesh crosses z cuts, and the window is longest in z).
    """
    n = int(n)
    best = None
    for px in range(1, n + 1):
        if n % px:
            continue
        for py in range(1, n // px + 1):
            if (n // px) % py:
                continue
            pz = n // px // py
            g = (px, py, pz)
            sub = [lengths[i] / g[i] for i in range(3)]
            area = sub[0] * sub[1] + sub[1] * sub[2] + sub[0] * sub[2]
            # tie-break: prefer many cuts along the first preferred axis
            key = (round(area / max(lengths) ** 2, 9), tuple(-g[a] for a in prefer))
            if best is None or key < best[0]:
                best = (key, g)
    return best[1]


def _tail(path, n=25):
    try:
        lines = Path(path).read_text(errors="replace").splitlines()
    except OSError:
        return "(no output)"
    return "\n".join(lines[-n:])


_ERROR_RE = re.compile(r"^(ERROR(?: on proc \d+)?:.*)$", re.M)


def diagnose_output(screen_text, deck_text=""):
    """Explain a failed LIGGGHTS run from its screen/log text: (message, offending_line or None, is_instability)."""
    m = _ERROR_RE.search(screen_text)
    if not m:
        return None, None, False
    err = m.group(1).strip()
    before = screen_text[:m.start()].splitlines()
    deck_lines = {ln.strip() for ln in deck_text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")}
    offending = None
    for ln in reversed(before):
        if ln.strip() in deck_lines:
            offending = ln.strip()
            break
    unstable = any(s in err for s in ("Lost atoms", "Out of range atoms", "Dangerous", "exceeds", "NaN"))
    return err, offending, unstable


def run_liggghts(deck, workdir, screen, log, np_ranks=None, timeout=None, on_line=None, done_marker=DONE_MARKER):
    """Run LIGGGHTS on `deck` in `workdir`; return the elapsed wall time [s].

    on_line(line) is called for each new screen line while it runs (progress); done_marker: text the deck prints
    last (its absence means a silent abort). Raises EngineError with the error
    line, the offending deck line and the log tail; InstabilityError for lost atoms; EngineError for a silent abort
    (the deck's last line prints DONE_MARKER; LIGGGHTS 3.8 writes no "Total wall time") or a killed process.
    """
    base = base_command()
    check_binary(base)
    cmd = mpi_command(np_ranks, base)
    if shutil.which("stdbuf"):
        cmd = ["stdbuf", "-oL", "-eL"] + cmd
    # -echo screen: the last command echoed before an ERROR is the offending deck line
    cmd += ["-in", str(Path(deck).resolve()), "-echo", "screen", "-screen", str(Path(screen).resolve()),
            "-log", str(Path(log).resolve())]
    Path(screen).write_text("")
    # the engine's own stdout (mostly duplicates of the screen file, plus MPI launcher messages) goes to .stdout
    fin = run_process(cmd, workdir, Path(screen).with_suffix(".stdout"), on_line=on_line, follow=screen,
                      timeout=timeout)
    if fin.timed_out:
        raise EngineError(f"LIGGGHTS exceeded the time limit of {timeout:.0f} s and was stopped; "
                          f"log tail:\n{_tail(screen)}")
    rc = fin.returncode
    elapsed = fin.elapsed_s
    text = Path(screen).read_text(errors="replace")
    extra = Path(screen).with_suffix(".stdout").read_text(errors="replace")
    deck_text = Path(deck).read_text()
    err, offending, unstable = diagnose_output(text + "\n" + extra, deck_text)
    if err:
        where = f"\noffending deck line: {offending}" if offending else ""
        if unstable:
            raise InstabilityError(f"LIGGGHTS reported '{err}'{where}", "steps_per_contact",
                                   "raise it (smaller dt) or lower overlap_fraction; see " + str(screen))
        raise EngineError(f"LIGGGHTS failed: {err}{where}\nlog tail ({screen}):\n{_tail(screen)}")
    if rc < 0:
        raise EngineError(f"LIGGGHTS was killed by signal {-rc} (out of memory, a time limit or the user); "
                          f"finished frames stay readable. Log tail ({screen}):\n{_tail(screen)}")
    if rc != 0 or done_marker not in text:
        raise EngineError(f"LIGGGHTS stopped without finishing (exit status {rc}, no '{done_marker}' line; "
                          "silent aborts happen e.g. with a random seed that is not a prime > 10000, or "
                          f"-screen none with STL input). Log tail ({screen}):\n{_tail(screen)}\n{extra[-2000:]}")
    return elapsed


_LOOP_RE = re.compile(r"^Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", re.M)


@functools.lru_cache(maxsize=8)
def _probe(argv):
    """Output of a probe command (cached: the version is asked several times per run)."""
    return probe_output(list(argv), timeout=20)


def loop_times(screen_text):
    """The `Loop time` lines of a LIGGGHTS screen: list of (seconds, procs, steps, atoms)."""
    return [(float(a), int(b), int(c), int(d)) for a, b, c, d in _LOOP_RE.findall(screen_text)]


def liggghts_version():
    """Version string from `liggghts -h` (first line naming LIGGGHTS), or ''. Runs in a temporary directory with
    `-log none`: LIGGGHTS writes log.liggghts into its working directory otherwise."""
    out = _probe(tuple(base_command()) + ("-log", "none", "-h"))
    for ln in out.splitlines():
        if "LIGGGHTS" in ln:
            return ln.strip()
    return ""


# ---------------------------------------------------------------- dumps
def _parse_dump_block(lines, where):
    """One snapshot from the lines of a `dump custom` file: (timestep, dict column -> array (N,)), sorted by id."""
    if len(lines) < 9 or not lines[0].startswith("ITEM: TIMESTEP"):
        raise EngineError(f"{where} is not a LIGGGHTS dump snapshot (truncated?)")
    step = int(lines[1])
    n = int(lines[3])
    cols = lines[8].split()[2:]
    rows = lines[9:9 + n]
    if len(rows) != n:
        raise EngineError(f"{where}: expected {n} atoms, found {len(rows)} rows (truncated dump)")
    data = np.loadtxt(rows, ndmin=2) if n else np.zeros((0, len(cols)))
    out = {c: data[:, k] for k, c in enumerate(cols)}
    if "id" in out:
        order = np.argsort(out["id"])
        out = {c: v[order] for c, v in out.items()}
    return step, out


def read_dump(path):
    """Parse a one-snapshot `dump custom` file: (timestep, dict column -> array (N,)), rows sorted by id."""
    return _parse_dump_block(Path(path).read_text().splitlines(), path)


def read_dump_series(path):
    """Parse a multi-snapshot `dump custom` file: list of (timestep, columns dict)."""
    lines = Path(path).read_text().splitlines()
    starts = [i for i, ln in enumerate(lines) if ln.startswith("ITEM: TIMESTEP")]
    return [_parse_dump_block(lines[a:b], path) for a, b in zip(starts, starts[1:] + [len(lines)])]


def write_data_file(path, title, box, groups, digits=(12, 15)):
    """LAMMPS/LIGGGHTS data file for atom_style sphere: Atoms `id type diameter density x y z`, Velocities
    `id vx vy vz wx wy wz`, len(TYPE_KEYS) atom types.

    title: first line; box: 6 bounds [m]; groups: dicts of arrays id (n,), type (n,) 1-based, diameter (n,) [m],
    density (n,) [kg/m3], x, v, omega (n, 3) [m, m/s, rad/s], written in order (empty groups skipped); digits:
    significant digits (box, diameters, densities and velocities; positions)."""
    groups = [g for g in groups if len(g["id"])]
    n = sum(len(g["id"]) for g in groups)
    a, b = digits
    with open(path, "w") as f:
        f.write(f"{title}\n\n")
        f.write(f"{n} atoms\n{len(TYPE_KEYS)} atom types\n\n")
        for lo, hi, ax in zip(box[0::2], box[1::2], "xyz"):
            f.write(f"{lo:.{a}g} {hi:.{a}g} {ax}lo {ax}hi\n")
        f.write("\nAtoms\n\n")
        for g in groups:
            np.savetxt(f, np.column_stack([g["id"], g["type"], g["diameter"], g["density"], g["x"]]),
                       fmt=["%d", "%d", f"%.{a}g", f"%.{a}g", f"%.{b}g", f"%.{b}g", f"%.{b}g"])
        f.write("\nVelocities\n\n")
        for g in groups:
            np.savetxt(f, np.column_stack([g["id"], g["v"], g["omega"]]), fmt=["%d"] + [f"%.{a}g"] * 6)


def step_of(path):
    """Time step in a LIGGGHTS output file name (dump_<step>.txt, window_<step>.restart, ...)."""
    return int(re.findall(r"\d+", Path(path).name)[-1])
