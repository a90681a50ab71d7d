"""Throughput of the YADE backend on the Test II window: particle-steps per second with 1 and 2 threads.

With --impacts, instead measure single impacts (every sphere-body pair of both cases, psi_1 from 0.1 to 3 times
Walton's sticking/sliding crossover; rods after their YADE-side correction, hit at azimuth pi/2,
on the edge between two facet strips) and write benchmarks/results/yade_impacts.json: the calibration chart data.

Runs the real adapter (`granseg run --engine yade --scene window`) for a short duration from the same initial
state, reads the steps and wall time YADE measured around `O.run` (start-up and output conversion excluded) and
writes benchmarks/results/yade.json.

    .venv/bin/python benchmarks/bench_yade.py [--case test-II] [--duration 0.1] [--threads 1 2]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

from granseg.cases import load_case
from granseg.engines.yade import YadeEngine, yade_contact_table
from granseg.initial import make_initial_state
from granseg.runner import build_scene, run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--duration", type=float, default=0.1, help="t-dagger simulated per measurement")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--out", default=None, help="result file (default benchmarks/results/yade[_impacts].json)")
    ap.add_argument("--impacts", action="store_true", help="measure single impacts instead of throughput")
    args = ap.parse_args(argv)
    results = Path(__file__).parent / "results"
    if args.impacts:
        return impacts(args.out or results / "yade_impacts.json")
    args.out = args.out or results / "yade.json"
    case = load_case(args.case)
    scene = build_scene(case, "window")
    state = make_initial_state(case, scene, seed=12345)
    _, dt, _ = yade_contact_table(case)
    rows = []
    for nt in args.threads:
        load_before = os.getloadavg()[0]
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rd = run(case, "yade", "window", t_dagger=args.duration, out=Path(tmp) / "run",
                     knobs={"np": nt, "n_frames": 1, "vtk": False}, state=state, progress=False)
            total = time.perf_counter() - t0
            st = rd.record["stats"]
        row = {"threads": nt, "n_spheres": st["yade_n_spheres"], "steps": st["yade_steps"],
               "dt_s": dt, "wall_run_s": st["yade_wall_s"], "wall_total_s": total,
               "particle_steps_per_s": st["yade_particle_steps_per_s"],
               "simulated_s_per_wall_s": st["yade_t_end"] / st["yade_wall_s"],
               # the machine is shared: a load above the core count makes OpenMP threads wait for each other
               "load_avg_1min_before": load_before, "load_avg_1min_after": os.getloadavg()[0],
               "cores": os.cpu_count(), "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "PASSIVE (adapter default)")}
        rows.append(row)
        print(f"{args.case} window, {nt} thread(s): {row['n_spheres']} spheres, {row['steps']} steps of "
              f"{dt:.3g} s in {row['wall_run_s']:.2f} s -> {row['particle_steps_per_s']:.3g} particle-steps/s "
              f"({row['simulated_s_per_wall_s']:.3g} simulated s per wall s; load {load_before:.1f} on "
              f"{os.cpu_count()} cores)")
    res = {"benchmark": "yade window throughput", "case": args.case, "t_dagger": args.duration,
           "engine_version": YadeEngine().version(), "host": platform.node(), "cpu": platform.processor(),
           "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "rows": rows}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=1))
    print(f"wrote {args.out}")


def impacts(out):
    """Single impacts of every pair of both paper cases; prints e and beta against Walton's targets."""
    from granseg import walton
    from granseg.cases import BODY_KEYS
    from granseg.engines.yade import calibrate_rod_pairs, run_impacts
    fractions = (0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.5, 3.0)
    rows = []
    for name in ("test-I", "test-II"):
        case = load_case(name)
        specs = []
        for s in ("A", "B"):
            for t in BODY_KEYS:
                imp = case.impact(s, t)
                for f in fractions:
                    specs.append(dict(sphere=s, target=t, box=True,
                                      psi1=f * walton.psi1_crossover(imp.e, imp.mu_f, imp.beta0)))
        with tempfile.TemporaryDirectory() as tmp:
            offsets, _ = calibrate_rod_pairs(case, {}, Path(tmp) / "rods")   # as write_input does before a run
            res = run_impacts(case, specs, tmp, rod_offsets=offsets)
        for spec, r in zip(specs, res):
            imp = case.impact(spec["sphere"], spec["target"])
            beta_w = float(walton.walton_beta(r["psi1"], imp.e, imp.mu_f, imp.beta0))
            rows.append({"case": name, "sphere": spec["sphere"], "target": spec["target"], "psi1": r["psi1"],
                         "psi1_over_crossover": r["psi1"] / walton.psi1_crossover(imp.e, imp.mu_f, imp.beta0),
                         "e": r["e"], "e_target": imp.e, "beta": r["beta"], "beta_walton": beta_w,
                         "contacts": r["max_contacts"]})
    stick = [r for r in rows if r["psi1_over_crossover"] <= 0.31]
    worst_e = max(abs(r["e"] / r["e_target"] - 1) for r in rows)
    worst_b = max(abs(r["beta"] - r["beta_walton"]) for r in stick)
    worst_all = max(abs(r["beta"] - r["beta_walton"]) for r in rows)
    print(f"{len(rows)} impacts: worst relative e error {worst_e:.4f}; worst beta error {worst_b:.4f} for "
          f"psi1 <= 0.3 crossover, {worst_all:.4f} over all psi1 (largest near the crossover)")
    res = {"benchmark": "yade single impacts", "engine_version": YadeEngine().version(),
           "worst_rel_e_error": worst_e, "worst_beta_error_sticking": worst_b, "worst_beta_error_all": worst_all,
           "rows": rows}
    Path(out).write_text(json.dumps(res, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
