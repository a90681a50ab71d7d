"""Speed-accuracy chart: cost vs deviation from a converged hard-sphere reference on the periodic window.

    .venv/bin/python benchmarks/bench_accuracy.py [--case test-II] [--duration 3] [--from 1] [--engine ...]

Same sweep as `granseg bench accuracy` (granseg.bench.accuracy.DEFAULT_POINTS); runs go to --work (reused when
their inputs match), the table and chart to benchmarks/results/accuracy_<case>.csv/.png and a JSON summary.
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
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--from", dest="t_from", type=float, default=1.0)
    ap.add_argument("--engine", default="liggghts,yade,reference")
    ap.add_argument("--work", default="/tmp/granseg_bench_accuracy")
    ap.add_argument("--point", action="append", metavar="ENGINE:KEY=VAL,KEY=VAL",
                    help="sweep these points instead of the default sweep (repeatable)")
    ap.add_argument("--no-impacts", action="store_true")
    ap.add_argument("--tag", default="", help="suffix of the result files")
    ap.add_argument("--replicas", type=int, default=1,
                    help="reference and noise floor as ensembles of N replicas (between-replica errors)")
    ap.add_argument("--workers", type=int, default=None, help="local Dask workers for the ensembles")
    args = ap.parse_args()
    from granseg.bench.accuracy import DEFAULT_POINTS, Point, accuracy_sweep, plot_chart
    from granseg.cases import load_case
    from granseg.execution import Execution
    case = load_case(args.case)
    engines = args.engine.split(",")
    t0 = time.time()
    points = [Point.parse(p) for p in args.point] if args.point else [p for p in DEFAULT_POINTS if p.engine in engines]
    df = accuracy_sweep(case, args.work, points, t_dagger=args.duration, t_from=args.t_from,
                        impacts=not args.no_impacts, progress=lambda m: print(m, flush=True),
                        replicas=args.replicas, execution=Execution(workers=args.workers))
    RESULTS.mkdir(exist_ok=True)
    df.assign(knobs=df.knobs.map(json.dumps)).to_csv(RESULTS / f"accuracy_{case.name}{args.tag}.csv", index=False)
    plot_chart(df, RESULTS / f"accuracy_{case.name}{args.tag}.png",
               f"{case.name} window, t+ = {args.duration:g} (profiles from {args.t_from:g}), "
               + ("one initial state" if args.replicas == 1 else f"reference: {args.replicas} replicas"))
    summary = dict(benchmark="speed-accuracy", case=case.name, t_dagger=args.duration, t_from=args.t_from,
                   replicas=args.replicas,
                   host=platform.node(), cpus=os.cpu_count(), total_wall_s=time.time() - t0,
                   date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                   rows=json.loads(df.to_json(orient="records")))
    (RESULTS / f"accuracy_{case.name}{args.tag}.json").write_text(json.dumps(summary, indent=1))
    cols = ["label", "wall_s_per_tdagger", "rmsz", "mean_overlap", "multi_contact_fraction", "impact_e_err",
            "impact_beta_err", "pareto"]
    print(df[[c for c in cols if c in df]].to_string(index=False, float_format=lambda v: f"{v:.4g}"))


if __name__ == "__main__":
    main()
