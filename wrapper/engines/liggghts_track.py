"""LIGGGHTS deck of the full race track with the chain moving around the closed loop.

No LIGGGHTS mover follows a closed path, so the chain is split into four sections -- lower straight (moving +x),
right arc (about the sprocket axis (L, 0)), upper straight (moving -x) and left arc (about (0, 0)) -- each under a
plain rigid mover, and the assignment of rods to sections is renewed every pitch time tau = p / U (engine_facts.md,
"LIGGGHTS: geometry and motion"). Because the loop perimeter is a whole number n of pitches (the geometry adjusts
the chain radius Rc) and tau / dt is an integer, after one tau every rod sits exactly where its neighbour sat, so a
renewal is exact. A rod belongs, for a pitch, to the section that holds its position half a pitch later: only the
"junction" rods, which cross a section boundary during that pitch, leave the exact path, by at most about
(p/2)^2 / (2 Rc) (about 20 um for p = 3.2 mm, Rc = 62 mm), and are snapped back at the next renewal.

Chain designs (knob ``chain``):

* ``"spheres"`` (default): every rod is a column of frozen spheres of diameter d on the rod axis (centre spacing
  ``sphere_spacing`` x d), in the chain atom type, excluded from the neighbour list among themselves, with a huge
  density so a grain-rod contact acts as a wall contact, and not time-integrated. Each section group is driven by
  ``fix move linear`` / ``fix move rotate``; every tau the groups are rebuilt from atom ids and the cycle number and
  every rod is snapped to its exact path position with ``set``. Atom identities never change, so every contact
  history survives. Side effect: ridges along z (`sphere_column_ridge`; 25 um and 0.125 rad at spacing d/4 for r = 1.6 mm).
* ``"sections"``: four STL section meshes (exact hemi-cylinder rods) under ``fix move/mesh linear`` / ``rotate``;
  every tau the movers, the wall fix and the section meshes are unfixed and re-created at their start positions
  (``run N post no``; ``pre no post no`` segfaults in FixMoveMesh). Each renewal loses every particle-mesh tangential
  history, the static walls included (they share the one mesh wall fix).
* ``"static"``: the whole chain as one static STL mesh. It does not drive the bed; it is the cost baseline of the
  benchmark (benchmarks/bench_track_chain.py).

Atom/wall types follow `granseg.engines.hooke.TYPE_KEYS` (1 A, 2 B, 3 bumps, 4 chain, 5 camera side z = +Z/2,
6 far side z = -Z/2). The flat side walls are primitive planes. The outer boundary is one static mesh (`track_meshes`
"stationary": rods with the spacing schedule, curves included, and the base strips between them, type bumps). The
chain's base loop at radius Rc is added (far-side material, ASSUMPTION) only if a grain fits between two chain rods
(`base_reachable`); with d = 3.2 mm rods and s_chain = 0 it cannot, and leaving it out matters: a static mesh under
the frozen chain spheres makes LIGGGHTS' mesh neighbour list cost ~15x the grains' own work.

The loop itself (ChainLoop: rod positions, sections, slots) is pure geometry in granseg.geometry.chain; the
deck IO shared with the window (templates, data file, dumps, process call) is granseg.engines.liggghts_io.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import GransegError
from ..geometry import mesh as gmesh
from ..geometry.chain import ChainLoop, base_reachable, chain_loop, sphere_column_ridge
from ..geometry.loop import loop_frame, spine_distance
from .hooke import TYPE_KEYS, hooke_parameters, type_index
from .liggghts_io import (SHARED_SETTINGS, contact_context, deck_header, read_dump, render_template,
                          write_data_file)
from .settings import Schema, Setting

__all__ = [
    "CHAIN_DESIGNS", "TRACK_SETTINGS", "pitch_steps", "resolve_track_knobs", "render_track_deck", "TrackDeckInfo",
    "track_deck_info", "chain_snapshots",
]

CHAIN_DESIGNS = ("spheres", "sections", "static")

#: settings only the track deck reads; with the shared ones (liggghts_io.SHARED_SETTINGS) they make TRACK_SETTINGS
TRACK_ONLY_SETTINGS = [
    Setting("chain", "choice", "spheres",
            "chain design: spheres | sections | static (cost baseline, does not move)", choices=CHAIN_DESIGNS),
    Setting("sphere_spacing", "float", 0.25,
            "centre spacing of the frozen spheres of a rod column, in rod diameters d (ridges grow as spacing^2)",
            gt=0, le=0.5),
    Setting("chain_dump_interval", "float", None, "time between chain-position dumps; default output_interval",
            "s", gt=0, optional=True),
    Setting("lost", "choice", "error", "what LIGGGHTS does with a grain that leaves the box: error | warn",
            choices=("error", "warn")),
    Setting("thermo_every", "int", 1000, "thermo output every this many steps", ge=1),
    Setting("restart_every_pitches", "int", 200, "restart file every this many pitch times (0: only at the end)",
            ge=0),
    Setting("restart_from", "text", None, "restart file track_<step>.restart to continue from (written by this "
            "deck)", optional=True),
]
TRACK_SETTINGS = [*SHARED_SETTINGS, *TRACK_ONLY_SETTINGS]
_TRACK_SCHEMA = Schema("liggghts", TRACK_SETTINGS)

# LIGGGHTS types (1-based, granseg.engines.hooke.TYPE_KEYS)
T_A, T_B, T_BUMPS, T_CHAIN, T_CAMERA, T_FAR = (type_index(k) for k in TYPE_KEYS)
CHAIN_DENSITY = 1.0e12   # kg/m^3: a frozen chain sphere outweighs a grain by ~1e12, so meff = m_grain (wall-like)


def pitch_steps(tau, dt_max, multiple=20):
    """Whole number of steps per pitch time: returns (N, dt) with N the smallest multiple of `multiple` with
    N >= tau / dt_max, and dt = tau / N [s]. N a multiple of 20 puts halves, quarters, fifths and tenths of a pitch
    on whole steps (exact output times); it lowers dt by less than 20 / N (0.16 % at the default dt)."""
    if not dt_max > 0:
        raise GransegError(f"time step must be positive, got {dt_max}; fix: check the contact knobs "
                           "(steps_per_contact, overlap_fraction)")
    n = int(multiple * math.ceil(tau / dt_max / multiple - 1e-9))
    return n, tau / n


def _every(interval, dt, steps_per_pitch):
    """Output period in steps for a requested interval [s]: a whole fraction of the pitch when the interval is
    within 1 % of one (so outputs fall on the renewals), else the nearest whole number of steps."""
    k = steps_per_pitch * dt / interval
    kr = max(1, int(round(k)))
    if abs(k - kr) < 0.01 * kr and steps_per_pitch % kr == 0:
        return steps_per_pitch // kr
    return max(1, int(round(interval / dt)))


def resolve_track_knobs(knobs=None):
    """Every track setting: its declared default (TRACK_SETTINGS) or its value among `knobs` (other keys are left
    for other layers), checked. The adapter passes settings it resolved already; tests and benchmarks may pass a
    few."""
    return _TRACK_SCHEMA.resolve(_TRACK_SCHEMA.subset(knobs))


# ---------------------------------------------------------------- rendering
@dataclass
class TrackDeckInfo:
    """What `render_track_deck` derived, recorded by the adapter (`to_dict`) and used by tests/benchmarks.

    dt [s]; steps_per_pitch; n_cycles, start_cycle; n_grains; n_chain_atoms; spheres_per_rod; chain_id0 (LIGGGHTS id
    of the first chain sphere); dump_dir; deck (path); loop (ChainLoop); R_nominal [m]; ridge [m]; meshes (names)."""
    deck: Path
    dump_dir: Path
    loop: ChainLoop
    chain: str
    dt: float
    steps_per_pitch: int
    n_cycles: int
    start_cycle: int
    n_grains: int
    n_chain_atoms: int
    spheres_per_rod: int
    chain_id0: int
    dump_every: int
    chain_dump_every: int
    R_nominal: float
    ridge: float
    meshes: list

    def to_dict(self):
        lp = self.loop
        return {"deck": str(self.deck), "dump_dir": str(self.dump_dir), "chain": self.chain, "dt": self.dt,
                "steps_per_pitch": self.steps_per_pitch, "tau": lp.tau, "n_cycles": self.n_cycles,
                "start_cycle": self.start_cycle, "n_grains": self.n_grains, "n_chain_atoms": self.n_chain_atoms,
                "spheres_per_rod": self.spheres_per_rod, "chain_id0": self.chain_id0, "dump_every": self.dump_every,
                "chain_dump_every": self.chain_dump_every, "Rc": lp.Rc, "R_nominal": self.R_nominal,
                "Rc_change": lp.Rc - self.R_nominal, "n_rods": lp.n_rods, "pitch": lp.pitch,
                "ridge": self.ridge, "meshes": list(self.meshes)}


def _check_state(case, scene, state):
    x = np.asarray(state.x, float)
    n = len(x)
    if n == 0:
        raise GransegError("initial state has no grains; fix: build it with granseg.initial.make_initial_state")
    for name in ("v", "omega"):
        a = np.asarray(getattr(state, name), float)
        if a.shape != (n, 3):
            raise GransegError(f"initial state field '{name}' has shape {a.shape}, expected ({n}, 3)")
    sp = np.asarray(state.species)
    if sp.shape != (n,) or not np.isin(sp, (0, 1)).all():
        raise GransegError("initial state 'species' must be 0 (A) or 1 (B) for every grain")
    if not np.isfinite(x).all():
        raise GransegError("initial state has non-finite positions; fix: regenerate it")
    half = 0.5 * scene.Z
    rad = np.asarray(state.radius, float)
    if np.any(np.abs(x[:, 2]) + rad > half * (1 + 1e-9)):
        raise GransegError("initial state has grains crossing the side walls z = +-Z/2; fix: regenerate it "
                           "for this track scene")
    # grain centres must lie between the chain loop and the stationary loop (distance from the sprocket spine)
    rho, _ = spine_distance(x[:, :2], scene.L)
    if np.any(rho < scene.Rc) or np.any(rho > scene.Rc + scene.Y):
        raise GransegError("initial state has grains outside the track channel (between the chain loop at Rc and "
                           "the stationary loop at Rc + Y); fix: generate it for the track scene "
                           "(make_initial_state(case, track_scene(case)))")
    return x, rad, sp


def _outer_boundary(scene, n_arc, max_edge=4e-3):
    """Outer stationary boundary (V, F): the rods' half tubes (`mesh.rods_mesh`) plus the base loop of radius
    Rc + Y through their axes (tiles no longer than max_edge [m] along the loop), normals towards the grains."""
    sxy, stg, snm, _ = scene.stationary_frames()
    rods = gmesh.rods_mesh(sxy, stg, snm, scene.d, scene.Z, n_arc=n_arc)
    R = scene.Rc + scene.Y
    seg = [scene.L, math.pi * R, scene.L, math.pi * R]
    s, s0 = [], 0.0
    for length in seg:
        n = max(1, int(math.ceil(length / max_edge - 1e-9)))
        s.append(s0 + np.arange(n) * length / n)
        s0 += length
    base = loop_frame(np.concatenate(s), scene.L, R)[0]
    wall = gmesh.extrude(base, -0.5 * scene.Z, 0.5 * scene.Z, 1, closed=True, flip=True)   # grains inside the loop
    return gmesh.merge(rods, wall)


def _processors(p):
    """`processors` grid as 'Px Py Pz' (from a list/tuple or a string), or '' for LIGGGHTS' own choice."""
    if not p:
        return ""
    return " ".join(str(int(v)) for v in (p.split() if isinstance(p, str) else p))


def _gravity_context(case, dt):
    """The case's gravity history for the grains (templates/liggghts/_gravity.j2)."""
    from ..cases.gravity import liggghts_context
    return liggghts_context(case.gravity, dt, "grains")


def render_track_deck(case, scene, state, params, knobs, out_dir):
    """Render the full-track LIGGGHTS deck and its inputs into `out_dir`; return the deck path.

    case: granseg.cases.Case; scene: granseg.geometry.TrackScene; state: granseg.initial.State in track coordinates
    (x, v, omega (N, 3) [m, m/s, rad/s], species (N,), radius (N,) [m]); params: granseg.engines.hooke.HookeParams
    (None: computed from the case and the contact knobs); knobs: track settings (TRACK_SETTINGS) plus ``duration_s``
    (simulated time [s] from t = 0, rounded up to whole pitch times; default t_dagger Y / U). With knob ``restart_from`` (a
    dump/track_<step>.restart file of an earlier run with the same settings) the deck continues that run from its
    pitch cycle to ``duration_s`` (pass the run's initial state again: it fixes the atom ids); restart files are
    written every ``restart_every_pitches`` pitches and at the end. Writes track.in, track.data, meshes/*.stl, with
    every path relative to out_dir: run LIGGGHTS with out_dir as the working directory. The deck's dumps go to
    ``knobs['dump_dir']`` (default: a ``dump`` folder beside an ``input`` folder, else inside out_dir), its VTK files
    to ``knobs['vtk_dir']`` (default: ``vtk`` beside ``input``, else inside out_dir).
    Grain i of the state is LIGGGHTS atom i + 1. The derived numbers are returned by `track_deck_info(out_dir)`.
    """
    knobs = dict(knobs or {})
    k = resolve_track_knobs(knobs)
    if getattr(scene, "kind", None) != "track":
        raise GransegError(f"render_track_deck needs a track scene, got {getattr(scene, 'kind', scene)!r}; "
                           "fix: pass granseg.geometry.track_scene(case)")
    loop = chain_loop(case, scene)
    if params is None:
        params = hooke_parameters(case, knobs)
    steps_per_pitch, dt = pitch_steps(loop.tau, params.dt)
    duration = knobs.get("duration_s")
    duration = case.t_dagger * case.time_scale if duration is None else float(duration)
    if not duration > 0:
        raise GransegError(f"track run duration must be positive, got {duration} s; fix: --duration TDAGGER > 0")
    start_cycle = int(knobs.get("start_cycle") or 0)
    restart_from = k["restart_from"]
    if restart_from:
        restart_from = Path(restart_from).resolve()
        m_ = re.fullmatch(r"track_(\d+)\.restart", restart_from.name)
        if not restart_from.is_file() or not m_:
            raise GransegError(f"knob 'restart_from' = {k['restart_from']!r}: not a track restart file "
                               "(dump/track_<step>.restart written by a track deck); fix: give one of those")
        step0 = int(m_.group(1))
        if step0 % steps_per_pitch:
            raise GransegError(f"restart file {restart_from.name} is at step {step0}, not at the end of a pitch of "
                               f"{steps_per_pitch} steps: it was written with other contact settings (dt); fix: "
                               "continue with the knobs of the original run")
        start_cycle = step0 // steps_per_pitch
    total_cycles = max(1, int(math.ceil(duration / loop.tau - 1e-9)))
    n_cycles = total_cycles - start_cycle if restart_from else total_cycles
    if n_cycles < 1:
        raise GransegError(f"the run already covers {start_cycle} pitch times ({start_cycle * loop.tau:.6g} s) >= the "
                           f"requested duration {duration:.6g} s; fix: ask for a longer duration")

    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    mesh_dir = out_dir / "meshes"
    mesh_dir.mkdir(exist_ok=True)
    dump_dir = knobs.get("dump_dir")
    dump_dir = Path(dump_dir) if dump_dir else (out_dir.parent / "dump" if out_dir.name == "input"
                                               else out_dir / "dump")
    dump_dir = dump_dir.resolve()
    dump_dir.mkdir(parents=True, exist_ok=True)
    if k["vtk"]:
        vtk_dir = knobs.get("vtk_dir")
        vtk_dir = Path(vtk_dir) if vtk_dir else (out_dir.parent / "vtk" if out_dir.name == "input" else out_dir / "vtk")
        vtk_dir = vtk_dir.resolve()
        vtk_dir.mkdir(parents=True, exist_ok=True)
    else:
        vtk_dir = None

    def rel(path):
        # every path in the deck is relative to its folder: LIGGGHTS runs there (the adapter's workdir), and a
        # rendered run folder can be copied to a cluster as it is
        return os.path.relpath(Path(path).resolve(), out_dir)

    # ---- grains
    x, rad, sp = _check_state(case, scene, state)
    n_grains = len(x)
    dens = np.array([case.species[0].density, case.species[1].density])[sp]
    grains = {"id": np.arange(1, n_grains + 1), "type": np.where(sp == 0, T_A, T_B), "diameter": 2 * rad,
              "density": dens, "x": x, "v": np.asarray(state.v, float), "omega": np.asarray(state.omega, float)}

    # ---- chain spheres (design "spheres"): rod k, sphere j is atom chain_id0 + k m + j
    d, Z = scene.d, scene.Z
    chain_id0 = n_grains + 1
    if k["chain"] == "spheres":
        m = int(math.ceil(Z / (k["sphere_spacing"] * d) - 1e-9)) + 1
        dz = Z / (m - 1)
        zs = -0.5 * Z + dz * np.arange(m)
        xy = loop.positions(start_cycle * loop.tau)
        cx = np.repeat(xy, m, axis=0)
        cz = np.tile(zs, loop.n_rods)
        nc = loop.n_rods * m
        chain_atoms = {"id": chain_id0 + np.arange(nc), "type": np.full(nc, T_CHAIN), "diameter": np.full(nc, d),
                       "density": np.full(nc, CHAIN_DENSITY), "x": np.column_stack([cx, cz]),
                       "v": np.zeros((nc, 3)), "omega": np.zeros((nc, 3))}
        ridge = sphere_column_ridge(d, dz, min(sp_.radius for sp_ in case.species))[0]
    else:
        m, dz, nc, ridge = 0, 0.0, 0, 0.0
        chain_atoms = {"id": np.zeros(0)}
    margin = 2.0 * d
    Ro = scene.Rc + scene.Y
    box = (-Ro - margin, scene.L + Ro + margin, -Ro - margin, Ro + margin, -0.5 * Z - margin, 0.5 * Z + margin)
    data_file = out_dir / "track.data"
    if not restart_from:       # a continuation reads every atom from the restart file (MBs saved per extension)
        write_data_file(data_file, "granseg track: grains and frozen chain spheres (SI units)", box,
                        (grains, chain_atoms), digits=(10, 12))

    # ---- meshes (granseg.geometry.mesh; normals face the grains)
    n_arc = k["mesh_n_arc"]
    pieces = gmesh.track_meshes(scene, n_arc=n_arc, t=start_cycle * loop.tau)
    static_meshes, wall_meshes, sections, names = [], [], [], []

    def write(name, vf):
        f = mesh_dir / f"{name}.stl"
        gmesh.write_stl(f, *vf)
        names.append(f.name)
        return rel(f)

    def add_static(name, ttype, vf):
        static_meshes.append({"id": f"m_{name}", "file": write(name, vf), "type": ttype})
        wall_meshes.append(f"m_{name}")

    # stationary rods with the spacing schedule (separate half tubes) and the outer base loop through their axes:
    # the one-band "stationary" piece has 19 um base strips between the curve rods, which LIGGGHTS rejects as
    # degenerate triangles (smallest angle < 0.057 deg) even with curvature_tolerant
    add_static("stationary", T_BUMPS, _outer_boundary(scene, n_arc))
    if base_reachable(d, loop.pitch - d, min(sp_.radius for sp_ in case.species)):
        # only when a grain fits between chain rods: a static base mesh under the frozen chain spheres costs ~15x
        # the grains' own work (LIGGGHTS' mesh neighbour list also visits the spheres lying on it)
        add_static("inner_wall", T_FAR, pieces["inner_wall"])
    chain_mesh = None
    if k["chain"] == "static":
        chain_mesh = write("chain", pieces["chain_rods"])
        wall_meshes.append("chainmesh")
    elif k["chain"] == "sections":
        # section j holds the rods of the slots it drives (slot i = rod at s = (i + 1/2) p at a pitch start)
        slot_sec = loop.slot_sections()
        xy, tg, nm, _ = scene.chain_rods(0.0)
        for j in range(4):
            sel = slot_sec == j
            vf = gmesh.rods_mesh(xy[sel], tg[sel], nm[sel], d, Z, n_arc=n_arc)
            sections.append({"id": f"m_chain{j}", "file": write(f"chain_section{j}", vf)})
            wall_meshes.append(f"m_chain{j}")

    # ---- output cadence (whole steps)
    out_iv = k["output_interval"] or k["output_dtdagger"] * case.time_scale
    dump_every = _every(out_iv, dt, steps_per_pitch)
    vtk_every = dump_every * k["vtk_every_frames"]
    chain_iv = k["chain_dump_interval"] or out_iv
    chain_dump_every = _every(chain_iv, dt, steps_per_pitch)
    g = np.array(k["residual_accel"], float)
    gmag = float(np.linalg.norm(g))

    ctx = dict(
        **deck_header(case, f"full race track, chain '{k['chain']}'",
                      [scene.notes] if getattr(scene, "notes", "") else []),
        contact=contact_context(params), chain=k["chain"], cl=loop, R_nominal=float(scene.R_inner),
        bounds=[float(b) for b in loop.bounds], steps_per_pitch=steps_per_pitch, dt=dt, n_cycles=n_cycles,
        start_cycle=start_cycle, n_grains=n_grains, n_chain_atoms=nc, spheres_per_rod=m, sphere_dz=dz, ridge=ridge,
        chain_id0=chain_id0, mid_sphere=m // 2, processors=_processors(knobs.get("processors")), data_file=rel(data_file),
        skin=k["skin"] * float(max(s.radius for s in case.species)), T_CHAIN=T_CHAIN, T_CAMERA=T_CAMERA,
        T_FAR=T_FAR, T_BUMPS=T_BUMPS, Z=Z, residual_accel_mag=gmag, **_gravity_context(case, dt),
        residual_accel_dir=(g / gmag if gmag > 0 else g), static_meshes=static_meshes, wall_meshes=wall_meshes,
        chain_mesh=chain_mesh, sections=sections, section_ids=[s["id"] for s in sections],
        slot_lo=[int(v) for v in loop.slot_ranges()[:, 0]], slot_len=[int(v) for v in loop.slot_ranges()[:, 1]],
        rot_period=2.0 * math.pi * loop.Rc / loop.U, thermo_every=int(k["thermo_every"]), lost=k["lost"],
        dump_every=dump_every, chain_dump_every=chain_dump_every, dump_dir=rel(dump_dir), vtk=bool(k["vtk"]), vtk_every=vtk_every,
        vtk_dir=rel(vtk_dir) if vtk_dir else "",
        restart_from=rel(restart_from) if restart_from else "",
        restart_every=steps_per_pitch * k["restart_every_pitches"],
    )
    deck = out_dir / "track.in"
    deck.write_text(render_template("track.j2", **ctx))
    info = TrackDeckInfo(deck=deck, dump_dir=dump_dir, loop=loop, chain=k["chain"], dt=dt,
                         steps_per_pitch=steps_per_pitch, n_cycles=n_cycles, start_cycle=start_cycle,
                         n_grains=n_grains, n_chain_atoms=nc, spheres_per_rod=m, chain_id0=chain_id0,
                         dump_every=dump_every, chain_dump_every=chain_dump_every, R_nominal=float(scene.R_inner),
                         ridge=ridge, meshes=names)
    import json
    (out_dir / "track_deck.json").write_text(json.dumps(info.to_dict(), indent=1))
    return deck


def track_deck_info(out_dir):
    """The numbers `render_track_deck` derived for the deck in out_dir (dict, from track_deck.json)."""
    import json
    return json.loads((Path(out_dir) / "track_deck.json").read_text())


# ---------------------------------------------------------------- reading the chain back (tests, benchmarks)
def chain_snapshots(out_dir):
    """Chain positions dumped by a rendered deck: list of (t [s], data) sorted by time. For the "spheres" design
    data is the rod axis xy (n_rods, 2) [m] of every rod k (its mid-depth sphere); for "sections" it is the dumped
    section triangles (m, 3, 3) [m]."""
    info = track_deck_info(out_dir)
    ddir = Path(info["dump_dir"])
    out = []
    if info["chain"] == "spheres":
        for f in ddir.glob("chain_*.dump"):
            step, d = read_dump(f)
            k = (d["id"].astype(int) - info["chain_id0"]) // info["spheres_per_rod"]
            xy = np.full((info["n_rods"], 2), np.nan)
            xy[k] = np.column_stack([d["x"], d["y"]])
            out.append((step * info["dt"], xy))
    elif info["chain"] == "sections":
        for f in ddir.glob("chain_*.stl"):
            step = int(f.stem.split("_")[-1])
            out.append((step * info["dt"], read_stl_triangles(f)))
    return sorted(out, key=lambda a: a[0])


def read_stl_triangles(path):
    """Triangles (m, 3, 3) [m] of an ASCII or binary STL file (LIGGGHTS `dump mesh/stl` writes ASCII)."""
    raw = Path(path).read_bytes()
    if raw[:5] == b"solid" and b"facet" in raw[:1000]:
        v = [ln.split()[1:4] for ln in raw.decode().splitlines() if ln.strip().startswith("vertex")]
        return np.array(v, float).reshape(-1, 3, 3)
    n = int(np.frombuffer(raw[80:84], dtype="<u4")[0])
    rec = np.frombuffer(raw[84:84 + 50 * n], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    return rec["v"].astype(float)


def mesh_deviation(scene, triangles, t, n_arc=8):
    """Distance [m] of each dumped chain triangle (m, 3, 3) from the exact chain at time t [s]: the distance of its
    centroid to the nearest centroid of the exact rod triangulation (`mesh.rods_mesh` at the exact rod positions,
    same n_arc). Returns (m,) [m]; rigidly carried rods give ~0, junction rods up to ~(p/2)^2 / (2 Rc)."""
    from scipy.spatial import cKDTree
    xy, tg, nm, _ = scene.chain_rods(t)
    V, F = gmesh.rods_mesh(xy, tg, nm, scene.d, scene.Z, n_arc=n_arc)
    exact = V[F].mean(axis=1)
    dist, _ = cKDTree(exact).query(np.asarray(triangles).mean(axis=1))
    return dist


def rod_deviation(loop, xy, t):
    """Distance [m] of dumped rod axes xy (n, 2) [m] from the exact chain positions at time t [s], (n,)."""
    return np.linalg.norm(np.asarray(xy) - loop.positions(t), axis=1)
