"""Benchmark of the reference DEM on the Test II window: throughput, collisions, wall time, O(N) scaling.

Runs reference_dem.simulate directly on the arrays the engine adapter builds (no frame output), for a fixed
simulated time, several repeats each, and reports medians: particle-steps per second (wall clock and per CPU
second of this process; the machine is shared, so the CPU figure is the fairer one), collisions per second,
steps per simulated second, and the projected wall time of the paper's t-dagger = 250. The first call of each
size is a warm-up (numba cache load) and is not counted.

    .venv/bin/python benchmarks/bench_reference.py                # default: window and 4x window, t+ = 10, 3 repeats
    .venv/bin/python benchmarks/bench_reference.py --full         # also one t+ = 250 run of the default window
Writes benchmarks/results/reference.json (or --out).
"""
import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np


def build(case, n_periods, seed):
    from granseg.engines.reference import window_arrays
    from granseg.geometry import window_scene
    from granseg.initial import make_initial_state
    from reference_dem import Window
    scene = window_scene(case, n_periods=n_periods)
    state = make_initial_state(case, scene, seed=seed)
    arrays, geom = window_arrays(case, scene, state)
    return arrays, Window(**geom), scene


def run_once(arrays, geom, t_end, tol, skin):
    from reference_dem import simulate
    c0, w0 = time.process_time(), time.perf_counter()
    res = simulate(arrays["x"], arrays["v"], arrays["omega"], arrays["radius"], arrays["mass"], arrays["species"],
                   geom, arrays["pair_impact"], arrays["wall_impact"], t_end=t_end, overlap_tolerance=tol, skin=skin)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    if not res.ok:
        raise SystemExit(f"benchmark run failed: {res.message}")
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--tdagger", type=float, default=10.0, help="simulated t-dagger per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tol", type=float, default=None, help="overlap_tolerance (default: the adapter's)")
    ap.add_argument("--skin", type=float, default=None, help="Verlet skin / r_small (default: the adapter's)")
    ap.add_argument("--scales", default="1,4", help="window lengths in multiples of the default window")
    ap.add_argument("--full", action="store_true", help="also one run of t-dagger = 250 on the default window")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "reference.json"))
    args = ap.parse_args(argv)
    from granseg.cases import load_case
    from granseg.engines import get_engine
    DEFAULT_KNOBS = get_engine("reference").default_knobs
    from granseg.geometry import window_scene
    tol = args.tol if args.tol is not None else DEFAULT_KNOBS["overlap_tolerance"]
    skin = args.skin if args.skin is not None else DEFAULT_KNOBS["skin"]
    case = load_case(args.case)
    base_periods = window_scene(case).n_periods
    t_end = args.tdagger * case.time_scale
    out = dict(command=" ".join([os.path.basename(sys.executable), *sys.argv]), case=case.name,
               t_dagger=args.tdagger, t_end_s=t_end, overlap_tolerance=tol, skin=skin, repeats=args.repeats,
               host=platform.node(), cpu_count=os.cpu_count(), load_average=os.getloadavg(),
               started=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), sizes=[])
    for scale in (int(s) for s in args.scales.split(",")):
        arrays, geom, scene = build(case, base_periods * scale, seed=1)
        run_once(arrays, geom, min(t_end, 0.2 * case.time_scale), tol, skin)        # warm-up (JIT cache)
        runs = [run_once(arrays, geom, t_end, tol, skin) for _ in range(args.repeats)]
        med = median_of(runs)
        med.update(scale=scale, n_spheres=len(arrays["x"]), Lx=scene.Lx, runs=runs,
                   projected_wall_s_tdagger_250=med["wall_s"] * 250.0 / args.tdagger,
                   projected_cpu_s_tdagger_250=med["cpu_s"] * 250.0 / args.tdagger)
        out["sizes"].append(med)
        print(f"window x{scale}: N = {med['n_spheres']}, Lx = {scene.Lx * 1e3:.1f} mm, t+ = {args.tdagger:g}: "
              f"wall {med['wall_s']:.2f} s, cpu {med['cpu_s']:.2f} s, "
              f"{med['particle_steps_per_s_wall']:.3g} p-steps/s (wall), {med['particle_steps_per_s_cpu']:.3g} "
              f"p-steps/s (cpu), {med['collisions_per_s_wall']:.3g} coll/s, {med['steps_per_sim_s']:.3g} steps/sim-s, "
              f"mean/max overlap {med['mean_overlap']:.2e}/{med['max_overlap']:.2e}, "
              f"t+=250 projected {med['projected_wall_s_tdagger_250']:.0f} s wall", flush=True)
    if len(out["sizes"]) > 1:
        a, b = out["sizes"][0], out["sizes"][-1]
        out["scaling_cpu_per_particle_step_ratio"] = (b["particle_steps_per_s_cpu"] / a["particle_steps_per_s_cpu"])
        print(f"O(N) check: cpu throughput ratio x{b['scale']} / x{a['scale']} = "
              f"{out['scaling_cpu_per_particle_step_ratio']:.2f} (1 = linear cost)")
    if args.full:
        arrays, geom, scene = build(case, base_periods, seed=1)
        r = run_once(arrays, geom, 250.0 * case.time_scale, tol, skin)
        out["full_tdagger_250"] = r
        print(f"t+ = 250 window run: wall {r['wall_s']:.1f} s, cpu {r['cpu_s']:.1f} s, "
              f"{r['particle_steps_per_s_wall']:.3g} p-steps/s (wall)")
    # same window in serial LIGGGHTS (moving chain), if its benchmark has been run on this machine
    lig_path = Path(__file__).parent / "results" / "liggghts_window.json"
    if lig_path.exists():
        rows = [r for r in json.loads(lig_path.read_text()).get("rows", [])
                if r.get("case") == case.name and r.get("ranks") == 1 and r.get("chain") == "moving"]
        if rows:
            lig = rows[0]
            a = out["sizes"][0]
            ref_sim_per_hour = 3600.0 * t_end / a["wall_s"]
            out["vs_liggghts"] = dict(
                liggghts_particle_steps_per_s=lig["particle_steps_per_s"], liggghts_dt_s=lig["dt_s"],
                liggghts_simulated_s_per_wall_hour=lig["simulated_s_per_wall_hour"],
                reference_simulated_s_per_wall_hour=ref_sim_per_hour,
                particle_steps_ratio_wall=a["particle_steps_per_s_wall"] / lig["particle_steps_per_s"],
                dt_ratio=a["dt_mean"] / lig["dt_s"],
                time_to_solution_ratio=ref_sim_per_hour / lig["simulated_s_per_wall_hour"])
            v = out["vs_liggghts"]
            print(f"vs serial LIGGGHTS ({lig_path.name}): p-steps/s x{v['particle_steps_ratio_wall']:.2f} (wall), "
                  f"dt x{v['dt_ratio']:.0f}, simulated time per wall hour x{v['time_to_solution_ratio']:.0f}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
