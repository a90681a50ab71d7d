"""`granseg demo [--quick] [--out DIR]`: the main job on built-in defaults (see wrapper/demo.py)."""
from __future__ import annotations


def register(sub):
    p = sub.add_parser("demo", help="Test II window: reference DEM, LIGGGHTS (and YADE) cross-check, profiles, "
                                    "theory overlay, renders and an HTML report")
    p.add_argument("--case", default="test-II", help="case (default test-II)")
    p.add_argument("--quick", action="store_true", help="short runs: a few minutes on 2 cores")
    p.add_argument("--out", default="granseg-demo", help="output folder (default granseg-demo)")
    p.add_argument("--engines", default=None,
                   help="cross-check engines, comma-separated (default reference,liggghts[,yade if installed])")
    p.add_argument("--no-reuse", action="store_true", help="recompute even finished identical runs")
    p.set_defaults(func=_demo)


def _demo(args):
    from ..demo import demo
    engines = [e.strip() for e in args.engines.split(",")] if args.engines else None
    res = demo(args.case, args.out, quick=args.quick, engines=engines, reuse=not args.no_reuse)
    print(f"report: {res.report}")
    return 0
