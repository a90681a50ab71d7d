"""Cost against number of spheres: the periodic window 2..32 common rod periods (1x..16x the shortest the reference DEM accepts), per engine, exponent fitted.

Each point is a real `wrapper.runner.run` of the window with n_periods common rod periods (Lx = n x lcm of the
two rod pitches; the default window is 4 periods), all frames/VTK output kept minimal, for a fixed t-dagger per
engine. Cost = wall seconds per unit t-dagger, from the runner's wall time (start-up included) and, where the
engine reports it, from its time-stepping loop alone (LIGGGHTS `Loop time`, the reference DEM's kernel time).
The exponent a of cost ~ N^a is a least-squares fit in log-log over the points (a = 1: O(N), as a cell/Verlet
list promises; start-up costs pull a below 1 for small N).
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..errors import GransegError

__all__ = ["DEFAULT_PERIODS", "DEFAULT_TDAGGER", "scale_point", "fit_exponent", "scale_sweep"]

DEFAULT_PERIODS = (2, 4, 8, 16, 32)
#: simulated t-dagger per engine: enough steps that the loop dominates, short enough for the 16x window
DEFAULT_TDAGGER = {"reference": 1.0, "liggghts": 0.05, "yade": 0.02}


def scale_point(case, engine, n_periods, t_dagger, out, seed=12345, np_ranks=None):
    """One window run; returns dict(engine, n_periods, Lx, n_spheres, t_dagger, wall_s, loop_s, wall_per_tdagger,
    loop_per_tdagger, particle_steps_per_s, ranks)."""
    from ..runner import run
    from .metrics import output_knobs
    knobs = output_knobs(engine, case, t_dagger, 1)
    if np_ranks:
        knobs["np"] = int(np_ranks)
    t0 = time.perf_counter()
    rd = run(case, engine, "window", t_dagger, out, knobs=knobs, seed=seed, n_periods=n_periods, overwrite=True,
             progress=False)
    wall = float(rd.record.get("stats", {}).get("wall_time_s") or time.perf_counter() - t0)
    st = rd.record.get("stats", {})
    loop = st.get("loop_time_s") or st.get("sim_wall_s") or st.get("yade_wall_s")
    n = int(st.get("n_grains") or st.get("n_spheres") or rd.frame(0).x.shape[0])
    return dict(engine=engine, n_periods=n_periods, Lx=float(rd.scene["Lx"]), n_spheres=n, t_dagger=t_dagger,
                wall_s=wall, loop_s=float(loop) if loop else float("nan"), wall_per_tdagger=wall / t_dagger,
                loop_per_tdagger=float(loop) / t_dagger if loop else float("nan"),
                particle_steps_per_s=st.get("particle_steps_per_s"), ranks=int(np_ranks or 1))


def fit_exponent(n, cost):
    """Least-squares a, c of log cost = a log n + log c over finite positive points; (nan, nan) if < 2."""
    n, cost = np.asarray(n, float), np.asarray(cost, float)
    ok = np.isfinite(n) & np.isfinite(cost) & (n > 0) & (cost > 0)
    if ok.sum() < 2:
        return float("nan"), float("nan")
    a, b = np.polyfit(np.log(n[ok]), np.log(cost[ok]), 1)
    return float(a), float(math.exp(b))


def scale_sweep(case, engines, out_dir, periods=DEFAULT_PERIODS, t_dagger=None, progress=None, np_ranks=None):
    """scale_point for every engine x n_periods; returns (rows, fits) with fits[engine] = dict(exponent_wall,
    exponent_loop)."""
    from pathlib import Path
    rows, fits = [], {}
    for eng in engines:
        td = (t_dagger or {}).get(eng, DEFAULT_TDAGGER.get(eng))
        if td is None:
            raise GransegError(f"bench scale: no default t-dagger for engine '{eng}'")
        er = []
        for n in periods:
            if progress:
                progress(f"{eng}: {n} periods, t+ = {td}")
            er.append(scale_point(case, eng, n, td, Path(out_dir) / f"{eng}_{n}", np_ranks=np_ranks))
        rows += er
        fits[eng] = dict(exponent_wall=fit_exponent([r["n_spheres"] for r in er], [r["wall_s"] for r in er])[0],
                         exponent_loop=fit_exponent([r["n_spheres"] for r in er], [r["loop_s"] for r in er])[0])
    return rows, fits
