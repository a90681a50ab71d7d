"""Calibration of the replica errors: two independent ensembles of the Test II window compared in units of their
between-replica errors (rms z should be near 1), and the same with the block errors, for comparison.

    .venv/bin/python benchmarks/bench_replica_errors.py [--replicas 8] [--duration 250] [--from 100] [--workers 2]

Runs go to --work (finished replicas are reused, so an interrupted benchmark resumes); the summary goes to
benchmarks/results/replica_errors.json and every compared point to replica_errors.csv. Try it small with e.g.
--replicas 4 --duration 20 --from 8 --tag _small. Full size: 16 reference runs of 20-30 s each (2 cores: ~5-15 min).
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
    ap.add_argument("--engine", default="reference")
    ap.add_argument("--replicas", type=int, default=8, help="replicas per ensemble (default 8)")
    ap.add_argument("--duration", type=float, default=None, help="t-dagger of every run (default: the case's, 250)")
    ap.add_argument("--from", dest="t_from", type=float, default=100.0, help="averaging from t-dagger (default 100)")
    ap.add_argument("--slices", type=int, default=12)
    ap.add_argument("--periods", type=int, default=None, help="rod periods of the window (default: the engine's)")
    ap.add_argument("--workers", type=int, default=None, help="local Dask workers (default: one per core)")
    ap.add_argument("--work", default="/tmp/granseg_bench_replica_errors")
    ap.add_argument("--seeds", default="1001,2002", help="base seeds of the two ensembles (default 1001,2002)")
    ap.add_argument("--tag", default="", help="suffix of the result files")
    args = ap.parse_args()
    seeds = tuple(int(s) for s in args.seeds.split(","))
    from granseg.bench.replica_errors import replica_error_calibration
    from granseg.cases import load_case
    from granseg.execution import Execution
    case = load_case(args.case)
    t_dagger = args.duration if args.duration is not None else float(case.t_dagger)
    t0 = time.time()
    summary, detail = replica_error_calibration(
        case, args.work, n_replicas=args.replicas, t_dagger=t_dagger, t_from=args.t_from, n_slices=args.slices,
        engine=args.engine, seeds=seeds, n_periods=args.periods, execution=Execution(workers=args.workers),
        say=lambda m: print(m, flush=True))
    summary.update(benchmark="replica-error calibration", host=platform.node(), cpus=os.cpu_count(),
                   total_wall_s=time.time() - t0, date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"replica_errors{args.tag}.json").write_text(json.dumps(summary, indent=1))
    detail.to_csv(RESULTS / f"replica_errors{args.tag}.csv", index=False, float_format="%.6g")
    print(f"rms z over {summary['n_points_replica']} profile points, ensembles of {args.replicas} replicas: "
          f"replica errors {summary['rmsz_replica']:.2f}, block errors {summary['rmsz_block']:.2f}")
    for k, v in summary.items():
        if k.startswith("rmsz_replica_"):
            q = k[len("rmsz_replica_"):]
            print(f"  {q:22s} rms z replica {v:5.2f}  block {summary['rmsz_block_' + q]:5.2f}  "
                  f"block/replica error {summary['block_over_replica_compared'].get(q, float('nan')):.2f}")
    print(f"wrote {RESULTS / f'replica_errors{args.tag}.json'}, {RESULTS / f'replica_errors{args.tag}.csv'}")


if __name__ == "__main__":
    main()
