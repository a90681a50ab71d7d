"""LIGGGHTS adapter: renders Jinja decks (templates/liggghts), runs `liggghts`, parses its dumps into the run dir.

Scenes: "window" (periodic observation window, this module) and "track" (full race track; deck rendered by
`granseg.engines.liggghts_track.render_track_deck`). Also single-impact decks for calibrating the contact
parameters against Walton's model (`run_impacts`).

Command: $GRANSEG_LIGGGHTS_COMMAND (e.g. "srun liggghts") or `liggghts`; knob `np` > 1 prefixes
`mpirun --allow-run-as-root --bind-to none -np N` (plus `--oversubscribe` beyond the core count) unless the command
already starts with an MPI launcher. Everything runs under `stdbuf -oL` with `-screen FILE` (LIGGGHTS errors can
be lost when stdout is a pipe, and `-screen none` crashes on STL input; engine_facts.md).
"""
from __future__ import annotations

import math
import os
import re
import shlex
import functools
import shutil
import time
from pathlib import Path

import numpy as np

from ..contact import TYPE_KEYS, N_TYPES, hooke_parameters, psi1_crossover, type_index
from ..errors import EngineError, EngineNotFound, GransegError, InstabilityError
from .base import Engine
from .process import probe_output, run_process
from .settings import Schema, Setting

DONE_MARKER = "GRANSEG_DECK_COMPLETE"   # printed by the last line of every deck (templates/liggghts/_done.j2)
MPI_LAUNCHERS = ("mpirun", "mpiexec", "srun", "aprun", "orterun")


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


def _header(case, title, lines=()):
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


# ---------------------------------------------------------------- single impacts (calibration)
def impact_layout(case, params, pairs, psi1_values, speed, wall_key=None, relative=False):
    """Atoms of one impact deck: every (pair, psi1) collision placed along z, spaced so none interact.

    pairs: list of (a, b) body keys; for a wall deck every b must equal wall_key. Collision normal n = +y (from
    body 2 to body 1); relative contact velocity before impact g = (psi1 * speed, -speed, 0) [m/s].
    relative: psi1_values are fractions of each pair's Walton crossover psi_c (sticking below 1).
    The bodies are `gap` = speed tc / 2 apart along n at t = 0 and body 1 starts psi1 x gap behind along -x, so
    that after its tangential drift it first touches on the line of centres x1 = x2 (n = +y exactly); otherwise a
    grazing impact on a sphere or rod hits off-centre with a tilted normal. When no impact uses type 1, a resting
    type-1 filler sphere (LIGGGHTS needs one) is put beyond the last impact, clear of every body and wall.
    Returns (atoms, impacts, box, spacing, steps): atoms list of dicts (id, type, x [m], radius [m], density
    [kg/m3], v [m/s]), impacts list of dicts (a, b, psi1, id1, id2 or None, gap [m]), box [xlo xhi ylo yhi zlo zhi]
    [m], spacing [m] between impacts along z, steps (run length, 2.5 longest contact times).
    """
    sp = {s.name: s for s in case.species}
    rmax = max(s.radius for s in case.species)
    r_rod = 0.5 * case.cell.d
    spacing = 6.0 * rmax
    atoms, impacts = [], []
    tc_max = 0.0
    z = 0.0
    for a, b in pairs:
        i, j = type_index(a) - 1, type_index(b) - 1
        tc = params.tc[i, j]
        if tc <= 0:
            raise GransegError(f"no contact parameters for the pair {a}-{b}")
        tc_max = max(tc_max, tc)
        gap = 0.5 * speed * tc        # contact starts half a contact time after t = 0
        ip = case.impact(a, b)
        scale = psi1_crossover(ip.e, ip.mu_f, ip.beta0) if relative else 1.0
        for psi1 in (scale * f for f in psi1_values):
            g = np.array([psi1 * speed, -speed, 0.0])
            # body 1 drifts psi1 * gap along +x relative to body 2 before it touches (time gap / speed)
            x1 = -psi1 * gap
            s1 = sp[a]
            if b in sp:
                s2 = sp[b]
                m1, m2 = s1.mass, s2.mass
                y2 = 0.0
                y1 = s1.radius + s2.radius + gap
                # centre of mass at rest: v1 - v2 = g
                v1, v2 = g * m2 / (m1 + m2), -g * m1 / (m1 + m2)
                id1, id2 = len(atoms) + 1, len(atoms) + 2
                atoms.append(dict(id=id1, type=i + 1, x=(x1, y1, z), radius=s1.radius, density=s1.density,
                                  v=tuple(v1)))
                atoms.append(dict(id=id2, type=j + 1, x=(0.0, y2, z), radius=s2.radius, density=s2.density,
                                  v=tuple(v2)))
            else:
                surface = r_rod if b in ("bumps", "chain") else 0.0
                id1, id2 = len(atoms) + 1, None
                atoms.append(dict(id=id1, type=i + 1, x=(x1, surface + s1.radius + gap, z), radius=s1.radius,
                                  density=s1.density, v=tuple(g)))
            impacts.append(dict(a=a, b=b, psi1=float(psi1), id1=id1, id2=id2, gap=float(gap)))
            z += spacing
    if not any(a["type"] == 1 for a in atoms):
        # LIGGGHTS needs an atom of type 1 in granular runs: a resting sphere A half a spacing beyond the last
        # impact along z and above the wall (flat plane y = 0 or rod x^2 + y^2 = r_rod^2, both infinite along z), so
        # it touches nothing; centred on the plane it made LIGGGHTS segfault
        sa = sp["A"]
        atoms.append(dict(id=len(atoms) + 1, type=1, x=(0.0, r_rod + sa.radius + 0.5 * spacing, z + 0.5 * spacing),
                          radius=sa.radius, density=sa.density, v=(0.0, 0.0, 0.0)))
        z += spacing
    steps = int(math.ceil(2.5 * tc_max / params.dt))
    # box: the wall and every body with a spacing of room, plus the distance the fastest body travels in the run
    travel = max(float(np.linalg.norm(a["v"])) for a in atoms) * steps * params.dt
    xyz = np.array([a["x"] for a in atoms])
    lo = xyz.min(axis=0) - spacing - travel
    hi = xyz.max(axis=0) + spacing + travel
    box = [min(-spacing, lo[0]), max(spacing, hi[0]), min(-r_rod - spacing, lo[1]),
           max(2 * rmax + spacing + speed * tc_max * 5, hi[1]), min(-spacing, lo[2]), max(z + spacing, hi[2])]
    return atoms, impacts, box, spacing, steps


def render_impact_deck(case, params, pairs, psi1_values, speed, out_dir, wall_key=None, relative=False,
                       mesh_rods=False, n_arc=8, dump_every=None):
    """Write an impact deck (templates/liggghts/impact.j2) into out_dir; returns (deck path, impacts, dump path).

    dump_every: steps between snapshots in the dump (default: only the first and the last step; 1 resolves the
    moment of first touch).
    mesh_rods: a rod wall is an STL hemi-cylinder with n_arc facets per half circle (as in the window decks; a
    head-on impact then hits the edge between the two apex facets) instead of LIGGGHTS' exact `zcylinder`."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atoms, impacts, box, spacing, steps = impact_layout(case, params, pairs, psi1_values, speed, wall_key, relative)
    wall = None
    if wall_key:
        t = type_index(wall_key)
        if wall_key in ("bumps", "chain"):
            wall = dict(type=t, key=wall_key, shape=f"rod of diameter d = {case.cell.d:g} m, axis along z at x=y=0",
                        args=f"zcylinder {0.5 * case.cell.d:.10g} 0 0", mesh_file="")
            if mesh_rods:
                from ..geometry import mesh as gmesh
                zlen = box[5] - box[4]
                V, F = gmesh.rods_mesh(np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]),
                                       case.cell.d, zlen, n_arc=n_arc)
                V = V + np.array([0.0, 0.0, 0.5 * (box[4] + box[5])])
                gmesh.write_stl(out_dir / "rod.stl", V, F)
                wall["mesh_file"] = str((out_dir / "rod.stl").resolve())
                wall["shape"] += f", {n_arc} facets per half circle"
        else:
            wall = dict(type=t, key=wall_key, shape="flat plane y = 0", args="yplane 0", mesh_file="")
    dump = "impact_dump.txt"
    text = render_template(
        "impact.j2", **_header(case, f"single impacts {', '.join(f'{a}-{b}' for a, b in pairs)}",
                               [f"normal impact speed {speed:.6g} m/s, psi1 values {list(psi1_values)}",
                                f"{steps} steps of dt = {params.dt:.6g} s (2.5 longest contact times)"]),
        contact=contact_context(params), impacts=impacts, atoms=atoms, box=[f"{v:.10g}" for v in box],
        spacing=spacing, skin=0.2 * min(s.radius for s in case.species), wall=wall, steps=steps, dump_file=dump,
        dump_every=int(dump_every) if dump_every else steps)
    deck = out_dir / "impact.in"
    deck.write_text(text)
    return deck, impacts, out_dir / dump


def measure_impacts(case, impacts, dump_path):
    """Post-impact e, psi2 and beta from the final snapshot of an impact dump.

    Relative contact velocity g = v1 - v2 - (r1 w1 + r2 w2) x n with n = +y (walls: v2 = 0, no r2 term).
    Returns a list of dicts: a, b, psi1, e, psi2, beta (= -psi2/psi1) and the Walton targets.
    """
    from ..contact import walton_psi2
    snaps = read_dump_series(dump_path)
    (_, first), (_, last) = snaps[0], snaps[-1]
    n = np.array([0.0, 1.0, 0.0])
    idx = {int(i): k for k, i in enumerate(last["id"])}

    def rel(snap, id1, id2):
        k1 = idx[id1]
        v = np.array([snap["vx"][k1], snap["vy"][k1], snap["vz"][k1]])
        w = snap["radius"][k1] * np.array([snap["omegax"][k1], snap["omegay"][k1], snap["omegaz"][k1]])
        if id2 is not None:
            k2 = idx[id2]
            v = v - np.array([snap["vx"][k2], snap["vy"][k2], snap["vz"][k2]])
            w = w + snap["radius"][k2] * np.array([snap["omegax"][k2], snap["omegay"][k2], snap["omegaz"][k2]])
        return v - np.cross(w, n)

    out = []
    for imp in impacts:
        g0, g1 = rel(first, imp["id1"], imp["id2"]), rel(last, imp["id1"], imp["id2"])
        gn0 = g0 @ n
        t_hat = np.array([1.0, 0.0, 0.0])
        e = -(g1 @ n) / gn0
        psi1 = (g0 @ t_hat) / abs(gn0)
        psi2 = (g1 @ t_hat) / abs(gn0)
        ip = case.impact(imp["a"], imp["b"])
        out.append(dict(a=imp["a"], b=imp["b"], psi1=psi1, e=e, psi2=psi2,
                        beta=(-psi2 / psi1) if psi1 else float("nan"), e_target=ip.e, mu_f=ip.mu_f,
                        beta0_target=ip.beta0, psi2_walton=float(walton_psi2(psi1, ip.e, ip.mu_f, ip.beta0))))
    return out


def run_impacts(case, psi1_values=(0.1, 0.25, 0.4), knobs=None, workdir="impacts", speed=None, pairs=None,
                relative=True, mesh_rods=False):
    """Run real LIGGGHTS single impacts for every sphere-sphere and sphere-wall pair of `case`.

    psi1_values: tangential/normal incidence ratios to test [-], as fractions of each pair's Walton crossover
    psi_c if `relative` (default: the sticking regime); speed: normal impact speed [m/s] (default the reference
    speed of the stiffness criterion); mesh_rods: rods as STL (see `render_impact_deck`). One LIGGGHTS run for
    the sphere-sphere pairs and one per wall type.
    Returns (results list of dicts as `measure_impacts`, HookeParams).
    """
    params = hooke_parameters(case, knobs)
    speed = params.v_ref if speed is None else float(speed)
    from ..contact import pair_table
    all_pairs = [(p.a, p.b) for p in pair_table(case)] if pairs is None else list(pairs)
    groups = {}
    for a, b in all_pairs:
        groups.setdefault(b if b not in ("A", "B") else None, []).append((a, b))
    results = []
    for wall_key, grp in groups.items():
        d = Path(workdir) / (wall_key or "spheres")
        deck, impacts, dump = render_impact_deck(case, params, grp, psi1_values, speed, d, wall_key, relative,
                                                 mesh_rods=mesh_rods)
        run_liggghts(deck, d, d / "screen.txt", d / "log.lammps", timeout=300)
        results += measure_impacts(case, impacts, dump)
    return results, params


# ---------------------------------------------------------------- periodic window
#: settings both LIGGGHTS scenes read (the track deck, liggghts_track.py, imports these declarations)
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
#: settings of the window deck (this module); the contact settings (granseg.contact) and, when available, the
#: track-only settings (liggghts_track.TRACK_SETTINGS) come on top
WINDOW_SETTINGS = [
    Setting("np", "int", 1, "MPI ranks (--np); at most the machine's cores unless --oversubscribe", ge=1),
    *SHARED_SETTINGS,
    Setting("restart_every_frames", "int", 20, "one restart file every this many frames", ge=1),
    Setting("residual_jitter", "float", 0.0, "amplitude of a sinusoidal g-jitter (KC-135: +-0.1), off by default",
            "m/s^2", ge=0),
    Setting("residual_jitter_period", "float", 1.0, "period of the g-jitter", "s", gt=0),
    Setting("residual_jitter_dir", "vector3", (0.0, 1.0, 0.0),
            "direction of the g-jitter 'dx dy dz' (normalised), default across the gap"),
    Setting("timeout", "float", None, "wall-clock limit of one LIGGGHTS run; default none", "s", gt=0,
            optional=True),
    Setting("window_chain", "choice", "moving",
            "moving (move/mesh) or static (cost baseline for benchmarks; the bed is not driven)",
            choices=("moving", "static")),
]
WINDOW_KNOBS = {s.name: s.default for s in WINDOW_SETTINGS}
#: measured speed on one rank (README, Test II window at dt = tc/50): particle-steps per wall second
RATE_PARTICLE_STEPS = 8.0e6
_WINDOW_SCHEMA = Schema("liggghts", WINDOW_SETTINGS)


def resolve_window_knobs(knobs=None):
    """WINDOW_KNOBS overlaid with `knobs` (other keys ignored), each checked against WINDOW_SETTINGS."""
    k = dict(WINDOW_KNOBS)
    k.update(_WINDOW_SCHEMA.subset(knobs))
    if k["residual_jitter"] > 0 and not np.linalg.norm(k["residual_jitter_dir"]) > 0:
        raise GransegError("setting 'residual_jitter_dir' must be a non-zero vector when residual_jitter > 0; "
                           "fix: e.g. --set residual_jitter_dir='0 1 0'")
    return k


def write_data_file(path, box, state, case):
    """LAMMPS/LIGGGHTS data file (atom_style sphere) from a State: Atoms `id type diameter density x y z`,
    Velocities `id vx vy vz wx wy wz`. Grain i becomes atom i + 1 of type species + 1. box: 6 bounds [m]."""
    x = np.asarray(state.x, float)
    n = len(x)
    sp = np.asarray(state.species, int)
    dens = np.array([s.density for s in case.species])[sp]
    ids = np.arange(1, n + 1)
    with open(path, "w") as f:
        f.write(f"granseg {case.name}: {n} grains (SI units), written from input/initial.npz\n\n")
        f.write(f"{n} atoms\n{N_TYPES} atom types\n\n")
        for lo, hi, ax in zip(box[0::2], box[1::2], "xyz"):
            f.write(f"{lo:.12g} {hi:.12g} {ax}lo {ax}hi\n")
        f.write("\nAtoms\n\n")
        np.savetxt(f, np.column_stack([ids, sp + 1, 2 * np.asarray(state.radius, float), dens, x]),
                   fmt=["%d", "%d", "%.12g", "%.12g", "%.15g", "%.15g", "%.15g"])
        f.write("\nVelocities\n\n")
        np.savetxt(f, np.column_stack([ids, np.asarray(state.v, float), np.asarray(state.omega, float)]),
                   fmt=["%d"] + ["%.12g"] * 6)


def _check_window_state(case, scene, state):
    """Grains must lie inside the window's gap and box; raise a clear error otherwise."""
    x = np.asarray(state.x, float)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) == 0:
        raise GransegError("initial state has no grains (x must be (N, 3)); fix: build it with "
                           "granseg.initial.make_initial_state(case, window_scene(case))")
    r = np.asarray(state.radius, float)
    # grains may sit between rods, but never behind the base planes y = 0 and y = Y
    bad = (x[:, 1] - r < -1e-9) | (x[:, 1] + r > scene.Y + 1e-9) | (np.abs(x[:, 2]) + r > 0.5 * scene.Z + 1e-9)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise GransegError(f"initial state: grain {i} at {x[i].tolist()} m (radius {r[i]:g} m) is outside the "
                           f"window gap 0 <= y +- r <= Y, |z| + r <= Z/2; fix: generate the state for this "
                           "window scene (make_initial_state(case, window_scene(case)))")


def render_window_deck(case, scene, state, params, knobs, out_dir, duration_s, dump_dir, vtk_dir, restart_dir,
                       restart_file=None, start_step=0):
    """Render the periodic-window deck and its inputs (data file, STL meshes) into out_dir.

    case: Case; scene: WindowScene; state: initial State in window coordinates (ignored when restart_file is given);
    params: contact.HookeParams; knobs: resolved window knobs; duration_s: simulated time to reach [s] (absolute,
    from t = 0); dump_dir, vtk_dir, restart_dir: output folders; restart_file/start_step: continue from a restart.
    Returns (deck path, info dict with every derived number).
    """
    from ..geometry import mesh as gmesh
    out_dir, dump_dir, vtk_dir, restart_dir = (Path(p).resolve() for p in (out_dir, dump_dir, vtk_dir, restart_dir))
    for p in (out_dir, dump_dir, vtk_dir, restart_dir):
        p.mkdir(parents=True, exist_ok=True)
    if getattr(scene, "kind", None) != "window":
        raise GransegError(f"render_window_deck needs a window scene, got {getattr(scene, 'kind', scene)!r}")
    dt = params.dt
    interval = knobs["output_interval"] or knobs["output_dtdagger"] * case.time_scale
    # a run shorter than one output interval writes its end as the only frame after t = 0
    interval = min(interval, duration_s - start_step * dt) if duration_s > start_step * dt else interval
    dump_every = max(1, int(round(interval / dt)))
    # end on a frame: the first whole multiple of dump_every at or after the duration (less 0.1 % of a frame
    # interval, so that rounding dump_every does not add a whole extra frame)
    end_step = max(1, int(math.ceil(duration_s / dt / dump_every - 1e-3))) * dump_every
    if end_step <= start_step:
        ts = case.time_scale
        raise GransegError(f"--duration {duration_s / ts:g} (t-dagger) does not go beyond the restart at t-dagger "
                           f"{start_step * dt / ts:g}; fix: give a longer --duration (the total t-dagger from t = 0)")
    t_start = start_step * dt
    rmax = max(s.radius for s in case.species)
    d, Y, Z, Lx = scene.d, scene.Y, scene.Z, scene.Lx
    margin = 0.5 * d
    box = (0.0, Lx, -0.5 * d - margin, Y + 0.5 * d + margin, -0.5 * Z - margin, 0.5 * Z + margin)
    data_file = out_dir / "window.data"
    if restart_file is None:
        _check_window_state(case, scene, state)
        write_data_file(data_file, box, state, case)
        n_grains = len(state.x)
        data_note = f"{data_file.name} (written from the run's initial state)"
    else:
        n_grains = int(knobs.get("_n_grains", 0))
        data_note = f"restart file {Path(restart_file).name} (t = {t_start:.6g} s)"
    meshes = gmesh.window_meshes(scene, n_arc=knobs["mesh_n_arc"], t=t_start)
    chain_stl, stat_stl = out_dir / "window_chain.stl", out_dir / "window_stationary.stl"
    gmesh.write_stl(chain_stl, *meshes["chain"])
    gmesh.write_stl(stat_stl, *meshes["stationary"])
    g = np.array(knobs["residual_accel"], float)
    gmag = float(np.linalg.norm(g))
    lengths = (box[1] - box[0], box[3] - box[2], box[5] - box[4])
    procs = processors_grid(knobs["np"], lengths)
    n_steps = end_step - start_step
    thermo_every = max(1, min(n_steps // 200 or 1, 2000))
    ctx = dict(
        **_header(case, "periodic window", [scene.notes] if getattr(scene, "notes", "") else []),
        contact=contact_context(params), Lx=Lx, Y=Y, Z=Z, U=scene.U, n_grains=n_grains, data_note=data_note,
        t_end=end_step * dt, t_start=t_start, n_steps=n_steps, start_step=start_step, end_step=end_step,
        dump_every=dump_every, restart_every=dump_every * knobs["restart_every_frames"],
        vtk_every=dump_every * knobs["vtk_every_frames"], vtk=knobs["vtk"], mesh_ids=["chain", "bumps"],
        processors=procs,
        restart_file=str(restart_file) if restart_file else "", data_file=str(data_file),
        skin=knobs["skin"] * rmax, chain_stl=str(chain_stl), stationary_stl=str(stat_stl),
        T_CHAIN=type_index("chain"), T_BUMPS=type_index("bumps"), T_CAMERA=type_index("camera_side"),
        T_FAR=type_index("far_side"), accel_mag=gmag, accel_dir=tuple(g / gmag) if gmag > 0 else (0.0, 0.0, 0.0),
        jitter_amp=knobs["residual_jitter"], jitter_period=knobs["residual_jitter_period"],
        jitter_dir=tuple(np.array(knobs["residual_jitter_dir"]) / (np.linalg.norm(knobs["residual_jitter_dir"])
                                                                   or 1.0)),
        thermo_every=thermo_every, chain_moving=knobs["window_chain"] == "moving", dump_dir=str(dump_dir),
        vtk_dir=str(vtk_dir), restart_dir=str(restart_dir))
    deck = out_dir / ("window.in" if restart_file is None else f"window_continue_{start_step}.in")
    deck.write_text(render_template("window.j2", **ctx))
    info = dict(deck=str(deck), scene="window", dt=dt, start_step=start_step, end_step=end_step,
                dump_every=dump_every, dump_dir=str(dump_dir), vtk_dir=str(vtk_dir), restart_dir=str(restart_dir),
                n_grains=n_grains, processors=list(procs), np=knobs["np"], box=list(box),
                t_start=t_start, t_end=end_step * dt)
    return deck, info


# ---------------------------------------------------------------- the adapter
class _Progress:
    """tqdm bar over simulated t-dagger fed with LIGGGHTS screen lines; reads the thermo header (`Step Atoms ...`)
    to find the columns, so any thermo_style with step (and optionally atoms, c_vxm) works."""

    def __init__(self, enabled, dt, time_scale, t0, t1, U):
        self.dt, self.ts, self.U = dt, time_scale, U
        self.bar = None
        self.cols = None
        self.last = t0 / time_scale
        self.total = (t1 - t0) / time_scale
        if enabled:
            from tqdm import tqdm
            self.bar = tqdm(total=self.total, unit="t+", desc="liggghts", mininterval=1.0,
                            bar_format="{l_bar}{bar}| t+ {n:.3f}/{total:.3f} [{elapsed}<{remaining}] {postfix}")

    def __call__(self, line):
        parts = line.split()
        if not parts:
            return
        if parts[0] == "Step":
            self.cols = {name: k for k, name in enumerate(parts)}
            return
        if self.cols is None or len(parts) != len(self.cols) or not parts[0].isdigit():
            return
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            return
        td = vals[0] * self.dt / self.ts
        if self.bar is not None:
            self.bar.update(min(max(0.0, td - self.last), self.total - self.bar.n))
            post = []
            col = self.cols.get("vxm", self.cols.get("c_vxm"))
            if col is not None:
                post.append(f"<vx>/U = {vals[col] / self.U:.3f}")
            if "Atoms" in self.cols:
                post.append(f"{int(vals[self.cols['Atoms']])} atoms")
            self.bar.set_postfix_str(", ".join(post))
        self.last = td

    def close(self):
        if self.bar is not None:
            self.bar.close()


class LiggghtsEngine(Engine):
    """LIGGGHTS-PUBLIC 3.8 adapter (window and track scenes)."""
    name = "liggghts"
    scenes = ("window", "track")
    command_env = "GRANSEG_LIGGGHTS_COMMAND"
    default_command = "liggghts"
    install_hint = "`apt-get install liggghts` (Debian/Ubuntu package; LIGGGHTS-PUBLIC 3.8)"

    @property
    def settings(self):
        from ..contact import CONTACT_SETTINGS
        lt = _track_module()
        return [*WINDOW_SETTINGS, *(lt.TRACK_SETTINGS if lt else []), *CONTACT_SETTINGS]

    def check_available(self):
        check_binary(base_command())

    def check_knobs(self, k):
        """Cross-checks of the window and track layers (each setting itself is checked by the schema)."""
        resolve_window_knobs(k)
        lt = _track_module()
        if lt:
            lt.resolve_track_knobs(k)

    def estimate(self, case, scene, n_spheres, duration_s, knobs):
        """Frames, output bytes, memory and wall time of a run before it starts. Sizes measured on a Test II
        window (708 spheres) per frame: dump 99 B/sphere + frame file 92 B/sphere; per VTK dump 225 B/sphere + 34 kB
        of meshes; per restart 330 B/sphere. Time from the measured rate (RATE_PARTICLE_STEPS on one rank, 1.92x on
        two) at the contact model's dt (granseg.contact.hooke_parameters, which also checks the contact settings
        against the case now). Memory: about 2 kB/sphere plus 0.3 GB for granseg itself (not measured per sphere)."""
        dt = hooke_parameters(case, _contact_knobs(knobs)).dt
        interval = knobs["output_interval"] or knobs["output_dtdagger"] * case.time_scale
        n_frames = int(math.floor(duration_s / interval * (1 + 1e-12))) + 2
        n_vtk = n_frames // knobs["vtk_every_frames"] + 1 if knobs["vtk"] else 0
        n_restart = n_frames // knobs.get("restart_every_frames", 20) + 1
        out = n_frames * (191.0 * n_spheres + 2000) + n_vtk * (225.0 * n_spheres + 34e3) + n_restart * 330.0 * n_spheres
        ranks = max(1, int(knobs.get("np") or 1))
        speedup = 1.0 if ranks == 1 else 0.96 * ranks
        time_s = n_spheres * duration_s / dt / (RATE_PARTICLE_STEPS * speedup)
        knob = "output_interval" if knobs["output_interval"] else "output_dtdagger"
        return dict(n_frames=n_frames, output_bytes=out, output_knob=knob, mem_bytes=0.3e9 + 2e3 * n_spheres,
                    time_s=time_s, dt_s=dt)

    def version(self):
        return liggghts_version()

    def can_extend(self, run):
        """True if `extend` finds a complete restart file to continue `run` from (the CLI's advice after an
        interrupt must be true)."""
        info = run.record.get("liggghts") or {}
        track = info.get("scene") == "track"
        dump_dir = Path(info.get("dump_dir") or run.path / "dump")
        folder, pattern = (dump_dir, "track_*.restart") if track else (run.path / "restart", "window_*.restart")
        restarts = sorted(folder.glob(pattern), key=_step_of)
        try:
            return bool(restarts) and bool(_last_complete_restart(run, restarts, dump_dir,
                                                                  "grains_*.dump" if track else "dump_*.txt"))
        except GransegError:
            return False

    # ---- protocol
    def write_input(self, run, case, scene, state, duration_s, knobs):
        """Render the deck for `scene` into run.input_dir and record the derived numbers in the run record."""
        params = hooke_parameters(case, _contact_knobs(knobs))
        wk = resolve_window_knobs(knobs)
        dump_dir = run.path / "dump"
        if scene.kind == "track":
            if _track_module() is None:
                raise GransegError("the LIGGGHTS track deck (wrapper/engines/liggghts_track.py) is not available in "
                                   "this build; use --scene window")
            tk = dict(knobs or {})
            tk.update(duration_s=duration_s, dump_dir=str(dump_dir))
            info = self._render_track(run, case, scene, state, params, tk, wk, run.input_dir)
            deck = Path(info["deck"])
        else:
            deck, info = render_window_deck(case, scene, state, params, wk, run.input_dir, duration_s, dump_dir,
                                            run.vtk_dir, run.path / "restart")
        info["contact"] = params.to_dict()
        info["timeout"] = wk["timeout"]
        run.update(liggghts=info)
        return deck

    @staticmethod
    def _render_track(run, case, scene, state, params, tk, wk, out_dir):
        """Render the track deck (liggghts_track.render_track_deck) into out_dir, LIGGGHTS' working directory, and
        return the adapter's record of it (steps, times [s], folders)."""
        from .liggghts_track import render_track_deck, track_deck_info
        tk = dict(tk, vtk_dir=str(run.vtk_dir))
        if wk["np"] > 1 and not tk.get("processors"):
            tk["processors"] = list(processors_grid(wk["np"], (2 * case.cell.L, case.cell.L, case.cell.Z),
                                                    prefer=(0, 1, 2)))
        deck = render_track_deck(case, scene, state, params, tk, out_dir)
        ti = track_deck_info(out_dir)
        spp, c0, nc = ti["steps_per_pitch"], ti["start_cycle"], ti["n_cycles"]
        return dict(deck=str(deck), workdir=str(Path(out_dir).resolve()), scene="track", dt=ti["dt"],
                    start_step=spp * c0, end_step=spp * (c0 + nc), t_start=ti["dt"] * spp * c0,
                    t_end=ti["dt"] * spp * (c0 + nc), dump_every=ti["dump_every"], dump_dir=tk["dump_dir"],
                    vtk_dir=str(run.vtk_dir), n_grains=ti["n_grains"], np=wk["np"], track=ti,
                    done_marker="granseg: track run complete")

    def execute(self, run, progress=True):
        """Run the deck recorded by write_input; engine screen output goes to run.log_path (log.txt)."""
        info = run.record.get("liggghts")
        if not info:
            raise EngineError(f"{run.path}: no LIGGGHTS deck recorded; run write_input first")
        case = run.case
        bar = _Progress(progress, info["dt"], case.time_scale, info["t_start"], info["t_end"], case.U)
        try:
            # the deck's paths are relative to its folder (input/, or input/continue_<step>/ for a track extension)
            elapsed = run_liggghts(run.local(info["deck"]), run.local(info.get("workdir") or run.input_dir),
                                   run.log_path,
                                   run.path / "liggghts.log",
                                   np_ranks=info.get("np"), timeout=info.get("timeout"), on_line=bar,
                                   done_marker=info.get("done_marker", DONE_MARKER))
        except BaseException:
            # failed, killed or interrupted: convert the dumps written so far, so finished frames stay readable
            bar.close()
            try:
                self.read_results(run)
            except Exception:   # noqa: BLE001 -- the original error is the one to report
                pass
            raise
        finally:
            bar.close()
        steps = info["end_step"] - info["start_step"]
        loops = loop_times(Path(run.log_path).read_text(errors="replace"))
        loop_s = sum(lp[0] for lp in loops)
        stats = run.record.get("stats", {})
        # throughput of the time-stepping loop alone (start-up, STL reading and meshing excluded)
        stats.update(liggghts_wall_s=stats.get("liggghts_wall_s", 0.0) + elapsed, dt=info["dt"],
                     steps=stats.get("steps", 0) + steps, loop_time_s=loop_s, ranks=info.get("np") or 1,
                     particle_steps_per_s=info["n_grains"] * steps / loop_s if loop_s > 0 else None)
        run.update(stats=stats)

    def read_results(self, run):
        """Convert the dump files not yet converted into frames (time order), and name VTK files per frame."""
        info = run.record["liggghts"]
        dump_dir = run.local(info["dump_dir"])
        vtk_dir = run.local(info["vtk_dir"])
        pattern = "grains_*.dump" if info["scene"] == "track" else "dump_*.txt"
        files = sorted(dump_dir.glob(pattern), key=_step_of)
        dt = info["dt"]
        # the frames themselves say which dumps are converted (a kill during conversion leaves no other trace)
        done_steps = {int(round(t / dt)) for t in run.times}
        n_grains = info["n_grains"]
        for f in files:
            try:
                step, cols = read_dump(f)
            except (EngineError, ValueError):
                if f == files[-1]:     # the snapshot being written when the run stopped
                    break
                raise
            if step in done_steps:
                # a continuation re-writes the snapshot (and VTK) of its first step, whose frame exists already:
                # drop the duplicate VTK, or name it after the frame if that frame has none yet
                vtu = vtk_dir / f"liggghts_particles_{step}.vtu"
                if vtu.exists():
                    target = vtk_dir / f"particles_{sorted(done_steps).index(step):06d}.vtu"
                    if target.exists():
                        vtu.unlink()
                    else:
                        vtu.rename(target)
                continue
            keep = cols["type"] <= 2          # grains only (the track's chain spheres have their own type)
            ids = cols["id"][keep].astype(np.int64)
            if info["scene"] == "track":
                keep &= cols["id"] <= n_grains
                ids = cols["id"][keep].astype(np.int64)
            x = np.column_stack([cols["x"], cols["y"], cols["z"]])[keep]
            v = np.column_stack([cols["vx"], cols["vy"], cols["vz"]])[keep]
            w = np.column_stack([cols["omegax"], cols["omegay"], cols["omegaz"]])[keep]
            i = run.write_frame(step * dt, x, v, w, (cols["type"][keep] - 1).astype(np.int8), cols["radius"][keep],
                                ids - 1)
            # LIGGGHTS names VTK dumps by time step (window: liggghts_particles_<step>, track deck:
            # particles_<step>); the run directory names them by frame
            for vtu in (vtk_dir / f"liggghts_particles_{step}.vtu", vtk_dir / f"particles_{step}.vtu"):
                target = vtk_dir / f"particles_{i:06d}.vtu"
                if vtu.exists() and vtu != target:
                    vtu.rename(target)
                    break
        if not files:
            raise EngineError(f"LIGGGHTS wrote no dump files in {dump_dir}; see {run.log_path}")
        stats = run.record.get("stats", {})
        stats.update(n_frames=run.n_frames, n_grains=n_grains)
        run.update(stats=stats)

    # ---- continuation
    def extend(self, run, t_dagger, progress=True):
        """Continue a window or track run from its last complete restart file to a longer duration t_dagger
        (t U / Y, from t = 0); granseg.runner.extend owns the record (segment, status).

        Window: writes input/window_continue_<step>.in. Track: renders the track deck into
        input/continue_<step>/ with `restart_from` = dump/track_<step>.restart, so the chain resumes at the pitch
        cycle step / steps_per_pitch where the run stopped (its phase on the loop is kept). Either way the deck is
        run and the new frames are appended. Every path comes from the run directory being extended (a copied run
        never writes into the original). Grain-wall tangential history restarts (meshes are re-read); grain-grain
        history is kept by the restart file.
        """
        info = dict(run.record.get("liggghts") or {})
        if info.get("scene") == "track":
            return self._extend_track(run, t_dagger, info, progress)
        if info.get("scene") != "window":
            raise GransegError(f"{run.path}: not a LIGGGHTS window or track run (no 'liggghts' deck record); "
                               "fix: continue runs written by `granseg run --engine liggghts`")
        restarts = sorted((run.path / "restart").glob("window_*.restart"), key=_step_of)
        if not restarts:
            raise GransegError(f"{run.path}/restart holds no restart file; the run cannot be continued -- fix: "
                               "start a new run with the longer --duration")
        last = _last_complete_restart(run, restarts, run.local(info["dump_dir"]), "dump_*.txt")
        start_step = _step_of(last)
        case = run.case
        from ..geometry import window_scene
        scene = window_scene(case, n_periods=run.scene.get("n_periods"))
        knobs = dict(run.record.get("knobs") or {})
        params = hooke_parameters(case, _contact_knobs(knobs))
        if abs(params.dt - info["dt"]) > 1e-12 * info["dt"]:
            raise GransegError(f"{run.path}: the contact parameters changed since the run started (dt "
                               f"{info['dt']:g} -> {params.dt:g} s); continue with the same granseg version and knobs")
        wk = resolve_window_knobs(knobs)
        wk["_n_grains"] = info["n_grains"]
        duration_s = float(t_dagger) * case.time_scale
        deck, new = render_window_deck(case, scene, None, params, wk, run.input_dir, duration_s,
                                       run.local(info["dump_dir"]), run.local(info["vtk_dir"]),
                                       run.local(info["restart_dir"]), restart_file=last, start_step=start_step)
        new["n_grains"] = info["n_grains"]
        new["contact"] = info.get("contact")
        new["timeout"] = wk["timeout"]
        return self._run_extension(run, new, t_dagger, duration_s, progress)

    def _run_extension(self, run, new, t_dagger, duration_s, progress):
        """Record the continuation deck `new`, run it and append its frames."""
        run.update(liggghts=new, t_dagger=float(t_dagger), duration_s=duration_s)
        self.execute(run, progress=progress)
        self.read_results(run)
        return run

    def _extend_track(self, run, t_dagger, info, progress):
        """Track branch of `extend`: continue from the last dump/track_<step>.restart (always at a pitch end)."""
        lt = _track_module()
        if lt is None:
            raise GransegError("the LIGGGHTS track deck (wrapper/engines/liggghts_track.py) is not available in this "
                               "build, so a track run cannot be continued")
        from ..geometry import track_scene
        from ..initial import State
        dump_dir = run.local(info["dump_dir"])
        restarts = sorted(dump_dir.glob("track_*.restart"), key=_step_of)
        if not restarts:
            raise GransegError(f"{dump_dir} holds no track_<step>.restart file; the run cannot be continued -- fix: "
                               "start a new run with the longer --duration (and knob restart_every_pitches > 0)")
        last = _last_complete_restart(run, restarts, dump_dir, "grains_*.dump")
        case = run.case
        scene = track_scene(case)
        knobs = dict(run.record.get("knobs") or {})
        params = hooke_parameters(case, _contact_knobs(knobs))
        _, dt = lt.pitch_steps(lt.chain_loop(case, scene).tau, params.dt)
        if abs(dt - info["dt"]) > 1e-12 * info["dt"]:
            raise GransegError(f"{run.path}: the contact parameters changed since the run started (dt "
                               f"{info['dt']:g} -> {dt:g} s); continue with the same granseg version and knobs")
        # the initial state fixes the grain ids (atom i + 1 = grain i); positions come from the restart file
        state = State.load(run.input_dir / "initial.npz")
        duration_s = float(t_dagger) * case.time_scale
        step = _step_of(last)
        tk = dict(knobs, duration_s=duration_s, dump_dir=str(dump_dir), restart_from=str(last))
        new = self._render_track(run, case, scene, state, params, tk, resolve_window_knobs(knobs),
                                 run.input_dir / f"continue_{step}")
        new["contact"] = info.get("contact")
        new["timeout"] = resolve_window_knobs(knobs)["timeout"]
        return self._run_extension(run, new, t_dagger, duration_s, progress)


def _step_of(path):
    """Time step in a LIGGGHTS output file name (dump_<step>.txt, window_<step>.restart, ...)."""
    return int(re.findall(r"\d+", path.name)[-1])


def _last_complete_restart(run, restarts, dump_dir, dump_pattern):
    """The newest of `restarts` (sorted by step) known to be written to the end. A run that finished wrote all of
    them; after a kill the newest may be cut short, so only a restart older than the newest dump counts (LIGGGHTS
    writes a step's restart file before it goes on to the next step)."""
    segs = run.record.get("segments") or []
    # during an extension the record says "running": what counts is how the run had ended before it
    ended = segs[-1].get("resumed_from") if segs and segs[-1].get("finished") is None else run.status
    if ended == "complete":
        return restarts[-1]
    newest_dump = max((_step_of(p) for p in dump_dir.glob(dump_pattern)), default=-1)
    done = [p for p in restarts if _step_of(p) < newest_dump]
    if not done:
        raise GransegError(f"{run.path}: the run stopped before any restart file was known to be complete (newest "
                           f"dump at step {newest_dump}, restart files at steps {[_step_of(p) for p in restarts]}) "
                           "-- fix: start a new run with the longer --duration")
    return done[-1]


def _track_module():
    """granseg.engines.liggghts_track (the full-track deck), or None if it cannot be imported: the window scene must
    not depend on it."""
    try:
        from . import liggghts_track
    except Exception:   # noqa: BLE001 -- a broken track module must not stop window runs
        return None
    return liggghts_track


def _contact_knobs(knobs):
    """The contact settings among `knobs` (None values dropped), converted and checked."""
    from ..contact import _SCHEMA
    return _SCHEMA.subset(knobs)
