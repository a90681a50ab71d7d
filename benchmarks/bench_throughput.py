"""Throughput of an ensemble on the local Dask cluster: 4 single-threaded replicas of the Test II window on the
2-core local cluster (2 worker processes) against the same 4 runs one after another (a 1-worker cluster), warm
numba cache, interleaved repeats, medians and the ratio (granseg.bench.throughput).

    python benchmarks/bench_throughput.py [--case test-II] [--duration 500] [--runs 4] [--workers 2] [--repeats 3]
                                          [--set vtk=false] [--out FILE]

By default each run writes what a user's run writes (frames and VTK), in a second thread of the reference DEM, so
two runs side by side compete for the cores with their writer threads; `--set vtk=false` makes every run
single-threaded (frames only).

Run it on an idle machine: the load average before and after is printed and recorded, and a busy machine
lowers the ratio. Writes benchmarks/results/throughput.json.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from granseg.bench.throughput import throughput
from granseg.cases import load_case


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--duration", type=float, default=500.0,
                    help="t-dagger of each run (default 500: about 25 s per run on this machine when idle)")
    ap.add_argument("--runs", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--periods", type=int, default=None, help="window length in rod periods (default: the case's)")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                    help="reference engine setting of every run (e.g. vtk=false)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "throughput.json"))
    args = ap.parse_args(argv)
    knobs = dict(kv.split("=", 1) for kv in args.set)
    res = throughput(load_case(args.case), args.duration, n_runs=args.runs, workers=args.workers,
                     repeats=args.repeats, n_periods=args.periods, progress=lambda m: print(m, flush=True),
                     knobs=knobs)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=1))
    m = res["median_wall_s"]
    print(f"{res['n_runs']} runs of t-dagger {res['t_dagger']:g} ({res['case']} window, reference DEM): "
          f"one after another {m['sequential']:.1f} s, on {res['workers']} workers {m['parallel']:.1f} s -> "
          f"{res['speedup']:.2f}x (median of {res['repeats']}); one run {res['median_run_wall_s']['sequential']:.1f} s "
          f"alone, {res['median_run_wall_s']['parallel']:.1f} s side by side; load average "
          f"{res['load_average_start'][0]:.2f} at start, {res['load_average_end'][0]:.2f} at end")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
