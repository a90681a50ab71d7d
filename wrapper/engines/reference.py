"""Adapter for the project's own hard-sphere reference DEM (reference_dem/, Hopkins & Louge 1991 stepping with
Walton's impact operator). Runs in-process; simulates the periodic window, the boxes and the whole track.

prepare_window    maps the case, window scene and initial state onto plain arrays (input/reference_input.npz);
                  the typed input record (ReferenceInput) keeps the impact tables, geometry and settings;
execute           runs the simulation with a tqdm bar (simulated t-dagger, collisions/s, ETA), writing a frame (and
                  a VTK file) every output interval and the kernel's statistics; a detected instability raises
                  InstabilityError naming the knob, and the frames written so far stay;
collect           checks the frames;
prepare_extension continues bit for bit from the last frame and the kernel state saved with it;
prepare_track     the whole race track (reference_dem.Track, from the same TrackScene as the LIGGGHTS track);
prepare_gradient  the temperature-gradient box (thermal and dissipative walls, periodic in x and z);
impacts           single impacts through reference_dem.simulate (the calibration chart).
"""
from __future__ import annotations

import math
import time

import numpy as np

from dataclasses import dataclass, field

from ..cases import WALL_KEYS
from ..errors import EngineError, GransegError, InstabilityError, RunDirError
from .base import Engine, EngineInput, ImpactOutcome, RunStats
from .settings import Setting

# the kernel's defaults: their one home (reference_dem.simulate imports numba lazily, so this works without it)
from reference_dem.simulate import OVERLAP_LIMIT, OVERLAP_TOLERANCE

#: case wall keys in the order of reference_dem.WALL_KEYS (stationary rods, chain rods, camera wall, far wall)

#: the reference DEM's settings (`--set KEY=VALUE`): each default's one home
SETTINGS = [
    Setting("overlap_tolerance", "float", OVERLAP_TOLERANCE,
            "largest overlap per step / smaller radius; sets dt = tol r_small / g_max (smaller: slower, safer)",
            gt=0, lt=0.5),
    Setting("skin", "float", 1.0, "Verlet skin / smaller radius (1.0-1.5 fastest on Test II)", gt=0),
    Setting("output_dtdagger", "float", 0.5, "time between frames in t-dagger units (t U / Y)", gt=0),
    Setting("output_interval", "float", 0.0, "time between frames; 0: use output_dtdagger", "s", ge=0),
    Setting("observed_interval", "float", None,
            "time between images of the observation region (x1..x2 of the lower straight +- observed_margin, whole "
            "gap and depth: observed/images_NNNNNN.npz); none: the case's camera period 1/F on the track, off "
            "elsewhere; 0: off", "s", ge=0, optional=True),
    Setting("observed_margin", "float", None,
            "margin along the flow on both sides of x1..x2 in the observed images; none: the larger sphere diameter",
            "m", ge=0, optional=True),
    Setting("vtk", "bool", True, "write vtk/particles_NNNNNN.vtu"),
    Setting("vtk_every_frames", "int", 1, "one VTK file every this many frames", ge=1),
    Setting("gravity_x", "float", 0.0, "residual gravity along x (window axes), off by default", "m/s^2"),
    Setting("gravity_y", "float", 0.0, "residual gravity along y (across the gap)", "m/s^2"),
    Setting("gravity_z", "float", 0.0, "residual gravity along z (across the cell depth)", "m/s^2"),
    # healthy runs peak at 1-2x over t+ 250; Test I with e = 0.2 clusters at 5x
    Setting("overlap_fail_factor", "float", 4.0,
            "stop when an overlap exceeds this multiple of overlap_tolerance", gt=1),
    Setting("overlap_limit", "float", OVERLAP_LIMIT,
            "... or this fraction of the smaller radius, whatever the tolerance (hard spheres)", gt=0, lt=1),
    Setting("collapse_rate", "float", 0.3, "stop above this many collisions per sphere per step (inelastic collapse)",
            gt=0),
    Setting("speed_limit_U", "float", 20.0, "stop when a sphere is faster than this multiple of U", gt=0),
    Setting("backtrack", "bool", True,
            "resolve impacts as at first touch (exact binary impacts); false: at the overlap"),
    Setting("side_walls", "bool", True, "flat walls at z = +-Z/2; false: z periodic with period Z"),
    # the kernel's per-sphere and per-pair scans on numba threads, impacts serial: the trajectory is the same bit
    # for bit for any count. Default 1: on the loaded 2-core machine 2 threads gained nothing on the track (wall
    # 1.03x the serial kernel's) and cost 11x on the 708-sphere window (docs/reference_dem.md, "Threads")
    Setting("threads", "int", 1,
            "numba threads of the kernel (results identical for any count; at most the machine's cores)", ge=1),
]


def kernel_threads(knobs):
    """Threads the kernel runs on: the setting (1 for runs recorded before it existed), capped at numba's maximum
    (the machine's cores)."""
    import numba
    return max(1, min(int(knobs.get("threads") or 1), numba.config.NUMBA_NUM_THREADS))

#: measured speed of the kernel (README, Test II window on one core): particle-steps per second and the mean time
#: step at overlap_tolerance 0.01 [s]; dt scales as tolerance x smaller radius / speed
RATE_PARTICLE_STEPS = 1.7e7
TEST_II_DT, TEST_II_TOL, TEST_II_R_SMALL, TEST_II_U = 28e-6, 0.01, 0.0016, 0.9
#: measured cost of the whole Test II track [CPU-s per sphere per t-dagger] at overlap_tolerance 0.01, one thread,
#: cold start on the shared machine (docs/reference_dem.md, "The whole track"); Test I measured 2.6e-4
TRACK_CPU_PER_SPHERE_TDAGGER = 2.1e-4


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
        for k, key in enumerate(WALL_KEYS):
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


def write_kernel_state(run, index, t, kern):
    """Save the kernel's private state at frame `index` (time t [s]) as frames/kernel_state.npz (the newest only)."""
    import io
    from ..rundir import atomic_write_bytes
    buf = io.BytesIO()
    np.savez(buf, frame=np.int64(index), t=np.float64(t), **kern)
    atomic_write_bytes(run.frames_dir / "kernel_state.npz", buf.getvalue(), note=False)


def read_kernel_state(run, index):
    """The kernel state saved at frame `index` (dict for reference_dem.simulate(resume=...)), or None."""
    p = run.frames_dir / "kernel_state.npz"
    try:
        with np.load(p) as z:
            if int(z["frame"]) != index:
                return None
            # "thermal": the gradient box's wall state (its random-number counter); "tally": states saved before the
            # impact tally lack it and restart it from the last impacts row
            return {n: z[n] for n in ("pairs", "disp", "y0", "vmax", "stats", "thermal", "tally") if n in z.files}
    except (OSError, ValueError, KeyError, EOFError):
        return None


IMPACTS_FILE = "impacts.npz"


def write_impacts(run, times, tallies, volume):
    """Save the cumulative impact tally at every frame time as impacts.npz in the run directory (contracts.md):
    t (F,) [s], tally (F, N_TALLY), version, volume [m^3] (the domain the stresses are averaged over)."""
    import io
    from reference_dem.tally import TALLY_VERSION
    from ..rundir import atomic_write_bytes
    buf = io.BytesIO()
    np.savez(buf, t=np.asarray(times, float), tally=np.asarray(tallies, float).reshape(len(times), -1),
             version=np.int64(TALLY_VERSION), volume=np.float64(volume))
    atomic_write_bytes(run.path / IMPACTS_FILE, buf.getvalue())   # listed in the run folder's manifest


def read_impact_rows(run):
    """(t (F,), tally (F, N_TALLY), volume) from the run's impacts.npz, or None if it has none."""
    try:
        with np.load(run.path / IMPACTS_FILE) as z:
            return z["t"], z["tally"], float(z["volume"])
    except (OSError, ValueError, KeyError, EOFError):
        return None


def domain_volume(boundary, geometry):
    """Volume [m^3] of the simulated domain: the window's gap Lx Y Z, or the box Lx Ly Lz."""
    g = geometry
    if boundary == "Track":
        return float(g["volume"])
    return g["Lx"] * g["Y"] * g["Z"] if boundary == "Window" else g["Lx"] * g["Ly"] * g["Lz"]


def on_grid(duration_s, interval):
    """duration_s [s], moved onto the frame grid k * interval when it is that within rounding (1e-9 interval).
    A run then ends on a grid point, so that extending it continues exactly as a longer run would go on."""
    k = round(duration_s / interval)
    return k * interval if k > 0 and abs(duration_s - k * interval) <= 1e-9 * interval else duration_s


def output_times(duration_s, interval):
    """Frame times [s]: 0, interval, 2 interval, ... and the end time (always the last frame)."""
    n = int(math.floor(duration_s / interval * (1 + 1e-12)))
    times = [k * interval for k in range(n + 1)]
    if abs(duration_s - times[-1]) <= 1e-9 * interval:
        times[-1] = duration_s   # k * interval may round past the end time, which the run never reaches
    else:
        times.append(duration_s)
    return np.array(times)


#: bytes per sphere per image of the observed series: x float64 (24), v float32 (12), species int8 (1), id int32 (4)
OBSERVED_BYTES_PER_SPHERE = 41


def observed_plan(case, scene, knobs):
    """The observed series of a run: dict(interval_s [s], margin_m [m], x_lo, x_hi, y_lo, y_hi [m] in the scene's
    coordinates: a sphere is imaged when x_lo <= x < x_hi and y_lo < y < y_hi, at any z) or None (off).
    Default (observed_interval none): on for the track at the case's camera period 1/F, off elsewhere. The region
    is the camera's x1..x2 of the lower straight widened by the margin along the flow, across the whole gap (the
    `to_observation` mask of the track) and the whole depth, so that `granseg camera --depth` and `granseg
    observed` (all depths) can both read it. GransegError for a series asked of a scene that has none."""
    interval = knobs.get("observed_interval")
    track = getattr(scene, "kind", None) == "track"
    if interval is None:
        interval = 1.0 / case.F if track else 0.0
    if not interval:
        return None
    if not track:
        raise GransegError(f"setting observed_interval = {interval:g} s: the observed series is the track's (a "
                           f"{getattr(scene, 'kind', 'scene')} is all observed: its frames at output_interval = 1/F "
                           "are the camera's); fix: remove --set observed_interval, or use --scene track")
    margin = knobs.get("observed_margin")
    if margin is None:
        margin = 2.0 * max(s.radius for s in case.species)
    off = scene.Rc + scene.Y        # y_win = y_track + Rc + Y (TrackScene.to_observation)
    return dict(interval_s=float(interval), margin_m=float(margin), x_lo=float(scene.x1 - margin),
                x_hi=float(scene.x2 + margin), y_lo=float(-scene.Y - off), y_hi=float(2.0 * scene.Y - off))


def observed_mask(plan, x):
    """(N,) bool: the spheres at x (N, 3) [m] inside the observed region of `plan` (observed_plan)."""
    return ((x[:, 0] >= plan["x_lo"]) & (x[:, 0] < plan["x_hi"]) & (x[:, 1] > plan["y_lo"])
            & (x[:, 1] < plan["y_hi"]))


def observed_times(duration_s, interval):
    """Image times [s] of the observed series: 0, interval, 2 interval, ... up to duration_s."""
    n = int(math.floor(duration_s / interval * (1 + 1e-12)))
    return np.arange(n + 1) * interval


def merged_times(frames, images, tol):
    """All the kernel's output times: the frame times and the image times, an image within tol [s] of a frame
    taking the frame's time (one stop of the kernel). Returns (times, is_frame, is_image), sorted."""
    frames = np.asarray(frames, float)
    images = np.asarray(images, float)
    hit = np.zeros(len(images), bool)           # the images that fall on a frame
    on_frame = np.zeros(len(frames), bool)      # the frames that are also images
    if len(frames) and len(images):
        j = np.searchsorted(frames, images)
        for near in (np.clip(j - 1, 0, len(frames) - 1), np.clip(j, 0, len(frames) - 1)):   # both neighbours
            close = np.abs(frames[near] - images) <= tol
            on_frame[near[close]] = True
            hit |= close
    times = np.concatenate([frames, images[~hit]])
    is_frame = np.concatenate([np.ones(len(frames), bool), np.zeros(int((~hit).sum()), bool)])
    is_image = np.concatenate([on_frame, np.ones(int((~hit).sum()), bool)])
    order = np.argsort(times, kind="stable")
    return times[order], is_frame[order], is_image[order]


def sphere_arrays(case, state):
    """Plain arrays for reference_dem from a Case and State, for any scene.

    Returns a dict: x, v, omega (N, 3) [m, m/s, rad/s], radius, mass (N,) [m, kg], species (N,) int64, id (N,) int64,
    pair_impact (2, 2, 3), wall_impact (2, 4, 3). Raises GransegError for a state that does not fit the case."""
    x = np.asarray(state.x, float)
    r = np.asarray(state.radius, float)
    sp = np.asarray(state.species, np.int64)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) == 0:
        raise GransegError("initial state has no spheres (x must be (N, 3)); fix: build it with "
                           "granseg.initial.make_initial_state(case, scene)")
    if sp.min() < 0 or sp.max() > 1:
        raise GransegError("initial state: species must be 0 (A) or 1 (B)")
    expect_r = np.array([s.radius for s in case.species])[sp]
    if not np.allclose(r, expect_r, rtol=1e-9):
        raise GransegError("initial state: sphere radii do not match the case's species radii; fix: make the "
                           "state from the same case")
    dens = np.array([s.density for s in case.species])[sp]
    mass = dens * 4.0 / 3.0 * math.pi * r ** 3
    pair, wall = impact_tables(case)
    return dict(x=x, v=np.asarray(state.v, float), omega=np.asarray(state.omega, float), radius=r, mass=mass,
                species=sp, id=np.asarray(state.id, np.int64), pair_impact=pair, wall_impact=wall)


def window_geometry(scene):
    """Keyword arguments of reference_dem.Window for a WindowScene (lengths [m], U [m/s]); its rod rows must be
    regular (first axes chain_x0, stationary_x0)."""
    x0_c = _regular_phase(scene.chain_x0, scene.chain_pitch, scene.Lx, "chain")
    x0_s = _regular_phase(scene.stationary_x, scene.stationary_pitch, scene.Lx, "stationary")
    return dict(Lx=scene.Lx, Y=scene.Y, Z=scene.Z, d=scene.d, U=scene.U, chain_pitch=scene.chain_pitch,
                stationary_pitch=scene.stationary_pitch, chain_x0=x0_c, stationary_x0=x0_s)


def window_arrays(case, scene, state):
    """`sphere_arrays` of a state in a WindowScene, checked to lie in the gap, and `window_geometry(scene)`.
    Returns (arrays, geometry)."""
    arrays = sphere_arrays(case, state)
    x, r = arrays["x"], arrays["radius"]
    bad = (x[:, 1] <= 0) | (x[:, 1] >= scene.Y) | (np.abs(x[:, 2]) + r > 0.5 * scene.Z + 1e-9)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise GransegError(f"initial state: sphere {i} at {x[i].tolist()} m is outside the window gap "
                           "(0 < y < Y, |z| + r <= Z/2); fix: make_initial_state(case, window_scene(case))")
    return arrays, window_geometry(scene)


@dataclass
class ReferenceInput(EngineInput):
    """What prepare wrote for the reference DEM and execute/collect/extension read back.

    input: arrays file (x, v, omega, radius, mass, species, id, pair/wall impact tables, output_times), as written;
    duration_s: end time [s] from t = 0 (on the frame grid); output_interval_s [s]; n_frames: frames the run ends
    with; n_spheres; pair_impact (2, 2, 3), wall_impact (2, 4, 3) of (e, mu_f, beta0) in `wall_order`; knobs: the
    resolved settings; time_scale: Y / U [s]; boundary: the reference_dem class of the boundaries ("Window", "Box")
    and geometry its keyword arguments (lengths [m], U [m/s]); U: speed of the moving boundary [m/s] (0: none);
    t_start [s] and resume_frame (frame whose saved kernel state continues the run bit for bit) of an extension;
    observed: the observed series (observed_plan: interval [s] and region [m]) or None; its image times are the
    arrays file's observed_times.
    gravity: GravityHistory.to_record() of the run's g(t) in run time (the case's [gravity] or the constant
    settings gravity_x/y/z), None without gravity."""
    input: str
    duration_s: float
    output_interval_s: float
    n_frames: int
    n_spheres: int
    pair_impact: list
    wall_impact: list
    wall_order: list
    knobs: dict
    time_scale: float
    boundary: str = "Window"
    geometry: dict = field(default_factory=dict)
    U: float = 0.0
    t_start: float = 0.0
    resume_frame: int | None = None
    observed: dict | None = None
    gravity: dict | None = None     # the gravity history's record (granseg.cases.gravity), None: zero gravity

    @classmethod
    def from_dict(cls, d):
        d = dict(d)
        if "geometry" not in d:   # recorded before the typed record: the Window's arguments stood flat
            names = ("Lx", "Y", "Z", "d", "U", "chain_pitch", "stationary_pitch", "chain_x0", "stationary_x0")
            d["geometry"] = {n: d[n] for n in names if n in d}
            d["geometry"]["side_walls"] = bool(d.get("knobs", {}).get("side_walls", True))
        return super().from_dict(d)

    def input_file(self, run):
        """The arrays file (`granseg deck` names it)."""
        return run.local(self.input)


def gravity_history(case, knobs):
    """The run's gravity history: the case's [gravity], or the constant settings gravity_x/y/z, or None. Both at
    once are refused (which one was meant is not ours to guess)."""
    from ..cases.gravity import constant
    g = (knobs["gravity_x"], knobs["gravity_y"], knobs["gravity_z"])
    h = case.gravity
    if h is not None and any(g):
        raise GransegError(f"settings gravity_x/y/z = {g} and the case's [gravity] ({h.model}) both set gravity; "
                           "fix: drop the --set gravity_* settings or the case's [gravity] table")
    if h is None and any(g):
        h = constant(g)
    return h


def _frame_interval(knobs, time_scale):
    """Time between frames [s]: output_interval, or output_dtdagger t-dagger."""
    return knobs["output_interval"] or knobs["output_dtdagger"] * time_scale


class ReferenceEngine(Engine):
    name = "reference"
    settings = SETTINGS
    Input = ReferenceInput

    def check_available(self):
        try:
            import numba  # noqa: F401
            import reference_dem  # noqa: F401
        except ImportError as exc:
            raise GransegError(f"engine 'reference' needs numba and the reference_dem package ({exc}); "
                               "fix: pip install -e . in the granseg checkout") from None

    def estimate(self, case, scene, n_spheres, duration_s, knobs):
        """Frames, output bytes, memory and wall time of a run before it starts. Sizes measured on Test II (708
        spheres): a frame file 92 B/sphere, a VTK file 100 B/sphere, peak memory 0.38 GB (mostly numba); time from
        the kernel's measured rate (RATE_PARTICLE_STEPS at mean dt 28 us), dt scaled with tolerance x radius / U."""
        if hasattr(scene, "chain_x0"):   # prepare's rod-row checks, made before any output exists
            window_geometry(scene)
        gravity_history(case, knobs)     # refuses conflicting gravity before any output exists
        if getattr(scene, "kind", None) == "track" and not knobs["side_walls"]:
            raise GransegError("setting side_walls = false: the track has its side walls (no periodic depth); "
                               "fix: leave side_walls at true for --scene track")
        interval = _frame_interval(knobs, case.time_scale)
        n_frames = int(math.floor(duration_s / interval * (1 + 1e-12))) + 2
        n_vtk = n_frames // knobs["vtk_every_frames"] + 1 if knobs["vtk"] else 0
        out = n_frames * (92.0 * n_spheres + 1200) + n_vtk * (100.0 * n_spheres + 2000)
        plan = observed_plan(case, scene, knobs)
        if plan is not None:   # the observed images: the region's share of the spheres (nominal volume basis)
            share = (plan["x_hi"] - plan["x_lo"]) * scene.Y * scene.Z / scene.volume
            n_img = duration_s / plan["interval_s"] + 1
            out += n_img * (OBSERVED_BYTES_PER_SPHERE * share * n_spheres + 16) + n_frames * 1500
        r_small = min(s.radius for s in case.species)
        dt = TEST_II_DT * (knobs["overlap_tolerance"] / TEST_II_TOL) * (r_small / TEST_II_R_SMALL) * (TEST_II_U / case.U)
        time_s = n_spheres * duration_s / dt / RATE_PARTICLE_STEPS
        if getattr(scene, "kind", None) == "track":   # a large N: smaller dt and fewer particle-steps per second
            time_s = (n_spheres * duration_s / case.time_scale * TRACK_CPU_PER_SPHERE_TDAGGER
                      * (TEST_II_TOL / knobs["overlap_tolerance"]))
        knob = "output_interval" if knobs["output_interval"] else "output_dtdagger"
        return dict(n_frames=n_frames, output_bytes=out, output_knob=knob, mem_bytes=0.4e9 + 2e3 * n_spheres,
                    time_s=time_s, dt_s=dt)

    def version(self):
        import numba
        return f"reference_dem (numba {numba.__version__})"

    # ---- protocol (granseg.engines.base)
    def prepare_window(self, run, job):
        """The periodic window (reference_dem.Window): rods, side walls, moving chain."""
        a, geom = window_arrays(job.case, job.scene, job.state)
        geom["side_walls"] = bool(job.knobs["side_walls"])
        return self._write_input(run, job, a, "Window", geom, U=float(geom["U"]))

    def prepare_box(self, run, job):
        """The fully periodic box (reference_dem.Box): no walls; only the pair impacts act. A scene shear_rate makes
        it a Lees-Edwards box; U is then the images' speed gamma Ly (it scales the speed limit)."""
        b = job.scene
        g = float(getattr(b, "shear_rate", 0.0))
        geom = dict(Lx=b.Lx, Ly=b.Ly, Lz=b.Lz)
        if g:
            geom["shear_rate"] = g
        return self._write_input(run, job, sphere_arrays(job.case, job.state), "Box", geom, U=abs(g) * b.Ly)

    def prepare_track(self, run, job):
        """The whole race track (reference_dem.Track) of the job's TrackScene: chain rods moving round the loop, the
        stationary rods at the scene's axes (its spacing schedule), both base loops and the side walls. The rod axes
        go into the arrays file (track_stationary_xy, track_stationary_s); the record keeps the scalars."""
        sc = job.scene
        a = sphere_arrays(job.case, job.state)
        x, r = a["x"], a["radius"]
        from reference_dem.track import spine_np
        rho = spine_np(x, sc.L)
        bad = (rho - r <= sc.Rc) | (rho + r >= sc.R_outer) | (np.abs(x[:, 2]) + r > 0.5 * sc.Z + 1e-9)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise GransegError(f"initial state: sphere {i} at {x[i].tolist()} m is outside the track's channel "
                               "(Rc + r < distance from the spine < Rc + Y - r, |z| + r <= Z/2); fix: "
                               "make_initial_state(case, track_scene(case))")
        s0 = np.asarray(sc.chain_s0, float)
        if np.max(np.abs(s0 - (np.arange(sc.n_chain) + 0.5) * sc.chain_pitch)) > 1e-9 * sc.chain_pitch:
            raise GransegError("track scene: chain rods are not at s_k = (k + 1/2) p; fix: build the scene with "
                               "granseg.geometry.track_scene")
        a["track_stationary_xy"] = np.asarray(sc.stationary_xy, float)
        a["track_stationary_s"] = np.asarray(sc.stationary_s, float)
        geom = dict(straight=sc.L, Y=sc.Y, Z=sc.Z, d=sc.d, U=sc.U, Rc=sc.Rc, chain_pitch=sc.chain_pitch,
                    n_chain=int(sc.n_chain), volume=float(sc.volume))
        return self._write_input(run, job, a, "Track", geom, U=float(sc.U))

    def prepare_gradient(self, run, job):
        """The temperature-gradient box (reference_dem.ThermalBox): thermal wall y = 0, dissipative (or thermal) wall
        y = Ly, periodic in x and z; the wall table is the scene's (species, wall, (e, mu_f, beta_0))."""
        g = job.scene
        a = sphere_arrays(job.case, job.state)
        a["wall_impact"] = g.wall_impacts(job.case)
        return self._write_input(run, job, a, "ThermalBox", g.reference_geometry(), U=0.0,
                                 wall_order=["wall y = 0 (thermal)", "wall y = Ly"])

    def _write_input(self, run, job, a, boundary, geometry, U, wall_order=WALL_KEYS):
        """Write the arrays and frame times (input/reference_input.npz); returns the ReferenceInput."""
        case, k = job.case, job.knobs
        interval = _frame_interval(k, case.time_scale)
        duration_s = on_grid(job.duration_s, interval)
        times = output_times(duration_s, interval)
        plan = observed_plan(case, job.scene, k)
        if plan is not None:   # the images of the observation region, between (and at) the frames
            a["observed_times"] = observed_times(duration_s, plan["interval_s"])
        path = run.input_dir / "reference_input.npz"
        np.savez(path, output_times=times, **a)
        gh = gravity_history(case, k)
        return ReferenceInput(input=str(path), duration_s=duration_s, output_interval_s=interval,
                              n_frames=len(times), n_spheres=len(a["x"]), pair_impact=a["pair_impact"].tolist(),
                              wall_impact=a["wall_impact"].tolist(), wall_order=list(wall_order), knobs=dict(k),
                              time_scale=case.time_scale, boundary=boundary, geometry=geometry, U=U, observed=plan,
                              gravity=gh.to_record() if gh is not None else None)

    def execute(self, run, inp, progress=True):
        """Run the simulation in-process; frames (and VTK) are written as the run goes, and the kernel's statistics
        go to the record as soon as it stops (a failed run keeps them too)."""
        import reference_dem
        from reference_dem import simulate
        from ..rundir import Frame
        k = inp.knobs
        with np.load(run.local(inp.input)) as z:
            a = {n: z[n] for n in z.files}
        if inp.boundary == "Track":   # the rod axes are in the arrays file, the scalars in the record
            g = {n: v for n, v in inp.geometry.items() if n != "volume"}
            geom = reference_dem.Track(stationary_xy=a["track_stationary_xy"], stationary_s=a["track_stationary_s"],
                                       **g)
        else:
            geom = getattr(reference_dem, inp.boundary)(**inp.geometry)
        ts = inp.time_scale
        duration = inp.duration_s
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

        kernel = {}
        # the kernel stops at the frames and at the observed images (an image at a frame's time is one stop); the
        # images since the last frame are kept here and written with the next frame, as one chunk
        # (observed/images_NNNNNN.npz, index = the frame's), so frames and images stay consistent after a kill
        plan = inp.observed
        if plan is not None:
            iv = plan["interval_s"]
            stops, at_frame, at_image = merged_times(a["output_times"], a["observed_times"],
                                                     1e-9 * min(iv, inp.output_interval_s))
        else:
            stops = a["output_times"]
            at_frame, at_image = np.ones(len(stops), bool), np.zeros(len(stops), bool)
        frame_t = set(stops[at_frame].tolist())
        image_t = set(stops[at_image].tolist())
        images = []
        # cumulative impact tally per frame (impacts.npz): rows of the frames already on disk, then this segment's
        volume = domain_volume(inp.boundary, inp.geometry)
        old = read_impact_rows(run) if inp.t_start > 0 else None
        imp_t, imp_tally = [], []
        if old is not None:
            keep = old[0] <= inp.t_start * (1 + 1e-12)
            imp_t, imp_tally = list(old[0][keep]), list(old[1][keep])
        tally_start = imp_tally[-1] if imp_tally else None

        def write_outputs(i, fr, kern, chunk):
            if chunk is not None:   # before its frame: a frame on disk implies its images are
                run.write_observed(i, chunk)
            run.write_frame(fr.t, fr.x, fr.v, fr.omega, fr.species, fr.radius, fr.id, index=i)
            # the kernel's private state at this frame (after it: a kill between the two leaves an older state,
            # which `extend` then does not use), so that `extend` continues bit for bit
            write_kernel_state(run, i, fr.t, kern)
            if k["vtk"] and i % every == 0:
                run.write_vtk_particles(i, fr)

        def on_checkpoint(t, kern):
            if t not in frame_t:            # an image only: the frames carry the kernel state and the tally
                return
            kernel["state"] = kern          # already copies
            imp_t.append(t)
            imp_tally.append(kern["tally"])
            if len(imp_t) % 20 == 0:        # also on disk during long runs (the end writes them all)
                rows = (list(imp_t), list(imp_tally))
                out_jobs.append(out_pool.submit(write_impacts, run, rows[0], rows[1], volume))

        def on_output(t, x, v, w, st):
            if t in image_t:
                m = observed_mask(plan, x)
                images.append((t, x[m], v[m].astype(np.float32), sp8[m], ids[m].astype(np.int32)))
            if t not in frame_t:
                return False
            chunk = None
            if plan is not None:
                chunk = list(images)
                images.clear()
            i = next_frame[0]
            next_frame[0] += 1
            # copies: the kernel keeps moving x, v, w
            out_jobs.append(out_pool.submit(write_outputs, i, Frame(t, x.copy(), v.copy(), w.copy(), sp8, radius,
                                                                    ids), kernel.pop("state"), chunk))
            return False

        def on_progress(t, st):
            if bar is not None:
                bar.n = round(t / ts, 3)
                bar.set_postfix_str(f"{st['collisions_per_s']:.3g} coll/s, {st['particle_steps_per_s']:.3g} p-steps/s",
                                    refresh=False)
                bar.refresh()

        from .process import DeferredInterrupt
        import numba
        threads = kernel_threads(k)
        threads_before = numba.get_num_threads()
        numba.set_num_threads(threads)
        t0 = time.perf_counter()
        # Ctrl-C, SIGTERM and SIGHUP only set a flag while the kernel runs (an exception raised inside a numba call
        # surfaces as a SystemError); simulate polls it between chunks, and the interrupt is raised below once the
        # frames reached so far are on disk
        interrupt = DeferredInterrupt()
        with open(run.log_path, "a") as log, interrupt:
            size = (f"Lx = {inp.geometry['Lx']} m" if "Lx" in inp.geometry else
                    f"L = {inp.geometry['straight']} m")
            log.write(f"reference DEM: {inp.n_spheres} spheres, {inp.boundary.lower()} {size}, "
                      f"duration {duration} s ({duration / ts:g} t-dagger), knobs {k}, threads {threads}\n")
            gravity = (0.0, 0.0, 0.0)
            if inp.gravity is not None:
                from ..cases.gravity import GravityHistory
                gh = GravityHistory.from_record(inp.gravity)
                gravity = gh.kernel_table()
                log.write(f"gravity: {gh.describe()}\n")
            try:
                res = simulate(a["x"], a["v"], a["omega"], radius, a["mass"], species, geom, a["pair_impact"],
                               a["wall_impact"], t_end=duration, output_times=stops,
                               t0=float(inp.t_start), checkpoint=on_checkpoint,
                               resume=read_kernel_state(run, inp.resume_frame) if inp.resume_frame is not None
                               else None,
                               callback=on_output, progress=on_progress if bar is not None else None,
                               overlap_tolerance=k["overlap_tolerance"], skin=k["skin"],
                               gravity=gravity,
                               overlap_fail_factor=k["overlap_fail_factor"], collapse_rate=k["collapse_rate"],
                               overlap_limit=k["overlap_limit"],
                               speed_limit=k["speed_limit_U"] * abs(inp.U) if inp.U else None,
                               backtrack=bool(k["backtrack"]), tally=tally_start,
                               # a chunk paces the progress bar and the interrupt polls only: the outputs stop
                               # the kernel anyway, and a chunk of the output interval added steps of a few ulp,
                               # so that the trajectory depended on the frame interval
                               max_chunk=0.1 * ts, stop=interrupt,
                               # the track's passes pay on one thread too (its wall pass calls track_walls only
                               # on the spheres touching a boundary: 0.83x the CPU); the window's do not
                               parallel=threads > 1 or inp.boundary == "Track")
            except ValueError as exc:   # the kernel's input checks (e.g. a window too short for the cell list)
                raise GransegError(f"reference DEM cannot run this input: {exc} -- fix: use a longer window "
                                   "(--periods) or a smaller 'skin'") from None
            finally:
                numba.set_num_threads(threads_before)
                if bar is not None:
                    bar.close()
                out_pool.shutdown(wait=True)   # every frame reached so far is on disk before anything is raised
                if imp_t:
                    write_impacts(run, imp_t, imp_tally, volume)
                if plan is not None:   # how far the images got (the chunks on disk are the truth; see RunDir)
                    try:
                        series = run.observed_series()
                    except RunDirError:   # a damaged chunk: the readers name it; do not hide what stopped the run
                        series = None
                    run.update(observed={**plan, "n_images": 0 if series is None else series.n_images,
                                         "t_last": None if series is None else series.t_last,
                                         "n_chunks": 0 if series is None else series.n_chunks})
            for job in out_jobs:
                job.result()   # a failed write is raised here
            st = dict(res.stats)
            st["sim_wall_s"] = time.perf_counter() - t0
            st["t_dagger_reached"] = res.t / ts
            st["threads"] = threads
            log.write(f"status {res.status}: {res.message}\nstats {st}\n")
        st.pop("t", None)
        self._record_stats(run, RunStats(steps=st.pop("steps", None), engine_wall_s=st["sim_wall_s"],
                                         n_spheres=inp.n_spheres, extra=st))
        if res.status == "interrupted" or (res.ok and interrupt.requested):   # (or as the last frame was written)
            raise KeyboardInterrupt(interrupt.signal_name)
        if not res.ok:
            knob, advice = st["failure_knob"], st["failure_advice"]
            if st.get("failure") == "speed":   # the kernel's speed_limit [m/s] is this adapter's speed_limit_U x U
                if knob == "speed_limit":
                    knob, advice = "speed_limit_U", (f"now {k['speed_limit_U']:g} x U; raise it above the initial "
                                                     "speeds")
                else:
                    advice = (f"lower it; if such speeds are physical, raise the setting speed_limit_U (now "
                              f"{k['speed_limit_U']:g} x U)")
            raise InstabilityError(f"{res.message} at t-dagger = {res.t / ts:.3f}", knob,
                                   advice + f"; {run.n_frames} frames written so far are kept")

    def prepare_extension(self, run, inp, t_dagger):
        """Continue the run from its last frame (a frame holds the whole state: x, v, omega) to the total duration
        t_dagger (t U / Y from t = 0), with the same knobs and frame interval; frames are appended.

        With the kernel state saved at that frame (frames/kernel_state.npz: neighbour list, displacements, speed
        bound, counters) the continuation is bit for bit the uninterrupted run. Without it (a kill between writing
        the frame and its kernel state) the kernel rebuilds them from the frame: the same physics, but steps chosen
        differently, so the trajectory departs from the uninterrupted one; the segment records which
        (`exact_continuation`)."""
        last = run.frame(-1)
        with np.load(run.local(inp.input)) as z:
            a = {n: z[n] for n in z.files}
        if not np.array_equal(last.id, a["id"]):
            raise GransegError(f"{run.path}: the last frame's spheres are not the run's input spheres; it cannot be "
                               "continued -- fix: rebuild the run with `granseg rerun`")
        duration_s = on_grid(float(t_dagger) * inp.time_scale, inp.output_interval_s)
        times = output_times(duration_s, inp.output_interval_s)
        times = times[times > last.t * (1 + 1e-12)]
        a.update(x=last.x, v=last.v, omega=last.omega, output_times=times)
        i = run.n_frames - 1
        if inp.observed is not None:   # the images after the last frame; chunks past it (a kill) are dropped
            img = observed_times(duration_s, inp.observed["interval_s"])
            a["observed_times"] = img[img > last.t * (1 + 1e-12)]
            run.drop_observed_after(i)
        path = run.input_dir / f"reference_continue_{i:06d}.npz"
        np.savez(path, **a)
        exact = read_kernel_state(run, i) is not None
        segs = run.record.get("segments") or []
        if segs:
            segs[-1]["exact_continuation"] = exact
        run.update(duration_s=duration_s, t_dagger=float(t_dagger))
        return inp.replace(input=str(path), duration_s=duration_s, t_start=last.t,
                           n_frames=run.n_frames + len(times), resume_frame=i if exact else None)

    def collect(self, run, inp):
        """Frames were written during execute; check them. Returns RunStats (frames, spheres)."""
        n = run.n_frames
        if n != inp.n_frames:
            raise EngineError(f"{run.path}: the reference DEM wrote {n} frames, expected {inp.n_frames}; "
                              f"see {run.log_path}")
        return RunStats(n_frames=n, n_spheres=inp.n_spheres)

    # ---- single impacts (granseg.bench.calibrate)
    def impacts(self, case, specs, workdir, knobs=None):
        """Single impacts through reference_dem.simulate with one or two spheres: sphere-sphere in a periodic Box,
        sphere-wall and sphere-rod inside the real window of the case (`Window`: bumps fixed, chain rods moving at
        U; the rods' pitch widened so one rod is hit alone), so detection at the overlap tolerance, the stepping and
        the wall kernels are all exercised. Each spec's
        direction and position_deg (ImpactSpec) set the first-touch normal n and the incoming tangent t
        (granseg.engines.base.impact_frame); the bodies meet on n, and e, psi2 are measured along n and t
        (a hard-sphere impact is instantaneous: the final normal is n). workdir is not used (in-process).
        Returns one ImpactOutcome per ImpactSpec; extra: psi1, e_energy (the e that Walton's operator needs to
        dissipate the measured energy given the measured psi2), max_contacts (1)."""
        from reference_dem import Box, Window, simulate
        from ..geometry import window_scene
        from ..walton import energy_restitution
        from .base import impact_frame
        tol = self.resolve_knobs(knobs)["overlap_tolerance"]
        pair_tab, wall_tab = impact_tables(case)
        sp = {s.name: (k, s) for k, s in enumerate(case.species)}
        scene = window_scene(case)
        wg = window_geometry(scene)
        # one rod alone: the rows' pitches widened to >= 3 d (a whole fraction of Lx), so an off-crest sphere
        # touches one rod (on the window's chain, pitch d, a sphere of radius d/2 at 30 deg already touches two)
        wide = wg["Lx"] / max(1, math.floor(wg["Lx"] / (3.0 * wg["d"])))
        geom = Window(**{**wg, "chain_pitch": max(wide, wg["chain_pitch"]),
                         "stationary_pitch": max(wide, wg["stationary_pitch"])})
        r_rod = 0.5 * scene.d
        ex, ey, ez = np.eye(3)
        out = []
        for spec in specs:
            a, b, psi1 = spec.a, spec.b, float(spec.psi1)
            vn = 2.0 * case.U if spec.speed is None else float(spec.speed)
            ia, sa = sp[a]
            # start inside the Verlet skin (0.3 r_small): reference_dem bounds dt by the listed pairs only, so a
            # pair starting beyond the skin with no other pair listed is stepped through (reported); the
            # tangential drift psi1 x gap is kept below 0.1 r_small as well
            gap = 0.1 * min(s.radius for s in case.species) / max(1.0, psi1)
            if b in sp:
                ib, sb = sp[b]
                n, t_hat = impact_frame(spec, ey, ex, ez)            # n from b to a
                L = 20.0 * max(sa.radius, sb.radius) + 2.0 * psi1 * gap
                ma, mb = sa.mass, sb.mass
                meff = ma * mb / (ma + mb)
                g = -vn * n + psi1 * vn * t_hat
                # a starts behind by its tangential drift psi1 * gap, so the two meet on the line of centres
                xc = np.full(3, 0.5 * L)
                x = np.array([xc + (sa.radius + sb.radius + gap) * n - psi1 * gap * t_hat, xc])
                v = np.array([g * mb / (ma + mb), -g * ma / (ma + mb)])
                res = simulate(x, v, np.zeros((2, 3)), np.array([sa.radius, sb.radius]), np.array([ma, mb]),
                               np.array([ia, ib]), Box(L, L, L), pair_tab, t_end=2.0 * gap / vn,
                               overlap_tolerance=tol)
                gv = res.v[0] - res.v[1] - np.cross(sa.radius * res.omega[0] + sb.radius * res.omega[1], n)
                spin = [m * r * r * float(w @ w) for m, r, w in ((ma, sa.radius, res.omega[0]),
                                                                 (mb, sb.radius, res.omega[1]))]
                e_out = 0.5 * meff * float(np.sum((res.v[0] - res.v[1]) ** 2)) + 0.2 * sum(spin)
            else:
                if b not in WALL_KEYS:
                    raise GransegError(f"reference impact: body '{b}' is not a species or one of "
                                       f"{list(WALL_KEYS)}; fix: use a body key of granseg.cases.BODY_KEYS")
                u_wall = np.zeros(3)
                meff = sa.mass
                if b == "bumps":      # a stationary rod, axis along z at y = 0; crest normal +y
                    n, t_hat = impact_frame(spec, ey, ex, ez)
                    x0 = np.array([geom.stationary_x0, 0.0, 0.0]) + (r_rod + sa.radius + gap) * n
                elif b == "chain":    # a chain rod, axis at y = Y, moving with the chain at U along x; crest -y
                    n, t_hat = impact_frame(spec, -ey, ex, ez)
                    x0 = np.array([geom.chain_x0, scene.Y, 0.0]) + (r_rod + sa.radius + gap) * n
                    u_wall = np.array([scene.U, 0.0, 0.0])
                else:                 # flat side wall (normal z): curvature = along the flow x, axis = along y
                    sgn = 1.0 if b == "camera_side" else -1.0
                    n, t_hat = impact_frame(spec, -sgn * ez, ex, ey)
                    x0 = np.array([0.5 * scene.Lx, 0.5 * scene.Y, sgn * (0.5 * scene.Z - sa.radius - gap)])
                # the rod moves by u_wall gap / vn until touch: start where the relative drift ends on n
                x0 = x0 - psi1 * gap * t_hat
                v0 = u_wall + (-vn) * n + psi1 * vn * t_hat
                res = simulate(x0[None, :], v0[None, :], np.zeros((1, 3)), np.array([sa.radius]),
                               np.array([sa.mass]), np.array([ia]), geom, pair_tab, wall_tab,
                               t_end=2.0 * gap / vn, overlap_tolerance=tol)
                gv = res.v[0] - u_wall - np.cross(sa.radius * res.omega[0], n)
                rel = res.v[0] - u_wall
                e_out = 0.5 * sa.mass * float(rel @ rel) + 0.2 * sa.mass * sa.radius ** 2 * float(
                    res.omega[0] @ res.omega[0])
            if not res.ok:
                raise GransegError(f"reference impact {a}-{b} at psi1 = {psi1:.3g} failed: {res.message}")
            if res.stats["collisions"] != 1:
                raise GransegError(f"reference impact {a}-{b} at psi1 = {psi1:.3g}: {res.stats['collisions']} "
                                   "collisions instead of one (impact layout)")
            e, psi2 = float((gv @ n) / vn), float((gv @ t_hat) / vn)
            loss = 1.0 - e_out / (0.5 * meff * vn ** 2 * (1.0 + psi1 ** 2))
            out.append(ImpactOutcome(spec, e=e, psi2=psi2, extra={
                "psi1": psi1, "e_final": e, "psi2_final": psi2, "max_contacts": 1,
                "e_energy": energy_restitution(psi1, psi2, loss * (1.0 + psi1 ** 2))}))
        return out
