"""Throughput of the reference DEM kernel on a case's window: particle-steps per second (wall clock and per CPU
second of this process; the machine is shared, so the CPU figure is the fairer one), collisions per second, steps
per simulated second, the projected wall time of the paper's t-dagger = 250, and the O(N) check over window
lengths (`benchmarks/bench_reference.py` is the front end).

It runs reference_dem.simulate directly on the arrays the engine adapter builds (no frame output), for a fixed
simulated time, several repeats each, and reports medians. The first call of each size is a warm-up (numba cache
load) and is not counted.
"""
from __future__ import annotations

import os
import platform
import statistics
import sys
import time

__all__ = ["build", "run_once", "median_of", "reference_throughput", "vs_liggghts"]


def build(case, n_periods, seed):
    """The adapter's kernel arrays, reference_dem.Window and scene of the case's window of n_periods."""
    from reference_dem import Window

    from ..engines.reference import window_arrays
    from ..geometry import window_scene
    from ..initial import make_initial_state
    scene = window_scene(case, n_periods=n_periods)
    state = make_initial_state(case, scene, seed=seed)
    arrays, geom = window_arrays(case, scene, state)
    return arrays, Window(**geom), scene


def run_once(arrays, geom, t_end, tol, skin):
    """One kernel run to t_end [s]; returns its cost figures (wall_s, cpu_s, rates, overlaps)."""
    from reference_dem import simulate

    from ..errors import GransegError
    c0, w0 = time.process_time(), time.perf_counter()
    res = simulate(arrays["x"], arrays["v"], arrays["omega"], arrays["radius"], arrays["mass"], arrays["species"],
                   geom, arrays["pair_impact"], arrays["wall_impact"], t_end=t_end, overlap_tolerance=tol, skin=skin)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    if not res.ok:
        raise GransegError(f"benchmark run failed: {res.message}")
    st = res.stats
    n = st["n_spheres"]
    return dict(wall_s=wall, cpu_s=cpu, steps=st["steps"], collisions=st["collisions"],
                particle_steps_per_s_wall=st["steps"] * n / wall, particle_steps_per_s_cpu=st["steps"] * n / cpu,
                collisions_per_s_wall=st["collisions"] / wall, steps_per_sim_s=st["steps"] / t_end,
                mean_overlap=st["mean_overlap"], max_overlap=st["max_overlap"], list_rebuilds=st["list_rebuilds"],
                dt_mean=st["dt_mean"])


def median_of(runs):
    keys = runs[0].keys()
    return {k: statistics.median(r[k] for r in runs) for k in keys}


def reference_throughput(case, t_dagger=10.0, repeats=3, tol=None, skin=None, scales=(1, 4), full=False,
                         progress=None):
    """Medians over `repeats` kernel runs of t_dagger per window of scale x the default length (seed 1); with
    full, one t-dagger 250 run of the default window. tol, skin: overlap_tolerance and Verlet skin (default the
    adapter's). Returns the JSON-able record."""
    from ..engines import get_engine
    from ..geometry import window_scene
    defaults = get_engine("reference").default_knobs
    tol = tol if tol is not None else defaults["overlap_tolerance"]
    skin = skin if skin is not None else defaults["skin"]
    base_periods = window_scene(case).n_periods
    t_end = t_dagger * case.time_scale
    out = dict(command=" ".join([os.path.basename(sys.executable), *sys.argv]), case=case.name,
               t_dagger=t_dagger, t_end_s=t_end, overlap_tolerance=tol, skin=skin, repeats=repeats,
               host=platform.node(), cpu_count=os.cpu_count(), load_average=os.getloadavg(),
               started=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), sizes=[])
    for scale in scales:
        arrays, geom, scene = build(case, base_periods * scale, seed=1)
        run_once(arrays, geom, min(t_end, 0.2 * case.time_scale), tol, skin)        # warm-up (JIT cache)
        runs = [run_once(arrays, geom, t_end, tol, skin) for _ in range(repeats)]
        med = median_of(runs)
        med.update(scale=scale, n_spheres=len(arrays["x"]), Lx=scene.Lx, runs=runs,
                   projected_wall_s_tdagger_250=med["wall_s"] * 250.0 / t_dagger,
                   projected_cpu_s_tdagger_250=med["cpu_s"] * 250.0 / t_dagger)
        out["sizes"].append(med)
        if progress:
            progress(f"window x{scale}: N = {med['n_spheres']}, Lx = {scene.Lx * 1e3:.1f} mm, t+ = {t_dagger:g}: "
                     f"wall {med['wall_s']:.2f} s, cpu {med['cpu_s']:.2f} s, "
                     f"{med['particle_steps_per_s_wall']:.3g} p-steps/s (wall), {med['particle_steps_per_s_cpu']:.3g} "
                     f"p-steps/s (cpu), {med['collisions_per_s_wall']:.3g} coll/s, {med['steps_per_sim_s']:.3g} "
                     f"steps/sim-s, mean/max overlap {med['mean_overlap']:.2e}/{med['max_overlap']:.2e}, "
                     f"t+=250 projected {med['projected_wall_s_tdagger_250']:.0f} s wall")
    if len(out["sizes"]) > 1:
        a, b = out["sizes"][0], out["sizes"][-1]
        out["scaling_cpu_per_particle_step_ratio"] = (b["particle_steps_per_s_cpu"] / a["particle_steps_per_s_cpu"])
        if progress:
            progress(f"O(N) check: cpu throughput ratio x{b['scale']} / x{a['scale']} = "
                     f"{out['scaling_cpu_per_particle_step_ratio']:.2f} (1 = linear cost)")
    if full:
        arrays, geom, scene = build(case, base_periods, seed=1)
        r = run_once(arrays, geom, 250.0 * case.time_scale, tol, skin)
        out["full_tdagger_250"] = r
        if progress:
            progress(f"t+ = 250 window run: wall {r['wall_s']:.1f} s, cpu {r['cpu_s']:.1f} s, "
                     f"{r['particle_steps_per_s_wall']:.3g} p-steps/s (wall)")
    return out


def vs_liggghts(out, liggghts_rows):
    """The same window in serial LIGGGHTS (moving chain), from the rows of its window benchmark
    (granseg.bench.liggghts.window_throughput): ratios of particle-steps, dt and simulated time per wall hour;
    None when those rows hold no such run of this case."""
    rows = [r for r in liggghts_rows if r.get("case") == out["case"] and r.get("ranks") == 1
            and r.get("chain") == "moving"]
    if not rows:
        return None
    lig, a = rows[0], out["sizes"][0]
    ref_sim_per_hour = 3600.0 * out["t_end_s"] / a["wall_s"]
    return dict(liggghts_particle_steps_per_s=lig["particle_steps_per_s"], liggghts_dt_s=lig["dt_s"],
                liggghts_simulated_s_per_wall_hour=lig["simulated_s_per_wall_hour"],
                reference_simulated_s_per_wall_hour=ref_sim_per_hour,
                particle_steps_ratio_wall=a["particle_steps_per_s_wall"] / lig["particle_steps_per_s"],
                dt_ratio=a["dt_mean"] / lig["dt_s"],
                time_to_solution_ratio=ref_sim_per_hour / lig["simulated_s_per_wall_hour"])
