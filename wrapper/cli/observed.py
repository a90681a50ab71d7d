"""`granseg observed TRACK_RUN`: species volume fractions of a track run's observation region (x1..x2 of the lower
straight) with block errors, against the Fig 6 caption (the case's nu_window)."""
from __future__ import annotations


def register(sub):
    p = sub.add_parser("observed", help="species volume fractions of a track run's observation region, with errors, "
                                        "against the Fig 6 caption")
    p.add_argument("run_dir", help="track run directory (granseg run CASE --scene track)")
    p.add_argument("--from", dest="t_from", type=float, default=None, metavar="TDAGGER",
                   help="start of the averaging window in t-dagger (default: second half of the run)")
    p.add_argument("--to", dest="t_to", type=float, default=None, metavar="TDAGGER",
                   help="end of the averaging window in t-dagger (default: the last frame)")
    p.add_argument("--blocks", type=int, default=10, help="time blocks for the error bars (default 10)")
    p.add_argument("--json", action="store_true", help="print the result as JSON instead of a table")
    p.add_argument("--source", choices=("auto", "observed", "frames"), default="auto",
                   help="what to read: the run's observed series (the observation region at the camera rate, reference "
                        "track runs) when it has one, else its frames (auto, default); or force one")
    p.set_defaults(func=_observed)


def _observed(args):
    import json
    from ..analysis.observed import observed_fractions
    from ..errors import GransegError
    if args.blocks < 2:
        raise GransegError(f"--blocks {args.blocks}: an error needs at least 2 blocks; fix: use --blocks 10")
    res = observed_fractions(args.run_dir, t_from_dagger=args.t_from, t_to_dagger=args.t_to, n_blocks=args.blocks,
                             source=args.source)
    if args.json:
        print(json.dumps(res.to_dict(), indent=1))
    else:
        print("\n".join(res.table()))
    return 0
