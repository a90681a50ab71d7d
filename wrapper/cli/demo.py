"""`granseg demo [--quick] [--out DIR]`: the main job on built-in defaults (see wrapper/demo.py).

Exit status: 0 every step succeeded; 1 the report was written but some steps failed (each is shown in the report,
and a one-line summary is printed); 2 bad input, refused before anything is written; 130 interrupted (Ctrl-C).
"""
from __future__ import annotations

import sys

from ._common import parse_engine_knobs

#: exit status of a demo whose report was written but some of whose steps failed
PARTLY_FAILED = 1


def register(sub):
    p = sub.add_parser("demo", help="Test II window: reference DEM, LIGGGHTS (and YADE) cross-check, profiles, "
                                    "theory overlay, renders and an HTML report",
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
    p.add_argument("--duration", default=None, metavar="TDAGGER",
                   help="reference DEM run, t-dagger (default 250; 40 with --quick)")
    p.add_argument("--crosscheck-duration", default=None, metavar="TDAGGER",
                   help="cross-check runs, t-dagger for every engine (default 20; 4 with --quick)")
    p.add_argument("--set", action="append", metavar="ENGINE.KEY=VALUE",
                   help="engine setting for every run of that engine, e.g. liggghts.dt_factor=0.02 (repeatable)")
    p.add_argument("--no-reuse", action="store_true", help="recompute even finished identical runs")
    p.set_defaults(func=_demo)



def _demo(args):
    from ..demo import DURATIONS, demo
    from ..engines.settings import check_duration
    engines = [e.strip() for e in args.engines.split(",")] if args.engines else None
    knobs = parse_engine_knobs(args.set)
    t_ref, t_cross = DURATIONS["quick" if args.quick else "full"]
    durations = (t_ref if args.duration is None else check_duration(args.duration),
                 t_cross if args.crosscheck_duration is None else check_duration(args.crosscheck_duration,
                                                                                 "--crosscheck-duration"))
    res = demo(args.case, args.out, quick=args.quick, engines=engines, reuse=not args.no_reuse,
               durations=durations, knobs=knobs)
    print(f"report: {res.report.absolute()}")
    if res.failures:
        print(f"granseg: {res.summary()}", file=sys.stderr)
        return PARTLY_FAILED
    return 0
