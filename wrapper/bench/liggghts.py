"""LIGGGHTS benchmarks (`benchmarks/bench_liggghts.py` is the front end): (1) throughput of the periodic window --
particle-steps per second of the time-stepping loop, serial and on several MPI ranks, with the chain moving
(move/mesh) and, as a cost baseline, static; (2) the calibration chart -- real single impacts psi2(psi1) for every
pair against Walton's model.

Particle-steps/s = grains x steps / loop time (LIGGGHTS' own "Loop time", so start-up and STL processing are
excluded); wall time includes them. The machine's 1-minute load average before each run is recorded: on a shared
2-core machine the 2-rank figures are only meaningful at a load well below 2.
"""
from __future__ import annotations

import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

__all__ = ["CHART_FRACTIONS", "impact_chart", "window_point", "window_throughput"]

#: incidences of the calibration chart, as fractions of each pair's Walton crossover psi_c
CHART_FRACTIONS = (0.05, 0.1, 0.25, 0.4, 0.6, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0, 3.0, 4.0)


def impact_chart(case_names, progress=None):
    """Real LIGGGHTS impacts over CHART_FRACTIONS x psi_c for every pair; deviation from Walton by regime.
    Returns the JSON-able record (liggghts version, fractions, cases {case: {pair: figures}})."""
    from ..cases import load_case
    from ..walton import psi1_crossover
    from ..engines.liggghts import liggghts_version, run_impacts
    rec = dict(benchmark="LIGGGHTS single impacts against Walton's model", liggghts=liggghts_version(),
               fractions=list(CHART_FRACTIONS), cases={})
    with tempfile.TemporaryDirectory(prefix="bench_impacts_") as tmp:
        for name in case_names:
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
                if progress:
                    progress(f"{name:8s} {key:14s} e={d['e']:.2f} mu={d['mu_f']:.2f} beta0={d['beta0']:.2f}  "
                             "max|psi2 - Walton|: "
                             + ", ".join(f"{k} {v:.3f}" for k, v in d["max_abs_psi2_error"].items()))
            for p in params.pairs:
                pairs[f"{p.a}-{p.b}"]["mu_engine"] = float(params.mu[p.i, p.j])
            rec["cases"][name] = pairs
    return rec


def window_point(case, ranks, chain, t_dagger, workdir):
    """One LIGGGHTS window run (seed 10007, no VTK) on `ranks` MPI ranks with the chain "moving" or "static";
    returns a dict of its cost figures (the run folder is removed)."""
    from ..engines import get_engine
    from ..runner import run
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


def window_throughput(case_names, ranks, t_dagger, progress=None):
    """window_point for every case x rank count x chain (moving, static); returns the JSON-able record with rows
    and a summary (moving/static cost ratio, 2-rank speed-up)."""
    from ..cases import load_case
    from ..engines.liggghts_io import liggghts_version
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_liggghts_") as tmp:
        for name in case_names:
            case = load_case(name)
            for n in ranks:
                for chain in ("moving", "static"):
                    r = window_point(case, n, chain, t_dagger, tmp)
                    rows.append(r)
                    if progress:
                        progress(f"{r['case']:8s} np={r['ranks']} chain={r['chain']:6s} grains={r['grains']:5d} "
                                 f"steps={r['steps']:6d} dt={r['dt_s']:.3g} s  loop {r['loop_time_s']:7.2f} s  "
                                 f"wall {r['wall_time_s']:6.1f} s  {r['particle_steps_per_s']:.3g} particle-steps/s  "
                                 f"({r['simulated_s_per_wall_hour']:.3g} simulated s per wall hour)")
    by = {(r["case"], r["ranks"], r["chain"]): r for r in rows}
    summary = []
    for name in case_names:
        for n in ranks:
            mv, st = by[(name, n, "moving")], by[(name, n, "static")]
            summary.append(dict(case=name, ranks=n,
                                moving_over_static_cost=st["particle_steps_per_s"] / mv["particle_steps_per_s"]))
        if 1 in ranks and 2 in ranks:
            summary.append(dict(case=name, speedup_2_ranks_moving=by[(name, 2, "moving")]["particle_steps_per_s"] /
                                by[(name, 1, "moving")]["particle_steps_per_s"]))
    return dict(benchmark="LIGGGHTS periodic window throughput", liggghts=liggghts_version(),
                host=platform.node(), cpus=os.cpu_count(), t_dagger=t_dagger, rows=rows, summary=summary,
                date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
