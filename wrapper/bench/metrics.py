"""Engine-independent measurements on run frames: overlaps, multi-contacts and kinetic energy.

Used by the stability map and the speed-accuracy chart, so every engine is judged by the same numbers computed
from the common run directory (not by each engine's own statistics).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["frame_contacts", "run_contact_stats", "kinetic_energy_series", "output_knobs", "run_stats",
           "engine_speed"]


def frame_contacts(x, radius, Lx=None):
    """Sphere-sphere overlaps of one frame: the periodic window (x periodic with length Lx) or, with Lx None, a
    non-periodic scene (the full track).

    x (N, 3) [m], radius (N,) [m]. Returns dict: overlaps (n_pairs,) as fractions of the smaller radius of each
    touching pair, contacts_per_sphere (N,) int. Wall contacts are not counted.
    """
    x = np.asarray(x, float)
    radius = np.asarray(radius, float)
    if len(x) < 2:
        return dict(overlaps=np.zeros(0), contacts_per_sphere=np.zeros(len(x), int))
    p = x.copy()
    if Lx is not None:
        p[:, 0] = np.mod(p[:, 0], Lx)
        lo = p.min(axis=0)
        p = p - lo + 1e-9
        span = p.max(axis=0) + 4.0 * radius.max() + 1.0
        tree = cKDTree(p, boxsize=np.array([Lx, span[1], span[2]]))
    else:
        tree = cKDTree(p)
    pairs = tree.query_pairs(2.0 * radius.max(), output_type="ndarray")
    if len(pairs) == 0:
        return dict(overlaps=np.zeros(0), contacts_per_sphere=np.zeros(len(x), int))
    i, j = pairs[:, 0], pairs[:, 1]
    d = p[i] - p[j]
    if Lx is not None:
        d[:, 0] -= Lx * np.round(d[:, 0] / Lx)
    dist = np.sqrt(np.sum(d * d, axis=1))
    ov = radius[i] + radius[j] - dist
    touch = ov > 0
    cps = np.bincount(i[touch], minlength=len(x)) + np.bincount(j[touch], minlength=len(x))
    return dict(overlaps=ov[touch] / np.minimum(radius[i], radius[j])[touch], contacts_per_sphere=cps)


def run_contact_stats(run, max_frames=20):
    """Overlap and multi-contact statistics over the last `max_frames` frames of a RunDir (window or track).

    Returns dict: mean_overlap, max_overlap (fractions of the smaller radius, over touching pairs),
    contact_fraction (spheres touching at least one other), multi_contact_fraction (spheres touching >= 2),
    frames_used.
    """
    n = run.n_frames
    Lx = run.scene.observation.period     # None where x is not periodic (the track)
    ovs, cf, mf = [], [], []
    for k in range(max(0, n - max_frames), n):
        f = run.frame(k)
        c = frame_contacts(f.x, f.radius, Lx)
        ovs.append(c["overlaps"])
        cps = c["contacts_per_sphere"]
        cf.append(np.mean(cps >= 1))
        mf.append(np.mean(cps >= 2))
    ov = np.concatenate(ovs) if ovs else np.zeros(0)
    return dict(mean_overlap=float(ov.mean()) if ov.size else 0.0, max_overlap=float(ov.max()) if ov.size else 0.0,
                contact_fraction=float(np.mean(cf)) if cf else float("nan"),
                multi_contact_fraction=float(np.mean(mf)) if mf else float("nan"),
                frames_used=min(n, max_frames))


def kinetic_energy_series(run, density_of_species):
    """Total kinetic energy [J] (translation + rotation of solid spheres) of every frame: (times (n,), E (n,)).

    density_of_species: (2,) [kg/m^3] for species 0 (A), 1 (B).
    """
    dens = np.asarray(density_of_species, float)
    ts, es = [], []
    for f in run.iter_frames():
        m = dens[np.asarray(f.species, int)] * 4.0 / 3.0 * np.pi * np.asarray(f.radius) ** 3
        inertia = 0.4 * m * np.asarray(f.radius) ** 2
        es.append(0.5 * float(np.sum(m * np.sum(f.v ** 2, axis=1)) + np.sum(inertia * np.sum(f.omega ** 2, axis=1))))
        ts.append(f.t)
    return np.array(ts), np.array(es)


def output_knobs(engine, case, t_dagger, n_frames):
    """Knobs for about n_frames evenly spaced frames over t_dagger and no VTK, for any engine.

    The reference adapter gets an interval a hair (1e-13) below duration / n_frames: its output_times can
    otherwise put the last frame one rounding step past the end time, which the kernel then never reaches
    (reported for wrapper/engines/reference.py: clip the output times to the duration).
    """
    n = max(1, int(n_frames))
    if engine == "reference":
        return {"vtk": False, "output_interval": t_dagger * case.time_scale / n * (1.0 - 1e-13)}
    if engine == "liggghts":
        return {"vtk": False, "output_dtdagger": t_dagger / n}
    if engine == "yade":
        return {"vtk": False, "n_frames": n}
    return {}


#: run-record "stats" keys of runs recorded before granseg.engines.base.RunStats: RunStats field -> old keys
#: ({engine}: the engine's name), read only by `run_stats`
_LEGACY_STATS = {"steps": ("{engine}_steps",),
                 "engine_wall_s": ("loop_time_s", "sim_wall_s", "{engine}_wall_s"),
                 "n_spheres": ("n_grains", "{engine}_n_spheres")}


def run_stats(run):
    """The engine statistics of a RunDir as granseg.engines.base.RunStats (steps, engine_wall_s [s], n_frames,
    n_spheres, extra), the schema engines record; runs recorded before it keep their figures under the old keys,
    read here and nowhere else."""
    from ..engines.base import RunStats
    rec = run.record
    raw = dict(rec.get("stats") or {})
    st = RunStats.from_dict(raw)
    for name, keys in _LEGACY_STATS.items():
        if getattr(st, name) is None:
            old = next((raw[k] for k in (k.format(engine=rec.get("engine")) for k in keys) if raw.get(k) is not None),
                       None)
            setattr(st, name, old)
    return st


def engine_speed(run):
    """Speed figures of a finished RunDir, computed the same way for every engine from its step count: dict of
    engine, spheres, t_dagger, wall_s, wall_s_per_tdagger, steps, mean dt [s], particle-steps per wall second."""
    rec = run.record
    n = run.frame(0).n if run.n_frames else 0
    wall = float((rec.get("stats") or {}).get("wall_time_s", float("nan")))
    td = float(rec.get("t_dagger") or float("nan"))
    steps = run_stats(run).steps
    steps = float("nan") if steps is None else float(steps)
    return {"engine": rec["engine"], "spheres": n, "t_dagger": td, "wall_s": wall, "wall_s_per_tdagger": wall / td,
            "steps": steps, "dt_mean_s": float(rec.get("duration_s") or float("nan")) / steps,
            "particle_steps_per_s": steps * n / wall}
