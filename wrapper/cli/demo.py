"""`granseg demo [--quick] [--out DIR]`: the main job on built-in defaults (see wrapper/demo.py).

Exit status: 0 every step succeeded; 1 the report was written but some steps failed (each is shown in the report,
and a one-line summary is printed); 2 bad input, refused before anything is written; 130 interrupted (Ctrl-C).
"""
from __future__ import annotations

import sys

from ..demo import DURATIONS
from ._common import parse_engine_knobs

#: exit status of a demo whose report was written but some of whose steps failed
PARTLY_FAILED = 1


def register(sub):
    p = sub.add_parser("demo", help="Test II from one reference-DEM track run: Figs 3-5, the observation region's "
                                    "fractions, the window seeded from the track with the theory (Fig 6), the "
                                    "engines cross-check, renders and an HTML report",
                       description="Runs the main job and writes OUT/report.html. A step that fails is shown in the "
                                   "report and the rest goes on. Exit status: 0 all done, 1 report written but some "
                                   "steps failed, 2 bad input (nothing written), 130 interrupted.")
    p.add_argument("--case", default="test-II", help="case (default test-II)")
    p.add_argument("--quick", action="store_true", help="short runs: a few minutes on 2 cores")
    p.add_argument("--out", default="granseg-demo", help="output folder (default granseg-demo)")
    p.add_argument("--engines", default=None,
                   help="cross-check engines, comma-separated (default reference and each installed external "
                        "engine: liggghts, yade)")
    # durations are parsed by granseg, not argparse, so a bad value is one line naming the option
    full, quick = DURATIONS["full"], DURATIONS["quick"]
    p.add_argument("--track-duration", default=None, metavar="TDAGGER",
                   help=f"reference DEM track run, t-dagger (default {full['track']:g}; {quick['track']:g} with "
                        "--quick); it also writes the camera's images of the observation region at 1/F")
    p.add_argument("--duration", default=None, metavar="TDAGGER",
                   help=f"window seeded from the track, t-dagger (default {full['window']:g}; {quick['window']:g} "
                        "with --quick)")
    p.add_argument("--crosscheck-duration", default=None, metavar="TDAGGER",
                   help=f"cross-check runs, t-dagger for every engine (default {full['crosscheck']:g}; "
                        f"{quick['crosscheck']:g} with --quick)")
    p.add_argument("--set", action="append", metavar="ENGINE.KEY=VALUE",
                   help="engine setting for every run of that engine, e.g. liggghts.dt_factor=0.02 (repeatable)")
    p.add_argument("--no-reuse", action="store_true", help="recompute even finished identical runs")
    p.set_defaults(func=_demo)


def _demo(args):
    from ..demo import DURATION_OPTIONS, demo
    from ..engines.settings import check_duration
    engines = [e.strip() for e in args.engines.split(",")] if args.engines else None
    knobs = parse_engine_knobs(args.set)
    given = {"track": args.track_duration, "window": args.duration,
             "crosscheck": args.crosscheck_duration}
    durations = {k: check_duration(v, DURATION_OPTIONS[k]) for k, v in given.items() if v is not None}
    res = demo(args.case, args.out, quick=args.quick, engines=engines, reuse=not args.no_reuse,
               durations=durations, knobs=knobs)
    print(f"report: {res.report.absolute()}")
    if res.failures:
        print(f"granseg: {res.summary()}", file=sys.stderr)
        return PARTLY_FAILED
    return 0
