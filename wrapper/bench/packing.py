"""How fast the initial-state generator reaches the target solid fractions (granseg.initial), per built-in case:
the periodic window (default length, and 16 periods for the scaling studies) at the fully developed fractions
(Fig 6) and the full race track at the cell means (Table 2). Times are wall-clock seconds on this machine (numba
kernels compiled and cached by a warm-up call first); `load_1min` is the 1-minute load average, since the
machine is shared. `benchmarks/initial_state.py` is the front end.
"""
from __future__ import annotations

import os
import time

__all__ = ["packing_speed"]


def packing_speed(case_names=("test-I", "test-II"), progress=None):
    """One initial state (seed 12345) per case and scene; returns one dict per state: case, scene, n_spheres,
    seconds, sweeps, fractions targeted and reached, min clearance [m], load."""
    from ..cases import load_case
    from ..geometry import track_scene, window_scene
    from ..initial import clearances, make_initial_state
    rows = []
    warm = load_case("test-II")
    make_initial_state(warm, window_scene(warm, n_periods=1), seed=1)     # compile / load the numba cache
    for name in case_names:
        case = load_case(name)
        for label, scene in (("window", window_scene(case)), ("window x16", window_scene(case, n_periods=16)),
                             ("track", track_scene(case))):
            t0 = time.perf_counter()
            st = make_initial_state(case, scene, seed=12345)
            dt = time.perf_counter() - t0
            cl = clearances(st, scene)
            m = st.meta
            row = {"case": name, "scene": label, "n_spheres": st.n, "seconds": round(dt, 3), "sweeps": m["sweeps"],
                   "nu_target": m["nu_target"], "nu_achieved": m["nu_achieved"], "nu_total": m["nu_total"],
                   "nu_free_volume": m["nu_free_volume"], "min_clearance_m": min(cl.values()),
                   "load_1min": os.getloadavg()[0]}
            rows.append(row)
            if progress:
                progress(f"{name:8s} {label:11s} N = {st.n:6d}  {dt:7.2f} s  {m['sweeps']:5d} sweeps  "
                         f"nu = {m['nu_achieved'][0]:.4f} + {m['nu_achieved'][1]:.4f} = {m['nu_total']:.4f} "
                         f"(target {sum(m['nu_target']):.4f}; free-volume basis {sum(m['nu_free_volume']):.4f})  "
                         f"min clearance {min(cl.values()) * 1e6:.1f} um  load {row['load_1min']:.1f}")
    return rows
