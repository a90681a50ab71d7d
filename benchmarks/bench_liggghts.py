"""LIGGGHTS throughput of the periodic window: particle-steps per second of the time-stepping loop, serial and on
2 MPI ranks, with the chain moving (move/mesh) and, as a cost baseline, static.

    .venv/bin/python benchmarks/bench_liggghts.py [--cases test-I test-II] [--tdagger 0.05] [--ranks 1 2]

Prints a table and writes benchmarks/results/liggghts_window.json. Particle-steps/s = grains x steps / loop time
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

from wrapper.cases import load_case          # noqa: E402
from wrapper.runner import run                # noqa: E402
from wrapper.engines.liggghts import liggghts_version   # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "liggghts_window.json"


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
               processors=rd.record["liggghts"]["processors"], load_average_1min_before=load)
    shutil.rmtree(out, ignore_errors=True)
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=["test-I", "test-II"])
    ap.add_argument("--tdagger", type=float, default=0.05, help="simulated t-dagger per run")
    ap.add_argument("--ranks", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args(argv)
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
