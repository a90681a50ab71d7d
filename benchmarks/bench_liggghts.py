"""LIGGGHTS benchmarks: (1) throughput of the periodic window -- particle-steps per second of the time-stepping
loop, serial and on 2 MPI ranks, with the chain moving (move/mesh) and, as a cost baseline, static; (2) the
calibration chart -- real single impacts psi2(psi1) for every pair against Walton's model (granseg.bench.liggghts).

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
from pathlib import Path

from granseg.bench.liggghts import impact_chart, window_throughput

RESULTS = Path(__file__).resolve().parent / "results" / "liggghts_window.json"
RESULTS_IMPACTS = Path(__file__).resolve().parent / "results" / "liggghts_impacts.json"


def _write(rec, out):
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(rec, indent=1))
    print(f"written {out}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--what", nargs="+", default=["window", "impacts"], choices=["window", "impacts"])
    ap.add_argument("--cases", nargs="+", default=["test-I", "test-II"])
    ap.add_argument("--tdagger", type=float, default=0.05, help="simulated t-dagger per run")
    ap.add_argument("--ranks", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--out", default=str(RESULTS))
    args = ap.parse_args(argv)
    say = lambda m: print(m, flush=True)   # noqa: E731
    if "impacts" in args.what:
        _write(impact_chart(args.cases, progress=say), RESULTS_IMPACTS)
    if "window" in args.what:
        rec = window_throughput(args.cases, args.ranks, args.tdagger, progress=say)
        for s in rec["summary"]:
            print(s)
        _write(rec, args.out)


if __name__ == "__main__":
    main()
