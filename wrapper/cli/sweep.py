"""`granseg sweep CASE --vary KEY=V1,V2,... [--vary ...] --engine E [--replicas N] --out DIR`."""
from __future__ import annotations

from ..engines import engine_names
from ._common import add_case_argument, add_execution_arguments, execution_from, parse_knobs


def register(sub):
    p = sub.add_parser("sweep", help="run a case over a grid of case fields / settings (replicas on Dask) into a "
                                     "results table and segregation-map plots")
    add_case_argument(p)
    p.add_argument("--vary", action="append", metavar="KEY=V1,V2,...",
                   help="a case field as in case files (species.B.nu_window, experiment.U, pairs.acrylic-acrylic.e)"
                        " or an engine setting, and its values (repeatable: the points are every combination)")
    p.add_argument("--engine", default="reference", choices=engine_names(), help="simulation engine")
    from ..geometry import Scene
    p.add_argument("--scene", default="window", choices=Scene.kinds(), help="scene of every run")
    p.add_argument("--replicas", type=str, default="1",
                   help="independent replicas per point (>= 2 gives between-replica errors; default 1: block "
                        "errors of one run)")
    p.add_argument("--duration", type=str, default=None, help="t-dagger = t U / Y of every run (default: the "
                                                              "case's Table 2 value)")
    p.add_argument("--from", dest="t_from", type=str, default=None,
                   help="start of the averaging window, t-dagger (default: the second half of each run)")
    p.add_argument("--seed", type=str, default=12345, help="base seed (replica seeds are derived from it)")
    p.add_argument("--periods", type=int, default=None, help="window length in common rod periods")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="engine setting for every point (repeatable)")
    p.add_argument("--out", required=True, help="sweep folder (run the same command again to resume)")
    add_execution_arguments(p)
    p.set_defaults(func=_sweep)


def _sweep(args):
    from ..engines.settings import check_duration, check_seed
    from ..errors import GransegError
    from ..sweep import parse_vary, run_sweep
    knobs = parse_knobs(args.set)
    varies = parse_vary(args.vary, knobs)
    try:
        n = int(args.replicas)
    except ValueError:
        n = None
    if n is None or n < 1:
        raise GransegError(f"--replicas = {args.replicas!r} must be a whole number >= 1; fix: use e.g. --replicas 4")
    duration = None if args.duration is None else check_duration(args.duration)
    t_from = None if args.t_from is None else _check_from(args.t_from, duration)
    seed = check_seed(args.seed)
    execution = execution_from(args)
    sw = run_sweep(args.case, varies, args.engine, args.out, n_replicas=n, knobs=knobs, scene_kind=args.scene,
                   t_dagger=duration, seed=seed, n_periods=args.periods, execution=execution, t_from_dagger=t_from)
    df = sw.results
    cols = ["point", "status", "n_replicas", "n_steady", "seg_B", "seg_B_se", "theory_seg_B", "slip_cold", "slip_chain",
            "T_ratio", "nu_mean"]
    with _pd_options():
        print(df[cols].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    for f in sw.files:
        print(f"wrote {f}")
    bad = sw.failed_points
    if bad:
        notes = dict(zip(df.point, df.notes))
        for name in bad:
            print(f"granseg: point {name} not complete: {notes.get(name) or 'see its run directories'}")
        print(f"{len(bad)} of {len(df)} points not complete; run the same command again to retry them")
        return 1
    return 0


def _check_from(text, duration):
    import math
    from ..errors import GransegError
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v) or v < 0:
        raise GransegError(f"--from {text!r} must be a t-dagger >= 0; fix: e.g. --from 10, or leave it out")
    if duration is not None and v >= duration:
        raise GransegError(f"--from {v:g} is not before the end of the runs (--duration {duration:g}); fix: pass a "
                           "smaller --from, or leave it out (the second half of each run)")
    return v


def _pd_options():
    import pandas as pd
    return pd.option_context("display.width", 200, "display.max_columns", 20)
