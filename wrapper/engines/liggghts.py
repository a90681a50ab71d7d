"""LIGGGHTS adapter: the periodic window deck (this module), the full-track deck (granseg.engines.liggghts_track) and
single-impact decks for calibrating the contact parameters against Walton's model, on the engine protocol of
granseg.engines.base (prepare_window / prepare_track -> execute -> collect; prepare_extension; impacts).

Deck rendering, data files, dump parsing and the LIGGGHTS process call are granseg.engines.liggghts_io, shared
with the track deck; the spring-dashpot contact parameters are granseg.engines.hooke.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..cases import SPECIES_KEYS
from ..errors import EngineError, GransegError
from ..geometry import mesh as gmesh
from ..geometry.chain import chain_loop
from ..walton import ROD_KEYS, pair_table, psi1_crossover, walton_psi2
from . import liggghts_track as lt
from .base import Engine, EngineInput, ImpactOutcome, RunStats
from .hooke import CONTACT_SETTINGS, LIGGGHTS_CONTACT_SETTINGS, hooke_parameters, type_index
from .liggghts_io import (DONE_MARKER, SHARED_SETTINGS, base_command, check_binary, contact_context, deck_header,
                          liggghts_version, loop_times, processors_grid, read_dump, read_dump_series, render_template,
                          run_liggghts, step_of, write_data_file)
from .settings import Setting


# ---------------------------------------------------------------- single impacts (calibration)
def impact_collisions(case, pairs, psi1_values, relative=False):
    """The (a, b, psi1) collisions of `pairs` (body keys) at every incidence of `psi1_values`, in that order; with
    `relative` the values are fractions of each pair's Walton crossover psi_c (sticking below 1)."""
    out = []
    for a, b in pairs:
        ip = case.impact(a, b)
        scale = psi1_crossover(ip.e, ip.mu_f, ip.beta0) if relative else 1.0
        out += [(a, b, scale * f) for f in psi1_values]
    return out


def impact_layout(case, params, collisions, speed):
    """Atoms of one impact deck: every collision (a, b, psi1[, direction, position_deg]) of `collisions`
    (`impact_collisions`; direction and position as granseg.engines.base.ImpactSpec, default "curvature", 0) placed
    along z, spaced so none interact; in one deck every b that is a wall is the same wall.

    Deck frame: the crest normal is +y (body 2 below body 1; a rod is LIGGGHTS' `zcylinder` at x = y = 0, a flat
    wall the plane y = 0), the in-plane tangent +x, the axis +z; the first-touch normal n and incoming tangent t
    follow from direction and position (`impact_frame`). Relative contact velocity before impact
    g = -speed n + psi1 speed t [m/s]. The bodies are `gap` = speed tc / 2 apart along n at t = 0 and body 1 starts
    psi1 x gap behind along -t, so that after its tangential drift it first touches on n exactly; otherwise a
    grazing impact on a sphere or rod hits off-centre with a tilted normal. When no impact uses type 1, a resting
    type-1 filler sphere (LIGGGHTS needs one) is put beyond the last impact, clear of every body and wall.
    Returns (atoms, impacts, box, spacing, steps): atoms list of dicts (id, type, x [m], radius [m], density
    [kg/m3], v [m/s]), impacts list of dicts (a, b, psi1, direction, position_deg, id1, id2 or None, gap [m], n, t,
    rod: bool), box [xlo xhi ylo yhi zlo zhi] [m], spacing [m] between impacts along z, steps (run length, 2.5
    longest contact times).
    """
    from .base import impact_frame, ImpactSpec
    sp = {s.name: s for s in case.species}
    rmax = max(s.radius for s in case.species)
    r_rod = 0.5 * case.cell.d
    ex, ey, ez = np.eye(3)
    tcs = []
    for c in collisions:
        i, j = type_index(c[0]) - 1, type_index(c[1]) - 1
        if params.tc[i, j] <= 0:
            raise GransegError(f"no contact parameters for the pair {c[0]}-{c[1]}")
        tcs.append(params.tc[i, j])
    tc_max = max(tcs) if tcs else 0.0
    steps = int(math.ceil(2.5 * tc_max / params.dt))
    # room along z for the tangential travel of the fastest axis-direction impact over the whole run
    psi_max = max((float(c[2]) for c in collisions), default=0.0)
    spacing = 6.0 * rmax + 2.0 * psi_max * speed * steps * params.dt
    atoms, impacts = [], []
    z = 0.0
    for c, tc in zip(collisions, tcs):
        a, b, psi1 = c[0], c[1], float(c[2])
        spec = ImpactSpec(a, b, psi1, direction=c[3] if len(c) > 3 else "curvature",
                          position_deg=float(c[4]) if len(c) > 4 else 0.0)
        n, t = impact_frame(spec, ey, ex, ez)
        i, j = type_index(a) - 1, type_index(b) - 1
        gap = 0.5 * speed * tc        # contact starts half a contact time after t = 0
        g = -speed * n + psi1 * speed * t
        # body 1 drifts psi1 * gap along t relative to body 2 before it touches (time gap / speed)
        back = -psi1 * gap * t + np.array([0.0, 0.0, z])
        s1 = sp[a]
        if b in sp:
            s2 = sp[b]
            m1, m2 = s1.mass, s2.mass
            # centre of mass at rest: v1 - v2 = g
            v1, v2 = g * m2 / (m1 + m2), -g * m1 / (m1 + m2)
            id1, id2 = len(atoms) + 1, len(atoms) + 2
            atoms.append(dict(id=id1, type=i + 1, x=tuple((s1.radius + s2.radius + gap) * n + back), radius=s1.radius,
                              density=s1.density, v=tuple(v1)))
            atoms.append(dict(id=id2, type=j + 1, x=(0.0, 0.0, z), radius=s2.radius, density=s2.density,
                              v=tuple(v2)))
        else:
            surface = r_rod if b in ROD_KEYS else 0.0
            id1, id2 = len(atoms) + 1, None
            # rod: centre on n from the axis; flat wall (position 0, n = +y): above the plane y = 0
            atoms.append(dict(id=id1, type=i + 1, x=tuple((surface + s1.radius + gap) * n + back),
                              radius=s1.radius, density=s1.density, v=tuple(g)))
        impacts.append(dict(a=a, b=b, psi1=psi1, direction=spec.direction, position_deg=spec.position_deg,
                            id1=id1, id2=id2, gap=float(gap), n=n.tolist(), t=t.tolist(),
                            rod=b in ROD_KEYS, surface=(r_rod if b in ROD_KEYS else 0.0)))
        z += spacing
    if not any(a["type"] == 1 for a in atoms):
        # LIGGGHTS needs an atom of type 1 in granular runs: a resting sphere A half a spacing beyond the last
        # impact along z and above the wall (flat plane y = 0 or rod x^2 + y^2 = r_rod^2, both infinite along z), so
        # it touches nothing; centred on the plane it made LIGGGHTS segfault
        sa = sp["A"]
        atoms.append(dict(id=len(atoms) + 1, type=1, x=(0.0, r_rod + sa.radius + 0.5 * spacing, z + 0.5 * spacing),
                          radius=sa.radius, density=sa.density, v=(0.0, 0.0, 0.0)))
        z += spacing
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
    collisions = impact_collisions(case, pairs, psi1_values, relative)
    label = f"psi1 values {list(psi1_values)}"
    return _render_impacts(case, params, collisions, speed, out_dir, wall_key, mesh_rods, n_arc, dump_every, label)


def _render_impacts(case, params, collisions, speed, out_dir, wall_key, mesh_rods, n_arc, dump_every, label):
    """`render_impact_deck` for explicit collisions (a, b, psi1); `label` describes them in the deck header."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atoms, impacts, box, spacing, steps = impact_layout(case, params, collisions, speed)
    pairs = list(dict.fromkeys((c[0], c[1]) for c in collisions))
    wall = None
    if wall_key:
        t = type_index(wall_key)
        if wall_key in ROD_KEYS:
            wall = dict(type=t, key=wall_key, shape=f"rod of diameter d = {case.cell.d:g} m, axis along z at x=y=0",
                        args=f"zcylinder {0.5 * case.cell.d:.10g} 0 0", mesh_file="")
            if mesh_rods:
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
        "impact.j2", **deck_header(case, f"single impacts {', '.join(f'{a}-{b}' for a, b in pairs)}",
                               [f"normal impact speed {speed:.6g} m/s, {label}",
                                f"{steps} steps of dt = {params.dt:.6g} s (2.5 longest contact times)"]),
        contact=contact_context(params), impacts=impacts, atoms=atoms, box=[f"{v:.10g}" for v in box],
        spacing=spacing, skin=0.2 * min(s.radius for s in case.species), wall=wall, steps=steps, dump_file=dump,
        dump_every=int(dump_every) if dump_every else steps)
    deck = out_dir / "impact.in"
    deck.write_text(text)
    return deck, impacts, out_dir / dump


def _separation_normal(p, v, reach, rod):
    """Unit line of centres at the moment a departing body separated: p, v its position and velocity relative to
    body 2 (or the rod axis) at the end [m, m/s], reach = r1 + r2 (or r_rod + r) [m]; rods in the x-y plane. The
    free flight after separation is traced back to |p - v s| = reach. None if it never touched that sphere."""
    if rod:
        p, v = p * np.array([1.0, 1.0, 0.0]), v * np.array([1.0, 1.0, 0.0])
    a, b, c = v @ v, -2.0 * (p @ v), p @ p - reach * reach
    disc = b * b - 4.0 * a * c
    if a <= 0 or disc < 0:
        return None
    s = (-b - math.sqrt(disc)) / (2.0 * a)       # latest time back at which it touched (smaller root)
    q = p - v * max(s, 0.0)
    return q / np.linalg.norm(q)


def measure_impacts(case, impacts, dump_path):
    """Post-impact e, psi2 and beta from the first and last snapshots of an impact dump, along each impact's
    first-touch normal n and incoming tangent t; also along the final normal (the line of centres at separation,
    traced back from the final free flight: e_final, psi2_final) and from the energy balance (e_energy: the e that
    Walton's operator needs to dissipate the measured kinetic energy, translational + rotational, given psi2_final;
    granseg.walton.energy_restitution).

    Relative contact velocity g = v1 - v2 - (r1 w1 + r2 w2) x n (walls: v2 = 0, no r2 term).
    Returns a list of dicts: a, b, psi1, e, psi2, beta (= -psi2/psi1), e_final, psi2_final, e_energy and the Walton
    targets.
    """
    from ..walton import energy_restitution
    snaps = read_dump_series(dump_path)
    (_, first), (_, last) = snaps[0], snaps[-1]
    idx = {int(i): k for k, i in enumerate(last["id"])}

    def body(snap, i):
        k = idx[i]
        return (np.array([snap["x"][k], snap["y"][k], snap["z"][k]]),
                np.array([snap["vx"][k], snap["vy"][k], snap["vz"][k]]),
                np.array([snap["omegax"][k], snap["omegay"][k], snap["omegaz"][k]]),
                float(snap["radius"][k]), float(snap["mass"][k]))

    def state(snap, imp, n):
        """(contact velocity along normal n, relative position, relative velocity, kinetic energy, m*)."""
        x1, v1, w1, r1, m1 = body(snap, imp["id1"])
        if imp["id2"] is not None:
            x2, v2, w2, r2, m2 = body(snap, imp["id2"])
            vc = (m1 * v1 + m2 * v2) / (m1 + m2)
            ek = 0.5 * m1 * (v1 - vc) @ (v1 - vc) + 0.5 * m2 * (v2 - vc) @ (v2 - vc) + 0.2 * (
                m1 * r1 * r1 * w1 @ w1 + m2 * r2 * r2 * w2 @ w2)
            return v1 - v2 - np.cross(r1 * w1 + r2 * w2, n), x1 - x2, v1 - v2, ek, m1 * m2 / (m1 + m2), r1 + r2
        p = x1 - np.array([0.0, 0.0, x1[2]]) if imp["rod"] else x1 * np.array([0.0, 1.0, 0.0])
        ek = 0.5 * m1 * v1 @ v1 + 0.2 * m1 * r1 * r1 * w1 @ w1
        return v1 - np.cross(r1 * w1, n), p, v1, ek, m1, imp["surface"] + r1

    out = []
    for imp in impacts:
        n, t_hat = np.asarray(imp["n"]), np.asarray(imp["t"])
        g0, _, _, ek0, meff, reach = state(first, imp, n)
        g1, p1, v1, ek1, _, _ = state(last, imp, n)
        gn0 = g0 @ n
        e = -(g1 @ n) / gn0
        psi1 = (g0 @ t_hat) / abs(gn0)
        psi2 = (g1 @ t_hat) / abs(gn0)
        # final normal: flat walls keep n; spheres and rods turn it while the bodies slide past each other
        nf = n if (imp["id2"] is None and not imp["rod"]) else _separation_normal(p1, v1, reach, imp["rod"])
        if nf is None:
            e_f = psi2_f = e_en = float("nan")
        else:
            tf = t_hat - (t_hat @ nf) * nf
            tf = tf / np.linalg.norm(tf)
            gf = state(last, imp, nf)[0]
            e_f = float(-(gf @ nf) / gn0)
            psi2_f = float((gf @ tf) / abs(gn0))
            e_en = energy_restitution(psi1, psi2_f, (ek0 - ek1) / (0.5 * meff * gn0 * gn0))
        # the friction impulse from sphere 1's spin change (torque r1 n x F_t; n x t stays fixed while n turns
        # across a rod or sphere): (7/2) J_t / (m* |g_n|) in psi units, Walton's psi1 - psi2
        _, _, wa, r1, m1 = body(first, imp["id1"])
        _, _, wb, _, _ = body(last, imp["id1"])
        j_spin = 3.5 * 0.4 * m1 * r1 * float(np.linalg.norm(wb - wa)) / (meff * abs(gn0))
        ip = case.impact(imp["a"], imp["b"])
        out.append(dict(a=imp["a"], b=imp["b"], psi1=psi1, e=e, psi2=psi2,
                        beta=(-psi2 / psi1) if psi1 else float("nan"), e_final=e_f, psi2_final=psi2_f,
                        e_energy=e_en, impulse_spin=j_spin, e_target=ip.e, mu_f=ip.mu_f, beta0_target=ip.beta0,
                        psi2_walton=float(walton_psi2(psi1, ip.e, ip.mu_f, ip.beta0))))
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
    all_pairs = [(p.a, p.b) for p in pair_table(case)] if pairs is None else list(pairs)
    groups = {}
    for a, b in all_pairs:
        groups.setdefault(_impact_wall(b), []).append((a, b))
    results = []
    for wall_key, grp in groups.items():
        d = Path(workdir) / (wall_key or "spheres")
        deck, impacts, dump = render_impact_deck(case, params, grp, psi1_values, speed, d, wall_key, relative,
                                                 mesh_rods=mesh_rods)
        results += _run_impact_deck(case, deck, impacts, dump)
    return results, params


def _impact_wall(b):
    """The wall of an impact deck for body b: None for a sphere species (one deck holds every sphere pair)."""
    return None if b in SPECIES_KEYS else b


def _run_impact_deck(case, deck, impacts, dump):
    """Run an impact deck in its folder and measure its impacts (`measure_impacts`)."""
    d = Path(deck).parent
    run_liggghts(deck, d, d / "screen.txt", d / "log.lammps", timeout=300)
    return measure_impacts(case, impacts, dump)


# ---------------------------------------------------------------- settings
#: settings of the window deck (this module); with the shared ones (liggghts_io.SHARED_SETTINGS), the track's
#: (liggghts_track.TRACK_SETTINGS) and the contact settings (hooke.CONTACT_SETTINGS) they are the adapter's schema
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
#: every LIGGGHTS setting, each declared once
SETTINGS = [*WINDOW_SETTINGS, *lt.TRACK_ONLY_SETTINGS, *CONTACT_SETTINGS, *LIGGGHTS_CONTACT_SETTINGS]
#: measured speed on one rank (README, Test II window at dt = tc/50): particle-steps per wall second
RATE_PARTICLE_STEPS = 8.0e6


# ---------------------------------------------------------------- the input record
@dataclass
class LiggghtsInput(EngineInput):
    """What `prepare_window` / `prepare_track` (or an extension) rendered, recorded in the run record under
    "liggghts". Paths are as written (absolute; read through run.local, so a copied run reads its own).

    deck: the deck; workdir: LIGGGHTS' working directory (the deck's paths are relative to it); dt [s];
    start_step, end_step: steps of this segment (end_step = steps from t = 0 when it ends); t_start, t_end [s];
    dump_every: steps between frames; dump_dir, dump_glob: the grain dumps; vtk_dir; restart_dir, restart_glob:
    the restart files an extension continues from; n_grains: grains (atoms 1..n_grains; the track's frozen chain
    spheres follow); np: MPI ranks; timeout [s] or None; done_marker: the deck's last screen line; processors:
    the rank grid; box: the simulation box (window) [m]; contact: HookeParams.to_dict(); track: the track deck's
    numbers (liggghts_track.TrackDeckInfo.to_dict()), None for the window."""
    deck: str = ""
    workdir: str = ""
    dt: float = 0.0
    start_step: int = 0
    end_step: int = 0
    t_start: float = 0.0
    t_end: float = 0.0
    dump_every: int = 1
    dump_dir: str = ""
    dump_glob: str = "dump_*.txt"
    vtk_dir: str = ""
    restart_dir: str = ""
    restart_glob: str = "window_*.restart"
    n_grains: int = 0
    np: int = 1
    timeout: float | None = None
    done_marker: str = DONE_MARKER
    processors: list | None = None
    box: list | None = None
    contact: dict | None = None
    track: dict | None = None

    def input_file(self, run):
        """The deck (`granseg deck` names it)."""
        return run.local(self.deck) if self.deck else None


def check_window_knobs(k):
    """Cross-check of the window settings in the resolved settings `k` (each one alone is checked by the schema)."""
    if k["residual_jitter"] > 0 and not np.linalg.norm(k["residual_jitter_dir"]) > 0:
        raise GransegError("setting 'residual_jitter_dir' must be a non-zero vector when residual_jitter > 0; "
                           "fix: e.g. --set residual_jitter_dir='0 1 0'")


def check_gravity(case, knobs, duration_s, scene_kind="window"):
    """A case's [gravity] history and the constant knobs residual_accel / residual_jitter are not combined (which
    was meant is not ours to guess): both at once are refused. On the track a parabola's fluctuations are formulas
    of t that go on after the history's last knot, where its table (the reference DEM's) stays constant: a track run
    past the end is refused so both engines see the same g(t) (the window follows the table itself)."""
    h = case.gravity
    if h is None:
        return
    if np.any(knobs["residual_accel"]) or knobs["residual_jitter"] > 0:
        raise GransegError(f"settings residual_accel / residual_jitter and the case's [gravity] ({h.model}) both "
                           "set gravity; fix: drop the residual_* settings or the case's [gravity] table")
    if scene_kind == "track" and h.waves is not None and duration_s > h.end * (1 + 1e-9):
        raise GransegError(f"the run ({duration_s:g} s) goes past the end of the case's [gravity] history "
                           f"({h.end:g} s); fix: raise [gravity] duration to at least {duration_s:g} s")


def gravity_context(case, dt, group, steps=None):
    """Context of the decks' gravity block (templates/liggghts/_gravity.j2) for the case's history at step dt [s];
    steps (start, end): in run segments (the window deck)."""
    from ..cases.gravity import liggghts_context
    return liggghts_context(case.gravity, dt, group, steps)


# ---------------------------------------------------------------- periodic window
def _write_window_data(path, box, state, case):
    """The window's data file (liggghts_io.write_data_file) from a State: grain i is atom i + 1 of type
    species + 1. box: 6 bounds [m]."""
    n = len(state.x)
    sp = np.asarray(state.species, int)
    grains = {"id": np.arange(1, n + 1), "type": sp + 1, "diameter": 2 * np.asarray(state.radius, float),
              "density": np.array([s.density for s in case.species])[sp], "x": np.asarray(state.x, float),
              "v": np.asarray(state.v, float), "omega": np.asarray(state.omega, float)}
    write_data_file(path, f"granseg {case.name}: {n} grains (SI units), written from input/initial.npz", box, [grains])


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
                       restart_file=None, start_step=0, n_grains=None):
    """Render the periodic-window deck and its inputs (data file, STL meshes) into out_dir.

    case: Case; scene: WindowScene; state: initial State in window coordinates (ignored when restart_file is given);
    params: hooke.HookeParams; knobs: every setting, resolved (LiggghtsEngine.resolve_knobs); duration_s: simulated
    time to reach [s] (absolute, from t = 0); dump_dir, vtk_dir, restart_dir: output folders; restart_file/start_step:
    continue from a restart (then n_grains, the run's grain count, is required).
    Returns (deck path, LiggghtsInput with every derived number).
    """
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
        _write_window_data(data_file, box, state, case)
        n_grains = len(state.x)
        data_note = f"{data_file.name} (written from the run's initial state)"
    else:
        n_grains = int(n_grains)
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
        **deck_header(case, "periodic window", [scene.notes] if getattr(scene, "notes", "") else []),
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
        **gravity_context(case, dt, "all", (start_step, end_step)),
        thermo_every=thermo_every, chain_moving=knobs["window_chain"] == "moving", dump_dir=str(dump_dir),
        vtk_dir=str(vtk_dir), restart_dir=str(restart_dir))
    deck = out_dir / ("window.in" if restart_file is None else f"window_continue_{start_step}.in")
    deck.write_text(render_template("window.j2", **ctx))
    inp = LiggghtsInput(deck=str(deck), workdir=str(out_dir), dt=dt, start_step=start_step, end_step=end_step,
                        t_start=t_start, t_end=end_step * dt, dump_every=dump_every, dump_dir=str(dump_dir),
                        dump_glob="dump_*.txt", vtk_dir=str(vtk_dir), restart_dir=str(restart_dir),
                        restart_glob="window_*.restart", n_grains=n_grains, np=knobs["np"], timeout=knobs["timeout"],
                        processors=list(procs), box=list(box), contact=params.to_dict())
    return deck, inp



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
    command_env = "GRANSEG_LIGGGHTS_COMMAND"
    default_command = "liggghts"
    install_hint = "`apt-get install liggghts` (Debian/Ubuntu package; LIGGGHTS-PUBLIC 3.8)"
    settings = SETTINGS
    Input = LiggghtsInput

    def check_available(self):
        check_binary(base_command())

    def check_knobs(self, k):
        """Cross-checks of settings that involve several of them (each one alone is checked by the schema)."""
        check_window_knobs(k)

    def scene_knobs(self, kind):
        """The whole track (~27 000 grains) runs on two MPI ranks where the machine has them (1.9x faster, README)."""
        import os
        return {"np": min(2, os.cpu_count() or 1)} if kind == "track" else {}

    def estimate(self, case, scene, n_spheres, duration_s, knobs):
        """Frames, output bytes, memory and wall time of a run before it starts. Sizes measured on a Test II
        window (708 spheres) per frame: dump 99 B/sphere + frame file 92 B/sphere; per VTK dump 225 B/sphere + 34 kB
        of meshes; per restart 330 B/sphere. Time from the measured rate (RATE_PARTICLE_STEPS on one rank, 1.92x on
        two) at the contact model's dt (granseg.engines.hooke.hooke_parameters, which also checks the contact
        settings against the case now). Memory: about 2 kB/sphere plus 0.3 GB for granseg itself (not measured per
        sphere)."""
        check_gravity(case, knobs, duration_s, getattr(scene, "kind", "window"))
        dt = hooke_parameters(case, knobs).dt
        interval = knobs["output_interval"] or knobs["output_dtdagger"] * case.time_scale
        n_frames = int(math.floor(duration_s / interval * (1 + 1e-12))) + 2
        n_vtk = n_frames // knobs["vtk_every_frames"] + 1 if knobs["vtk"] else 0
        n_restart = n_frames // knobs["restart_every_frames"] + 1
        out = n_frames * (191.0 * n_spheres + 2000) + n_vtk * (225.0 * n_spheres + 34e3) + n_restart * 330.0 * n_spheres
        ranks = max(1, int(knobs.get("np") or 1))
        speedup = 1.0 if ranks == 1 else 0.96 * ranks
        time_s = n_spheres * duration_s / dt / (RATE_PARTICLE_STEPS * speedup)
        knob = "output_interval" if knobs["output_interval"] else "output_dtdagger"
        return dict(n_frames=n_frames, output_bytes=out, output_knob=knob, mem_bytes=0.3e9 + 2e3 * n_spheres,
                    time_s=time_s, dt_s=dt)

    def version(self):
        return liggghts_version()

    # ---- prepare: one method per scene
    def prepare_window(self, run, job):
        """Render the window deck for `job` into run.input_dir (dumps to dump/, restart files to restart/)."""
        params = hooke_parameters(job.case, job.knobs)
        _, inp = render_window_deck(job.case, job.scene, job.state, params, job.knobs, run.input_dir, job.duration_s,
                                    run.path / "dump", run.vtk_dir, run.path / "restart")
        return inp

    def prepare_track(self, run, job):
        """Render the full-track deck for `job` into run.input_dir (dumps and restart files to dump/)."""
        params = hooke_parameters(job.case, job.knobs)
        return self._track_input(run, job.case, job.scene, job.state, params, job.knobs, job.duration_s,
                                 run.input_dir)

    def _track_input(self, run, case, scene, state, params, knobs, duration_s, out_dir, restart_from=None):
        """Render the track deck (liggghts_track.render_track_deck) into out_dir, LIGGGHTS' working directory, and
        return its LiggghtsInput (steps, times [s], folders)."""
        dump_dir = run.path / "dump"
        tk = dict(knobs, duration_s=duration_s, dump_dir=str(dump_dir), vtk_dir=str(run.vtk_dir),
                  restart_from=restart_from)
        if knobs["np"] > 1 and not tk.get("processors"):
            tk["processors"] = list(processors_grid(knobs["np"], (2 * case.cell.L, case.cell.L, case.cell.Z),
                                                    prefer=(0, 1, 2)))
        deck = lt.render_track_deck(case, scene, state, params, tk, out_dir)
        ti = lt.track_deck_info(out_dir)
        spp, c0, nc = ti["steps_per_pitch"], ti["start_cycle"], ti["n_cycles"]
        return LiggghtsInput(deck=str(deck), workdir=str(Path(out_dir).resolve()), dt=ti["dt"], start_step=spp * c0,
                             end_step=spp * (c0 + nc), t_start=ti["dt"] * spp * c0, t_end=ti["dt"] * spp * (c0 + nc),
                             dump_every=ti["dump_every"], dump_dir=str(dump_dir), dump_glob="grains_*.dump",
                             vtk_dir=str(run.vtk_dir), restart_dir=str(dump_dir), restart_glob="track_*.restart",
                             n_grains=ti["n_grains"], np=knobs["np"], timeout=knobs["timeout"],
                             done_marker="granseg: track run complete", processors=tk.get("processors"),
                             contact=params.to_dict(), track=ti)

    # ---- execute and collect
    def execute(self, run, inp, progress=True):
        """Run the deck of `inp`; the engine's screen output goes to run.log_path (log.txt). On a failure, a kill
        or an interrupt the dumps written so far are converted first, so finished frames stay readable."""
        case = run.case
        bar = _Progress(progress, inp.dt, case.time_scale, inp.t_start, inp.t_end, case.U)
        self._elapsed_s = None
        try:
            # the deck's paths are relative to its folder (input/, or input/continue_<step>/ for a track extension)
            self._elapsed_s = run_liggghts(run.local(inp.deck), run.local(inp.workdir), run.log_path,
                                           run.path / "liggghts.log", np_ranks=inp.np, timeout=inp.timeout,
                                           on_line=bar, done_marker=inp.done_marker)
        except BaseException:
            bar.close()
            try:
                self._convert_dumps(run, inp)
            except Exception:   # noqa: BLE001 -- the original error is the one to report
                pass
            raise
        finally:
            bar.close()

    def collect(self, run, inp):
        """Convert the new dumps into frames and return the run's statistics: steps from t = 0, LIGGGHTS' wall
        time summed over segments [s], and the loop throughput of this segment (start-up, STL reading and
        meshing excluded)."""
        self._convert_dumps(run, inp)
        before = run.record.get("stats") or {}
        elapsed = getattr(self, "_elapsed_s", None) or 0.0
        wall = before.get("liggghts_wall_s", 0.0) + elapsed
        steps = inp.end_step - inp.start_step
        loop_s = sum(lp[0] for lp in loop_times(Path(run.log_path).read_text(errors="replace")))
        extra = dict(liggghts_wall_s=wall, dt=inp.dt, loop_time_s=loop_s, ranks=inp.np or 1,
                     particle_steps_per_s=inp.n_grains * steps / loop_s if loop_s > 0 else None,
                     n_grains=inp.n_grains)
        return RunStats(steps=inp.end_step, engine_wall_s=wall, n_frames=run.n_frames, n_spheres=inp.n_grains,
                        extra=extra)

    def _convert_dumps(self, run, inp):
        """Convert the dump files not yet converted into frames (time order), and name VTK files per frame."""
        dump_dir = run.local(inp.dump_dir)
        vtk_dir = run.local(inp.vtk_dir)
        files = sorted(dump_dir.glob(inp.dump_glob), key=step_of)
        dt = inp.dt
        # the frames themselves say which dumps are converted (a kill during conversion leaves no other trace)
        done_steps = {int(round(t / dt)) for t in run.times}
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
            # grains only: the track's frozen chain spheres have their own type and ids after the grains'
            keep = (cols["type"] <= 2) & (cols["id"] <= inp.n_grains)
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

    # ---- continuation
    def _restarts(self, run, inp):
        """The run's restart files, by step."""
        return sorted(run.local(inp.restart_dir).glob(inp.restart_glob), key=step_of)

    def can_extend(self, run):
        """True if `prepare_extension` finds a complete restart file to continue `run` from (the CLI's advice after
        an interrupt must be true)."""
        try:
            inp = self.input_of(run)
            restarts = self._restarts(run, inp)
            return bool(restarts) and bool(_last_complete_restart(run, restarts, run.local(inp.dump_dir),
                                                                  inp.dump_glob))
        except GransegError:
            return False

    def prepare_extension(self, run, inp, t_dagger):
        """The deck continuing a window or track run from its last complete restart file to the longer total
        duration t_dagger (t U / Y, from t = 0); granseg.runner.extend owns the record (segment, status).

        Window: writes input/window_continue_<step>.in. Track: renders the track deck into input/continue_<step>/
        with `restart_from` = dump/track_<step>.restart, so the chain resumes at the pitch cycle step /
        steps_per_pitch where the run stopped (its phase on the loop is kept). Every path comes from the run
        directory being extended (a copied run never writes into the original). Grain-wall tangential history
        restarts (meshes are re-read); grain-grain history is kept by the restart file. The scene and settings are
        the run's own (run.scene, the recorded settings), the contact parameters are recomputed and must give the
        recorded dt."""
        restarts = self._restarts(run, inp)
        if not restarts:
            raise GransegError(f"{run.local(inp.restart_dir)} holds no restart file; the run cannot be continued -- "
                               "fix: start a new run with the longer --duration")
        last = _last_complete_restart(run, restarts, run.local(inp.dump_dir), inp.dump_glob)
        case = run.case
        scene = run.scene
        # the settings the run was made with (recorded resolved; checked again against the schema)
        knobs = self.resolve_knobs(run.record.get("knobs"))
        params = hooke_parameters(case, knobs)
        duration_s = float(t_dagger) * case.time_scale
        # one continuation per scene, as prepare_<kind> (the scene support was checked when the run was prepared)
        new = getattr(self, f"_extend_{scene.kind}")(run, inp, case, scene, params, knobs, duration_s, last)
        # the run's target duration is the extension's (the segment, begun by runner.extend, records it too)
        run.update(t_dagger=float(t_dagger), duration_s=duration_s)
        return new.replace(contact=inp.contact)

    @staticmethod
    def _check_dt(run, inp, dt):
        """Refuse to continue with another time step than the run's (checked before anything is written)."""
        if abs(dt - inp.dt) > 1e-12 * inp.dt:
            raise GransegError(f"{run.path}: the contact parameters changed since the run started (dt "
                               f"{inp.dt:g} -> {dt:g} s); continue with the same granseg version and knobs")

    def _extend_window(self, run, inp, case, scene, params, knobs, duration_s, last):
        self._check_dt(run, inp, params.dt)
        _, new = render_window_deck(case, scene, None, params, knobs, run.input_dir, duration_s,
                                    run.local(inp.dump_dir), run.local(inp.vtk_dir), run.local(inp.restart_dir),
                                    restart_file=last, start_step=step_of(last), n_grains=inp.n_grains)
        return new

    def _extend_track(self, run, inp, case, scene, params, knobs, duration_s, last):
        self._check_dt(run, inp, lt.pitch_steps(chain_loop(case, scene).tau, params.dt)[1])
        # the initial state fixes the grain ids (atom i + 1 = grain i); positions come from the restart file
        from ..initial import State
        state = State.load(run.input_dir / "initial.npz")
        return self._track_input(run, case, scene, state, params, knobs, duration_s,
                                 run.input_dir / f"continue_{step_of(last)}", restart_from=str(last))

    # ---- single impacts
    def impacts(self, case, specs, workdir, knobs=None):
        """Single impacts (granseg.engines.base.ImpactSpec: absolute psi1, speed None = the contact model's
        reference speed) in real LIGGGHTS runs: one deck per wall and speed (every sphere pair in one), in
        workdir/<wall or spheres>[_<k>]. Each spec's direction and position_deg set the first-touch normal and the
        incoming tangent (`impact_layout`; rods are LIGGGHTS' exact `zcylinder`, fixed: the chain's motion is a
        Galilean shift of a single impact). Returns one ImpactOutcome per spec, in order; extra holds the measured
        incidence psi1, beta, Walton's psi2 and the final-normal and energy-balance measures e_final, psi2_final,
        e_energy (`measure_impacts`)."""
        params = hooke_parameters(case, knobs)
        groups = {}
        for n, s in enumerate(specs):
            speed = params.v_ref if s.speed is None else float(s.speed)
            groups.setdefault((_impact_wall(s.b), speed), []).append(n)
        out = [None] * len(specs)
        several_speeds = len({v for _, v in groups}) > 1
        for k, ((wall, speed), idx) in enumerate(groups.items()):
            name = (wall or "spheres") + (f"_speed{k}" if several_speeds else "")
            collisions = [(specs[n].a, specs[n].b, float(specs[n].psi1), specs[n].direction,
                           float(specs[n].position_deg)) for n in idx]
            label = f"{len(collisions)} collisions at given psi1"
            deck, imps, dump = _render_impacts(case, params, collisions, speed, Path(workdir) / name, wall, False, 8,
                                               None, label)
            for n, r in zip(idx, _run_impact_deck(case, deck, imps, dump)):
                out[n] = ImpactOutcome(spec=specs[n], e=float(r["e"]), psi2=float(r["psi2"]),
                                       extra={k_: r[k_] for k_ in ("psi1", "beta", "psi2_walton", "e_final",
                                                                   "psi2_final", "e_energy", "impulse_spin")})
        return out


def _last_complete_restart(run, restarts, dump_dir, dump_pattern):
    """The newest of `restarts` (sorted by step) known to be written to the end. A run that finished wrote all of
    them; after a kill the newest may be cut short, so only a restart older than the newest dump counts (LIGGGHTS
    writes a step's restart file before it goes on to the next step)."""
    segs = run.record.get("segments") or []
    # during an extension the record says "running": what counts is how the run had ended before it
    ended = segs[-1].get("resumed_from") if segs and segs[-1].get("finished") is None else run.status
    if ended == "complete":
        return restarts[-1]
    newest_dump = max((step_of(p) for p in dump_dir.glob(dump_pattern)), default=-1)
    done = [p for p in restarts if step_of(p) < newest_dump]
    if not done:
        raise GransegError(f"{run.path}: the run stopped before any restart file was known to be complete (newest "
                           f"dump at step {newest_dump}, restart files at steps {[step_of(p) for p in restarts]}) "
                           "-- fix: start a new run with the longer --duration")
    return done[-1]
