"""`granseg run CASE --engine E --scene window|track|box --duration TDAGGER --out RUN_DIR`."""
from __future__ import annotations

from ..cases import load_case
from ..engines import engine_names
from ..errors import GransegError
from ._common import add_case_argument, parse_knobs


def register(sub):
    p = sub.add_parser("run", help="simulate a case with one engine into a run directory")
    add_case_argument(p)
    p.add_argument("--engine", default=None, choices=engine_names(),
                   help="simulation engine (default: reference for the window, liggghts for the track)")
    from ..geometry import Scene
    p.add_argument("--scene", default="window", choices=Scene.kinds(),
                   help="periodic observation window (theory comparisons), full track (experiments) or fully "
                        "periodic box (homogeneous tests)")
    p.add_argument("--duration", type=str, default=None,
                   help="simulated t-dagger = t U / Y (default: the case's Table 2 value)")
    p.add_argument("--out", default=None, help="run directory (default runs/CASE-ENGINE-SCENE)")
    p.add_argument("--seed", type=str, default=12345, help="seed of the initial state")
    p.add_argument("--periods", type=int, default=None,
                   help="window length in common rod periods (default: nearest to the paper's 34 mm)")
    p.add_argument("--np", type=int, default=None,
                   help="MPI ranks (LIGGGHTS) / threads (YADE); default 1, and up to 2 for a LIGGGHTS track run "
                        "(measured 1.92x faster on 2 ranks, docs/benchmarks.md)")
    p.add_argument("--oversubscribe", action="store_true",
                   help="allow --np above this machine's core count (not needed with GRANSEG_*_COMMAND)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="engine setting (repeatable); `granseg settings ENGINE` lists them with defaults and ranges")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run directory")
    p.set_defaults(func=_run)


def _run(args):
    from ..engines import get_engine
    from ..engines.settings import check_duration, check_seed
    from ..runner import run
    # parsed here, not by argparse, so a bad value is one line naming the option and the fix
    args.duration = check_duration(args.duration)
    args.seed = check_seed(args.seed)
    knobs = parse_knobs(args.set)
    # the cheapest engine that can do the scene: the registry lists them cheapest first (docs/benchmarks.md)
    engine = args.engine or next((n for n in engine_names() if args.scene in get_engine(n).scenes), "reference")
    if args.np is not None:
        if args.np < 1:
            raise GransegError(f"--np = {args.np} must be >= 1 (MPI ranks / threads); fix: use --np 1")
        if "np" not in get_engine(engine).schema:
            raise GransegError(f"--np: engine '{engine}' runs on one core and has no ranks or threads to set; "
                               "fix: remove --np")
        if "np" in knobs:
            raise GransegError("--np and --set np= both given; fix: give only one of them")
        knobs["np"] = args.np
    knobs = {**get_engine(engine).scene_knobs(args.scene), **knobs}
    case = load_case(args.case)
    rd = run(case, engine, scene_kind=args.scene, t_dagger=args.duration, out=args.out, knobs=knobs,
             seed=args.seed, n_periods=args.periods, overwrite=args.overwrite, oversubscribe=args.oversubscribe,
             case_source=args.case)
    st = rd.record.get("stats", {})
    print(f"{rd.path}: {rd.status}, {rd.n_frames} frames, wall time {st.get('wall_time_s', float('nan')):.1f} s")
    return 0
