"""LIGGGHTS benchmarks: (1) throughput of the periodic window -- particle-steps per second of the time-stepping
loop, serial and on 2 MPI ranks, with the chain moving (move/mesh) and, as a cost baseline, static; (2) the
calibration chart -- real single impacts psi2(psi1) for every pair against Walton's model.

    .venv/bin/python benchmarks/bench_liggghts.py [--what window impacts] [--cases test-I test-II]
                                                  [--tdagger 0.05] [--ranks 1 2]

Prints tables and writes benchmarks/results/liggghts_window.json and liggghts_impacts.json.
Particle-steps/s = grains x steps / loop time
(LIGGGHTS' own "Loop time", so start-up and STL processing are excluded); wall time includes them. The machine's
1-minute load average before each run is recorded: on a shared 2-core machine the 2-rank figures are only
meaningful at a load well below 2.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from granseg.cases import load_case          # noqa: E402
from granseg.runner import run                # noqa: E402
from granseg.engines import get_engine     # noqa: E402
from granseg.engines.liggghts_io import liggghts_version   # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "liggghts_window.json"
RESULTS_IMPACTS = Path(__file__).resolve().parent / "results" / "liggghts_impacts.json"
#: incidences of the calibration chart, as fractions of each pair's Walton crossover psi_c
CHART_FRACTIONS = (0.05, 0.1, 0.25, 0.4, 0.6, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0, 3.0, 4.0)


def bench_impacts(cases, out):
    """Real LIGGGHTS impacts over CHART_FRACTIONS x psi_c for every pair; deviation from Walton by regime."""
    from granseg.walton import psi1_crossover
    from granseg.engines.liggghts import run_impacts
    rec = dict(benchmark="LIGGGHTS single impacts against Walton's model", liggghts=liggghts_version(),
               fractions=list(CHART_FRACTIONS), cases={})
    with tempfile.TemporaryDirectory(prefix="bench_impacts_") as tmp:
        for name in cases:
            case = load_case(name)
            res, params = run_impacts(case, psi1_values=CHART_FRACTIONS, workdir=Path(tmp) / name)
            pairs = {}
            for r in res:
                key = f"{r['a']}-{r['b']}"
                pc = psi1_crossover(r["e_target"], r["mu_f"], r["beta0_target"])
                pairs.setdefault(key, dict(e=r["e_target"], mu_f=r["mu_f"], beta0=r["beta0_target"], psi_c=pc,
                                           psi1=[], psi2=[], psi2_walton=[], e_measured=[]))
                d = pairs[key]
                d["psi1"].append(r["psi1"]); d["psi2"].append(r["psi2"])
                d["psi2_walton"].append(r["psi2_walton"]); d["e_measured"].append(r["e"])
            for key, d in pairs.items():
                err = [abs(a - b) for a, b in zip(d["psi2"], d["psi2_walton"])]
                reg = {"sticking (<= 0.4 psi_c)": [x for f, x in zip(CHART_FRACTIONS, err) if f <= 0.4],
                       "crossover (0.6-1.5 psi_c)": [x for f, x in zip(CHART_FRACTIONS, err) if 0.6 <= f <= 1.5],
                       "sliding (>= 2 psi_c)": [x for f, x in zip(CHART_FRACTIONS, err) if f >= 2.0]}
                d["max_abs_psi2_error"] = {k: max(v) for k, v in reg.items()}
                print(f"{name:8s} {key:14s} e={d['e']:.2f} mu={d['mu_f']:.2f} beta0={d['beta0']:.2f}  max|psi2 - "
                      "Walton|: " + ", ".join(f"{k} {v:.3f}" for k, v in d["max_abs_psi2_error"].items()))
            for p in params.pairs:
                pairs[f"{p.a}-{p.b}"]["mu_engine"] = float(params.mu[p.i, p.j])
            rec["cases"][name] = pairs
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(rec, indent=1))
    print(f"written {out}")


def bench_one(case, ranks, chain, t_dagger, workdir):
    out = Path(workdir) / f"{case.name}-np{ranks}-{chain}"
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    rd = run(case, "liggghts", "window", t_dagger=t_dagger, out=out, seed=10007, progress=False,
             knobs={"np": ranks, "window_chain": chain, "vtk": False, "output_dtdagger": t_dagger})
    wall = time.perf_counter() - t0
    st = rd.record["stats"]
    f = rd.frame(-1)
    row = dict(case=case.name, ranks=ranks, chain=chain, grains=int(st["n_grains"]), steps=int(st["steps"]),
               dt_s=st["dt"], loop_time_s=st["loop_time_s"], wall_time_s=wall,
               particle_steps_per_s=st["particle_steps_per_s"],
               simulated_s_per_wall_hour=st["steps"] * st["dt"] / st["loop_time_s"] * 3600.0,
               mean_vx_over_U_end=float(f.v[:, 0].mean() / case.U),
               processors=get_engine("liggghts").input_of(rd).processors, load_average_1min_before=load)
    shutil.rmtree(out, ignore_errors=True)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--what", nargs="+", default=["window", "impacts"], choices=["window", "impacts"])
    ap.add_argument("--cases", nargs="+", default=["test-I", "test-II"])
    ap.add_argument("--tdagger", type=float, default=0.05, help="simulated t-dagger per run")
    ap.add_argument("--ranks", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args(argv)
    if "impacts" in args.what:
        bench_impacts(args.cases, RESULTS_IMPACTS)
    if "window" in args.what:
        bench_window(args)


def bench_window(args):
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_liggghts_") as tmp:
        for name in args.cases:
            case = load_case(name)
            for ranks in args.ranks:
                for chain in ("moving", "static"):
                    r = bench_one(case, ranks, chain, args.tdagger, tmp)
                    rows.append(r)
                    print(f"{r['case']:8s} np={r['ranks']} chain={r['chain']:6s} grains={r['grains']:5d} "
                          f"steps={r['steps']:6d} dt={r['dt_s']:.3g} s  loop {r['loop_time_s']:7.2f} s  "
                          f"wall {r['wall_time_s']:6.1f} s  {r['particle_steps_per_s']:.3g} particle-steps/s  "
                          f"({r['simulated_s_per_wall_hour']:.3g} simulated s per wall hour)", flush=True)
    by = {(r["case"], r["ranks"], r["chain"]): r for r in rows}
    summary = []
    for name in args.cases:
        for ranks in args.ranks:
            mv, st = by[(name, ranks, "moving")], by[(name, ranks, "static")]
            summary.append(dict(case=name, ranks=ranks,
                                moving_over_static_cost=st["particle_steps_per_s"] / mv["particle_steps_per_s"]))
        if 1 in args.ranks and 2 in args.ranks:
            summary.append(dict(case=name, speedup_2_ranks_moving=by[(name, 2, "moving")]["particle_steps_per_s"] /
                                by[(name, 1, "moving")]["particle_steps_per_s"]))
    for s in summary:
        print(s)
    rec = dict(benchmark="LIGGGHTS periodic window throughput", liggghts=liggghts_version(),
               host=platform.node(), cpus=os.cpu_count(), t_dagger=args.tdagger, rows=rows, summary=summary,
               date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(rec, indent=1))
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
