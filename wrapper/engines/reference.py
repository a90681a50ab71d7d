"""Adapter for the project's own hard-sphere reference DEM (reference_dem/, Hopkins & Louge 1991 stepping with
Walton's impact operator). Runs in-process; simulates the periodic window only.

write_input  maps Case + WindowScene + State onto plain arrays (input/reference_input.npz) and records the
             impact tables and geometry in the run record;
execute      runs the simulation with a tqdm bar (simulated t-dagger, collisions/s, ETA), writing a frame (and a
             VTK file) every output interval; a detected instability raises InstabilityError naming the knob,
             and the frames written so far stay;
read_results checks the frames and records the statistics.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..errors import EngineError, GransegError, InstabilityError
from .base import Engine

#: case wall keys in the order of reference_dem.WALL_KEYS (stationary rods, chain rods, camera wall, far wall)
CASE_WALL_KEYS = ("bumps", "chain", "camera_side", "far_side")

DEFAULT_KNOBS = {
    "overlap_tolerance": 0.01,    # largest overlap per step / smaller radius: sets dt = tol r_small / g_max
    "skin": 1.0,                  # Verlet skin / smaller radius (1.0-1.5 fastest on Test II, see docs)
    "output_dtdagger": 0.5,       # time between frames in t-dagger units (t U / Y)
    "output_interval": 0.0,       # time between frames [s]; 0 = use output_dtdagger
    "vtk": True,                  # write vtk/particles_NNNNNN.vtu
    "vtk_every_frames": 1,        # one VTK file every this many frames
    "gravity_x": 0.0,             # residual gravity [m/s^2] (window axes), off by default
    "gravity_y": 0.0,
    "gravity_z": 0.0,
    "overlap_fail_factor": 4.0,   # stop when an overlap exceeds this multiple of overlap_tolerance (healthy runs
                                  # peak at 1-2x over t+ 250; Test I with e = 0.2 clusters at 5x)
    "overlap_limit": 0.1,         # ... or this fraction of the smaller radius, whatever the tolerance (hard spheres)
    "collapse_rate": 0.3,         # stop above this many collisions per sphere per step (inelastic collapse)
    "speed_limit_U": 20.0,        # stop when a sphere is faster than this multiple of U (energy without source)
    "backtrack": True,            # resolve impacts as at first touch (exact binary impacts); false: at the overlap
    "side_walls": True,           # false: no flat walls at z = +-Z/2; z periodic with period Z
}


def impact_tables(case):
    """Impact tables of a case for reference_dem: pair (2, 2, 3) and wall (2, 4, 3) of (e, mu_f, beta_0),
    species 0 = A, 1 = B; wall order: stationary bumps, chain, camera side (z = +Z/2), far side (z = -Z/2)."""
    names = [s.name for s in case.species]
    pair = np.zeros((2, 2, 3))
    wall = np.zeros((2, 4, 3))
    for a in range(2):
        for b in range(2):
            imp = case.impact(names[a], names[b])
            pair[a, b] = (imp.e, imp.mu_f, imp.beta0)
        for k, key in enumerate(CASE_WALL_KEYS):
            imp = case.impact(names[a], key)
            wall[a, k] = (imp.e, imp.mu_f, imp.beta0)
    return pair, wall


def _regular_phase(axes, pitch, Lx, name):
    """First axis abscissa [m] of a regular row of rods; checks the row is regular with the given pitch."""
    axes = np.sort(np.asarray(axes, float))
    if len(axes) == 0:
        raise GransegError(f"window scene has no {name} rods; the reference DEM needs both rod rows")
    k = np.round((axes - axes[0]) / pitch)
    if np.max(np.abs(axes - (axes[0] + k * pitch))) > 1e-9 or len(axes) != int(round(Lx / pitch)):
        raise GransegError(f"window scene: the {name} rods are not a regular row of pitch {pitch} m over Lx = {Lx} m;"
                           " the reference DEM supports uniform rod spacing only (fix: window_scene(case))")
    return float(axes[0])


def _knob_number(knobs, name, positive=True):
    val = knobs[name]
    try:
        val = float(val)
    except (TypeError, ValueError):
        raise GransegError(f"reference setting '{name}' needs a number, got {val!r}") from None
    if not math.isfinite(val) or (positive and val <= 0):
        raise GransegError(f"reference setting '{name}' must be a finite{' positive' if positive else ''} number, "
                           f"got {val!r}; default {DEFAULT_KNOBS[name]}")
    return val


def check_knobs(knobs):
    """Validate the knobs; returns them with numbers as floats. Errors name the setting and its default."""
    out = dict(knobs)
    tol = _knob_number(out, "overlap_tolerance")
    if tol >= 0.5:
        raise GransegError(f"reference setting 'overlap_tolerance' = {tol} is too large: it is a fraction of the "
                           f"smaller radius (overlap per step); use e.g. {DEFAULT_KNOBS['overlap_tolerance']}")
    for k in ("skin", "output_dtdagger", "overlap_fail_factor", "overlap_limit", "collapse_rate", "speed_limit_U"):
        out[k] = _knob_number(out, k)
    for k in ("output_interval", "gravity_x", "gravity_y", "gravity_z"):
        out[k] = _knob_number(out, k, positive=False)
    if out["output_interval"] < 0:
        raise GransegError("reference setting 'output_interval' must be >= 0 s (0: use output_dtdagger)")
    if out["overlap_fail_factor"] <= 1:
        raise GransegError("reference setting 'overlap_fail_factor' must be > 1 (a multiple of overlap_tolerance)")
    out["vtk_every_frames"] = max(1, int(out["vtk_every_frames"]))
    out["overlap_tolerance"] = tol
    return out


def output_times(duration_s, interval):
    """Frame times [s]: 0, interval, 2 interval, ... and the end time (always the last frame)."""
    n = int(math.floor(duration_s / interval * (1 + 1e-12)))
    times = [k * interval for k in range(n + 1)]
    if abs(duration_s - times[-1]) <= 1e-9 * interval:
        times[-1] = duration_s   # k * interval may round past the end time, which the run never reaches
    else:
        times.append(duration_s)
    return np.array(times)


def window_arrays(case, scene, state):
    """Plain arrays for reference_dem from a Case, WindowScene and State.

    Returns (arrays, geometry): arrays has x, v, omega (N, 3) [m, m/s, rad/s], radius, mass (N,) [m, kg],
    species (N,) int64, id (N,) int64, pair_impact (2, 2, 3), wall_impact (2, 4, 3); geometry has the keyword
    arguments of reference_dem.Window (lengths [m], U [m/s]). Raises GransegError for a state that does not fit.
    """
    x = np.asarray(state.x, float)
    r = np.asarray(state.radius, float)
    sp = np.asarray(state.species, np.int64)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) == 0:
        raise GransegError("initial state has no spheres (x must be (N, 3)); fix: build it with "
                           "wrapper.initial.make_initial_state(case, window_scene(case))")
    if sp.min() < 0 or sp.max() > 1:
        raise GransegError("initial state: species must be 0 (A) or 1 (B)")
    bad = (x[:, 1] <= 0) | (x[:, 1] >= scene.Y) | (np.abs(x[:, 2]) + r > 0.5 * scene.Z + 1e-9)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise GransegError(f"initial state: sphere {i} at {x[i].tolist()} m is outside the window gap "
                           "(0 < y < Y, |z| + r <= Z/2); fix: make_initial_state(case, window_scene(case))")
    expect_r = np.array([s.radius for s in case.species])[sp]
    if not np.allclose(r, expect_r, rtol=1e-9):
        raise GransegError("initial state: sphere radii do not match the case's species radii; fix: make the "
                           "state from the same case")
    dens = np.array([s.density for s in case.species])[sp]
    mass = dens * 4.0 / 3.0 * math.pi * r ** 3
    pair, wall = impact_tables(case)
    x0_c = _regular_phase(scene.chain_x0, scene.chain_pitch, scene.Lx, "chain")
    x0_s = _regular_phase(scene.stationary_x, scene.stationary_pitch, scene.Lx, "stationary")
    arrays = dict(x=x, v=np.asarray(state.v, float), omega=np.asarray(state.omega, float), radius=r, mass=mass,
                  species=sp, id=np.asarray(state.id, np.int64), pair_impact=pair, wall_impact=wall)
    geom = dict(Lx=scene.Lx, Y=scene.Y, Z=scene.Z, d=scene.d, U=scene.U, chain_pitch=scene.chain_pitch,
                stationary_pitch=scene.stationary_pitch, chain_x0=x0_c, stationary_x0=x0_s)
    return arrays, geom


class ReferenceEngine(Engine):
    name = "reference"
    scenes = ("window",)
    default_knobs = dict(DEFAULT_KNOBS)

    def check_available(self):
        try:
            import numba  # noqa: F401
            import reference_dem  # noqa: F401
        except ImportError as exc:
            raise GransegError(f"engine 'reference' needs numba and the reference_dem package ({exc}); "
                               "fix: pip install -e . in the granseg checkout") from None

    def check_scene(self, scene_kind):
        if scene_kind != "window":
            raise GransegError(f"engine 'reference' simulates the periodic window only, not the '{scene_kind}' "
                               "scene; use --scene window, or --engine liggghts for the whole track")

    def version(self):
        import numba
        return f"reference_dem (numba {numba.__version__})"

    # ---- protocol
    def write_input(self, run, case, scene, state, duration_s, knobs):
        """Map the case, window scene and initial state onto reference_dem arrays (input/reference_input.npz)."""
        if getattr(scene, "kind", None) != "window":
            self.check_scene(getattr(scene, "kind", "?"))
        knobs = check_knobs(self.resolve_knobs(knobs))
        a, geom = window_arrays(case, scene, state)
        interval = knobs["output_interval"] or knobs["output_dtdagger"] * case.time_scale
        times = output_times(duration_s, interval)
        path = run.input_dir / "reference_input.npz"
        np.savez(path, output_times=times, **a)
        info = dict(input=str(path), duration_s=duration_s, output_interval_s=interval, n_frames=len(times),
                    n_spheres=len(a["x"]), pair_impact=a["pair_impact"].tolist(),
                    wall_impact=a["wall_impact"].tolist(), wall_order=list(CASE_WALL_KEYS), knobs=knobs,
                    time_scale=case.time_scale, **geom)
        run.update(reference=info)
        return path

    def execute(self, run, progress=True):
        """Run the simulation in-process; frames (and VTK) are written as the run goes."""
        from reference_dem import Window, simulate
        from ..rundir import Frame
        info = run.record.get("reference")
        if not info:
            raise EngineError(f"{run.path}: no reference DEM input recorded; run write_input first")
        k = info["knobs"]
        with np.load(info["input"]) as z:
            a = {n: z[n] for n in z.files}
        geom = Window(Lx=info["Lx"], Y=info["Y"], Z=info["Z"], d=info["d"], U=info["U"],
                      chain_pitch=info["chain_pitch"], stationary_pitch=info["stationary_pitch"],
                      chain_x0=info["chain_x0"], stationary_x0=info["stationary_x0"],
                      side_walls=bool(k.get("side_walls", True)))
        ts = info["time_scale"]
        duration = info["duration_s"]
        ids, species, radius = a["id"], a["species"], a["radius"]
        every = k["vtk_every_frames"]
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=round(duration / ts, 3), unit="t+", desc="reference", mininterval=0.5,
                       bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} t+ [{elapsed}<{remaining}{postfix}]")
        sp8 = species.astype(np.int8)
        # Frames (npz, ~1 ms each) and VTK files (zlib-compressed XML, ~3 ms each for 708 spheres): 15 % of a
        # run's wall time when written inline. They go, in order, to one writer thread that overlaps the kernel
        # (advance releases the GIL); the frame index is assigned here, so numbering does not depend on timing.
        from concurrent.futures import ThreadPoolExecutor
        out_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="granseg-out")
        out_jobs = []
        next_frame = [run.n_frames]
        if k["vtk"]:
            import meshio  # noqa: F401  (start-up, ~50 ms: imported in the writer thread it holds the GIL and stalls the loop)

        def write_outputs(i, fr):
            run.write_frame(fr.t, fr.x, fr.v, fr.omega, fr.species, fr.radius, fr.id, index=i)
            if k["vtk"] and i % every == 0:
                run.write_vtk_particles(i, fr)

        def on_output(t, x, v, w, st):
            i = next_frame[0]
            next_frame[0] += 1
            # copies: the kernel keeps moving x, v, w
            out_jobs.append(out_pool.submit(write_outputs, i, Frame(t, x.copy(), v.copy(), w.copy(), sp8, radius,
                                                                    ids)))
            return False

        def on_progress(t, st):
            if bar is not None:
                bar.n = round(t / ts, 3)
                bar.set_postfix_str(f"{st['collisions_per_s']:.3g} coll/s, {st['particle_steps_per_s']:.3g} p-steps/s",
                                    refresh=False)
                bar.refresh()

        from .process import DeferredInterrupt
        t0 = time.perf_counter()
        # Ctrl-C, SIGTERM and SIGHUP only set a flag while the kernel runs (an exception raised inside a numba call
        # surfaces as a SystemError); simulate polls it between chunks, and the interrupt is raised below once the
        # frames reached so far are on disk
        interrupt = DeferredInterrupt()
        with open(run.log_path, "a") as log, interrupt:
            log.write(f"reference DEM: {info['n_spheres']} spheres, window Lx = {info['Lx']} m, "
                      f"duration {duration} s ({duration / ts:g} t-dagger), knobs {k}\n")
            try:
                res = simulate(a["x"], a["v"], a["omega"], radius, a["mass"], species, geom, a["pair_impact"],
                               a["wall_impact"], t_end=duration, output_times=a["output_times"],
                               callback=on_output, progress=on_progress if bar is not None else None,
                               overlap_tolerance=k["overlap_tolerance"], skin=k["skin"],
                               gravity=(k["gravity_x"], k["gravity_y"], k["gravity_z"]),
                               overlap_fail_factor=k["overlap_fail_factor"], collapse_rate=k["collapse_rate"],
                               overlap_limit=k["overlap_limit"],
                               speed_limit=k["speed_limit_U"] * abs(info["U"]) if info["U"] else None,
                               backtrack=bool(k.get("backtrack", True)),
                               max_chunk=min(info["output_interval_s"], 0.1 * ts), stop=interrupt)
            except ValueError as exc:   # the kernel's input checks (e.g. a window too short for the cell list)
                raise GransegError(f"reference DEM cannot run this input: {exc} -- fix: use a longer window "
                                   "(--periods) or a smaller 'skin'") from None
            finally:
                if bar is not None:
                    bar.close()
                out_pool.shutdown(wait=True)   # every frame reached so far is on disk before anything is raised
            for job in out_jobs:
                job.result()   # a failed write is raised here
            st = dict(res.stats)
            st["sim_wall_s"] = time.perf_counter() - t0
            st["t_dagger_reached"] = res.t / ts
            log.write(f"status {res.status}: {res.message}\nstats {st}\n")
        stats = run.record.get("stats", {})
        stats.update({k2: v for k2, v in st.items() if k2 != "t"})
        run.update(stats=stats)
        if res.status == "interrupted" or (res.ok and interrupt.requested):   # (or as the last frame was written)
            raise KeyboardInterrupt(interrupt.signal_name)
        if not res.ok:
            raise InstabilityError(f"{res.message} at t-dagger = {res.t / ts:.3f}", st["failure_knob"],
                                   st["failure_advice"] + f"; {run.n_frames} frames written so far are kept")

    def read_results(self, run):
        """Frames were written during execute; check them and record the frame count."""
        n = run.n_frames
        expected = run.record["reference"]["n_frames"]
        if n != expected:
            raise EngineError(f"{run.path}: the reference DEM wrote {n} frames, expected {expected}; "
                              f"see {run.log_path}")
        stats = run.record.get("stats", {})
        stats.update(n_frames=n, n_grains=run.record["reference"]["n_spheres"])
        run.update(stats=stats)
