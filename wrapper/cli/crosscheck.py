"""`granseg crosscheck CASE --engines reference,liggghts[,yade] [--duration TDAGGER] [--scene window|track]`."""
from __future__ import annotations

import math
import sys

from ..cases import load_case
from ..errors import GransegError
from ._common import add_case_argument, add_execution_arguments, execution_from, parse_engine_knobs


def register(sub):
    p = sub.add_parser("crosscheck", help="run the periodic window (or the whole track) in several engines from "
                                          "one initial state and compare their profiles in units of the combined "
                                          "standard error")
    add_case_argument(p)
    p.add_argument("--scene", default="window", metavar="{window,track}",
                   help="window (default): the periodic window's profiles; track: the whole race track, comparing "
                        "the development curve along the loop, the observation region's profiles (x1..x2) and "
                        "the cost per sphere per t-dagger")
    p.add_argument("--engines", default="reference,liggghts",
                   help="comma-separated engines; the first is the reference of the comparison")
    p.add_argument("--duration", type=str, default=None,
                   help="simulated t-dagger for every engine (default 30 for the window, 1 for the track: a LIGGGHTS "
                        "track run of Test II costs minutes per t-dagger)")
    p.add_argument("--from", dest="t_from", type=float, default=None, metavar="TDAGGER",
                   help="start of the averaging window (default: second half of the runs)")
    p.add_argument("--slices", type=int, default=12, help="slices across the gap (default 12)")
    p.add_argument("--bin-width", type=str, default="0.02", metavar="M",
                   help="track only: bin length along the loop of the development curve [m] (default 0.02)")
    p.add_argument("--seed", type=str, default=12345)
    p.add_argument("--set", action="append", metavar="ENGINE.KEY=VALUE",
                   help="engine setting, e.g. liggghts.dt_factor=0.02 (repeatable)")
    p.add_argument("--out", default=None, help="output folder (default runs/crosscheck-CASE, with --scene track "
                                              "runs/crosscheck-track-CASE)")
    p.add_argument("--no-reuse", action="store_true", help="rerun even if identical finished runs exist")
    p.add_argument("--replicas", type=str, default="1", metavar="N",
                   help="independent replicas per engine (the same N seeds in every engine; default 1): the "
                        "profiles are compared with between-replica errors")
    add_execution_arguments(p)
    p.set_defaults(func=_crosscheck)


#: the cross-check of each scene: default duration [t-dagger] and whether it takes replicas (the window's, with
#: between-replica errors) or runs one run per engine (the track's, block errors; _track)
SCENES = {"window": {"tdagger": 30.0, "replicas": True}, "track": {"tdagger": 1.0, "replicas": False}}


def _crosscheck(args):
    from ..crosscheck import crosscheck
    from ..engines.settings import check_duration, check_replicas, check_seed
    # parsed here, not by argparse, so a bad value is one line naming the option and the fix
    if args.scene not in SCENES:
        raise GransegError(f"--scene = {args.scene!r} is not a cross-check scene; fix: use --scene window or "
                           "--scene track")
    spec = SCENES[args.scene]
    args.duration = check_duration(args.duration if args.duration is not None else spec["tdagger"])
    args.seed = check_seed(args.seed)
    if args.t_from is not None and not (math.isfinite(args.t_from) and 0 <= args.t_from < args.duration):
        raise GransegError(f"--from = {args.t_from!r} must be a t-dagger in [0, --duration = {args.duration:g}); "
                           "fix: use e.g. --from 10, or leave it out (second half of the runs)")
    if args.slices < 2:
        raise GransegError(f"--slices = {args.slices} must be >= 2 (slices across the gap); fix: use e.g. --slices 12")
    replicas = check_replicas(args.replicas)
    try:
        bin_width = float(args.bin_width)
    except ValueError:
        bin_width = float("nan")
    if not (math.isfinite(bin_width) and bin_width > 0):
        raise GransegError(f"--bin-width = {args.bin_width!r} must be a length > 0 in metres; fix: use e.g. "
                           "--bin-width 0.02")
    if not spec["replicas"] and replicas != 1:
        raise GransegError(f"--replicas {replicas} is for the window; the track cross-check runs one run per "
                           "engine (block errors); fix: leave --replicas out with --scene track")
    execution = execution_from(args)
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]
    knobs = parse_engine_knobs(args.set)
    for eng, kv in knobs.items():
        if eng not in engines:
            key = next(iter(kv))
            raise GransegError(f"--set {eng}.{key}={kv[key]}: engine '{eng}' is not in --engines "
                               f"{','.join(engines)}; fix: use one of {', '.join(f'{e}.{key}' for e in engines)}")
    case = load_case(args.case)
    if not spec["replicas"]:
        return _track(args, case, engines, knobs, bin_width)
    res = crosscheck(case, engines, args.duration, args.out or f"runs/crosscheck-{case.name}", knobs=knobs,
                     seed=args.seed, t_from_dagger=args.t_from, n_slices=args.slices, reuse=not args.no_reuse,
                     replicas=replicas, execution=execution)
    for e, rd in res.runs.items():
        st = rd.stats if hasattr(rd, "n_replicas") else rd.record.get("stats", {})
        reps = f" ({rd.n_replicas} replicas)" if hasattr(rd, "n_replicas") else ""
        print(f"{e:10s} {rd.path}{reps}  wall {st.get('wall_time_s', float('nan')):8.1f} s")
    for line in res.verdict:
        print(line)
    if res.figure is not None:
        print(f"wrote {res.figure}" + (f" and {res.figure.parent / 'crosscheck_summary.csv'}" if len(res.summary)
                                       else ""))
    if res.failures:   # the engines that finished were compared; exit 1: partly failed
        print(f"granseg: crosscheck partly failed: {', '.join(res.failures)} failed (see above)", file=sys.stderr)
        return 1
    return 0


def _track(args, case, engines, knobs, bin_width):
    from ..crosscheck import crosscheck_track
    res = crosscheck_track(case, engines, args.duration, args.out or f"runs/crosscheck-track-{case.name}",
                           knobs=knobs, seed=args.seed, t_from_dagger=args.t_from, n_slices=args.slices,
                           bin_width=bin_width, reuse=not args.no_reuse)
    for e, rd in res.runs.items():
        print(f"{e:10s} {rd.path}  wall {rd.record.get('stats', {}).get('wall_time_s', float('nan')):8.1f} s")
    for line in res.verdict:
        print(line)
    for fig in res.figures:
        print(f"wrote {fig}")
    if res.failures:
        print(f"granseg: crosscheck partly failed: {', '.join(res.failures)} failed (see above)", file=sys.stderr)
        return 1
    return 0
