"""`granseg bench accuracy|stability|track ...`: speed against accuracy and where each method fails (granseg.bench)."""
from __future__ import annotations

import json
from pathlib import Path

from ..errors import GransegError
from ._common import add_execution_arguments, execution_from


def register(sub):
    p = sub.add_parser("bench", help="speed-accuracy chart and stability map of the engines, and the window against the full track")
    bsub = p.add_subparsers(dest="bench_command", metavar="BENCH")

    a = bsub.add_parser("accuracy", help="cost vs accuracy on the periodic window, Pareto front (CSV, PNG)")
    a.add_argument("--case", default="test-II", help="built-in case name or TOML path (default test-II)")
    a.add_argument("--out", required=True, help="output folder (runs are kept there and reused)")
    a.add_argument("--engine", default="liggghts,yade,reference", help="comma-separated engines to sweep")
    a.add_argument("--duration", type=float, default=3.0, help="t-dagger of every run (default 3)")
    a.add_argument("--from", dest="t_from", type=float, default=1.0,
                   help="average profiles from this t-dagger (default 1)")
    a.add_argument("--slices", type=int, default=12, help="transverse slices of the profiles (default 12)")
    a.add_argument("--no-impacts", action="store_true", help="skip the impact-level errors of each point")
    a.add_argument("--replicas", type=int, default=1, metavar="N",
                   help="run the reference and the noise floor as ensembles of N independent replicas, so they "
                        "carry between-replica errors (default 1: single runs, block errors)")
    add_execution_arguments(a)
    a.set_defaults(func=_accuracy)

    s = bsub.add_parser("stability", help="run the stability probes; table of which detection fired (CSV)")
    s.add_argument("--out", default=None, help="output folder (required unless --list)")
    s.add_argument("--probe", action="append", metavar="NAME", help="run only these probes (repeatable)")
    s.add_argument("--list", action="store_true", help="list the probes and exit")
    s.set_defaults(func=_stability)

    t = bsub.add_parser("track", help="periodic window vs a finished full-track run, developed profiles (CSV, PNG)")
    t.add_argument("run", help="run directory of a complete LIGGGHTS track run (granseg run CASE --scene track)")
    t.add_argument("--out", required=True, help="output folder (the window runs are kept in OUT/runs and reused)")
    t.add_argument("--periods", type=int, default=4, help="window length in common rod periods (default 4)")
    t.add_argument("--from", dest="t_from", type=float, default=None,
                   help="average from this t-dagger (default: the second half of the track run)")
    t.add_argument("--slices", type=int, default=12, help="transverse slices of the profiles (default 12)")
    t.set_defaults(func=_track)
    p.set_defaults(func=lambda args: (p.print_help(), 1)[1])


def _accuracy(args):
    from ..bench.accuracy import DEFAULT_POINTS, accuracy_sweep, plot_chart
    from ..cases import load_case
    engines = [e.strip() for e in args.engine.split(",") if e.strip()]
    known = {p.engine for p in DEFAULT_POINTS}
    bad = [e for e in engines if e not in known]
    if bad or not engines:
        raise GransegError(f"--engine: unknown engine(s) {bad or engines}; choose from {', '.join(sorted(known))}")
    if args.replicas < 1:
        raise GransegError(f"--replicas = {args.replicas} must be >= 1; fix: use e.g. --replicas 4")
    execution = execution_from(args)
    case = load_case(args.case)
    points = [p for p in DEFAULT_POINTS if p.engine in engines]
    from ..outdir import claim
    out = claim(args.out, "bench")
    df = accuracy_sweep(case, out, points, t_dagger=args.duration, t_from=args.t_from, n_slices=args.slices,
                        impacts=not args.no_impacts, progress=lambda m: print(m, flush=True),
                        replicas=args.replicas, execution=execution)
    csv_path = out / f"accuracy_{case.name}.csv"
    df.assign(knobs=df.knobs.map(json.dumps)).to_csv(csv_path, index=False)
    png = plot_chart(df, out / f"accuracy_{case.name}.png",
                     f"{case.name} window, t+ = {args.duration:g} (profiles from {args.t_from:g}), "
                     + ("one initial state" if args.replicas == 1 else f"reference: {args.replicas} replicas"))
    cols = [c for c in ("label", "wall_s_per_tdagger", "rmsz", "mean_overlap", "multi_contact_fraction",
                        "impact_e_err", "impact_beta_err", "pareto") if c in df]
    print(df[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print("errors: reference and noise floor " + (f"between {args.replicas} replicas" if args.replicas > 1 else
                                                  "block (time) of one run") + "; sweep points: block (time) of "
          "one run each")
    print(f"wrote {csv_path} and {png}")
    return 0


def _stability(args):
    from ..bench.calibrate import write_csv
    from ..bench.stability import DEFAULT_PROBES, stability_map
    if args.list:
        for p in DEFAULT_PROBES:
            print(f"{p.name:24s} {p.engine:9s} {p.case:8s} knobs={p.knobs} changes={p.changes} "
                  f"t+={p.t_dagger:g}  probes: {p.expect}")
        return 0
    if not args.out:
        raise GransegError("granseg bench stability needs --out DIR (or --list to see the probes)")
    names = set(args.probe or [])
    unknown = names - {p.name for p in DEFAULT_PROBES}
    if unknown:
        raise GransegError(f"--probe: unknown probe(s) {sorted(unknown)}; see granseg bench stability --list")
    from ..outdir import claim
    claim(args.out, "bench")
    rows = stability_map(DEFAULT_PROBES, Path(args.out) / "runs", names=names or None,
                         progress=lambda m: print(m, flush=True))
    path = write_csv(Path(args.out) / "stability.csv",
                     [{k: (json.dumps(v) if isinstance(v, dict) else v) for k, v in r.items()} for r in rows])
    for r in rows:
        flag = f"  MISSED: {r['undetected']}" if r["undetected"] else ""
        print(f"{r['name']:24s} {r['status']:11s} {r['detected_by'] or '-':36s} t+={r['t_dagger_reached']:.3g} "
              f"E/E0={r['energy_growth']:.3g} max ovl={100 * r['max_overlap']:.3g}%{flag}")
    print(f"wrote {path}")
    return 0


def _track(args):
    from ..bench.scene import format_window_vs_track, window_vs_track, write_window_vs_track
    from ..outdir import claim
    claim(args.out, "bench")
    res = window_vs_track(args.run, Path(args.out) / "runs", n_periods=args.periods, t_from=args.t_from,
                          n_slices=args.slices, progress=lambda m: print(m, flush=True))
    paths = write_window_vs_track(res, args.out)
    print(format_window_vs_track(res))
    print("wrote", *paths)
    return 0
