"""Cost against number of spheres: the periodic window 2..32 common rod periods per engine, exponent
of cost ~ N^a fitted (granseg.bench.scale).

    .venv/bin/python benchmarks/bench_scale.py [--engine reference,liggghts,yade] [--periods 2,4,8,16,32] [--np N]

Writes benchmarks/results/scale.json, scale.csv and scale.png.

    .venv/bin/python benchmarks/bench_scale.py --track-ranks 1,2 [--repeats 2] [--steps 500] [--warmup 50]

Full track instead (LIGGGHTS, Test II bed of make_initial_state): short runs on each rank count, interleaved
(1, 2, 1, 2, ...) in one invocation so both see the same machine load (granseg.bench.scale.track_rank_point);
writes benchmarks/results/scale_track_liggghts.json/.csv. Nothing is fitted.
"""
import argparse
import json
import os
import platform
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--engine", default="reference,liggghts,yade")
    ap.add_argument("--periods", default="2,4,8,16,32")
    ap.add_argument("--np", type=int, default=None, help="MPI ranks / threads for every run")
    ap.add_argument("--work", default="/tmp/granseg_bench_scale")
    ap.add_argument("--tag", default="", help="suffix of the result files (e.g. _np2)")
    ap.add_argument("--track-ranks", default=None, help="e.g. 1,2: LIGGGHTS full track on these MPI rank counts")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--seed", type=int, default=10007)
    args = ap.parse_args()
    if args.track_ranks:
        return track_ranks(args)
    from granseg.bench.calibrate import write_csv
    from granseg.bench.scale import plot_scale, scale_sweep
    from granseg.cases import load_case
    case = load_case(args.case)
    t0 = time.time()
    rows, fits = scale_sweep(case, args.engine.split(","), args.work, [int(p) for p in args.periods.split(",")],
                             progress=lambda m: print(m, flush=True), np_ranks=args.np)
    RESULTS.mkdir(exist_ok=True)
    write_csv(RESULTS / f"scale{args.tag}.csv", rows)
    (RESULTS / f"scale{args.tag}.json").write_text(json.dumps(
        dict(benchmark="cost vs N", case=case.name, host=platform.node(), cpus=os.cpu_count(), np=args.np,
             total_wall_s=time.time() - t0, date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
             fits=fits, rows=rows), indent=1))
    plot_scale(rows, fits, RESULTS / f"scale{args.tag}.png")
    for r in rows:
        print(f"{r['engine']:9s} {r['n_periods']:3d} periods N={r['n_spheres']:5d} wall/t+={r['wall_per_tdagger']:.4g} s "
              f"loop/t+={r['loop_per_tdagger']:.4g} s")
    print("exponents:", json.dumps(fits))


def track_ranks(args):
    """LIGGGHTS full track on 1..n ranks, interleaved repeats; medians per rank count and the speed-up."""
    from granseg.bench.calibrate import write_csv
    from granseg.bench.scale import track_ranks as measure
    from granseg.cases import load_case
    from granseg.engines.liggghts import liggghts_version
    case = load_case(args.case)
    t0 = time.time()
    rows, summary = measure(case, [int(r) for r in args.track_ranks.split(",")], args.work, args.repeats,
                            args.warmup, args.steps, args.seed, progress=lambda m: print(m, flush=True))
    RESULTS.mkdir(exist_ok=True)
    write_csv(RESULTS / "scale_track_liggghts.csv", rows)
    (RESULTS / "scale_track_liggghts.json").write_text(json.dumps(
        dict(benchmark="LIGGGHTS full track, MPI ranks", case=case.name, host=platform.node(), cpus=os.cpu_count(),
             liggghts=liggghts_version(), seed=args.seed, total_wall_s=time.time() - t0,
             date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), summary=summary, rows=rows), indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
