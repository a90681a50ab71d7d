"""`granseg run CASE --engine E --scene window|track|box --duration TDAGGER --out RUN_DIR`, or with
`--replicas N` an ensemble of N independent replicas run as Dask tasks (granseg.ensemble), optionally extended
until the replica error of one profile is small enough (`--until-error phi=0.05`, granseg.convergence)."""
from __future__ import annotations

from ..cases import load_case
from ..engines import engine_names
from ..errors import GransegError
from ._common import add_case_argument, add_execution_arguments, execution_from, parse_knobs


def register(sub):
    p = sub.add_parser("run", help="simulate a case with one engine into a run directory (or, with --replicas N, "
                                   "an ensemble directory of N independent replicas)")
    add_case_argument(p)
    p.add_argument("--engine", default=None, choices=engine_names(),
                   help="simulation engine (default: reference, for the window, the track and the boxes; "
                        "--engine liggghts for the soft-sphere track)")
    from ..geometry import Scene
    p.add_argument("--scene", default="window", choices=Scene.kinds(),
                   help="periodic observation window (theory comparisons), full track (experiments) or fully "
                        "periodic box (homogeneous tests)")
    p.add_argument("--duration", type=str, default=None,
                   help="simulated t-dagger = t U / Y (default: the case's Table 2 value)")
    p.add_argument("--out", default=None, help="run directory (default runs/CASE-ENGINE-SCENE, with --replicas N "
                                               "runs/CASE-ENGINE-SCENE-xN)")
    p.add_argument("--seed", type=str, default=12345,
                   help="seed of the initial state (with --replicas: the base seed the replicas' seeds derive from)")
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
    p.add_argument("--from-track", default=None, metavar="RUN",
                   help="with --scene window: seed the window with the spheres of track run RUN's observation region "
                        "(the window's length of the lower straight centred on x1..x2, rod phases aligned; "
                        "docs/track.md) instead of a packing at the case's fractions")
    p.add_argument("--at", type=str, default=None, metavar="TDAGGER",
                   help="with --from-track: the track frame nearest this t-dagger (default: its last frame)")
    g = p.add_argument_group("replicas (docs/ensembles.md)")
    g.add_argument("--replicas", type=str, default="1",
                   help="independent replicas (seeds derived from --seed); N >= 2 makes an ensemble directory whose "
                        "analyses give between-replica errors; running the same command again resumes it")
    g.add_argument("--until-error", default=None, metavar="QUANTITY=X",
                   help="extend the replicas until the largest replica error of that profile (a profiles column, "
                        "in its own units, e.g. phi=0.05) is at most X and the run is steady; needs --replicas >= 4")
    g.add_argument("--max-duration", type=str, default=None, metavar="TDAGGER",
                   help="with --until-error: stop extending at this total t-dagger (and say it did not converge)")
    add_execution_arguments(p)
    p.set_defaults(func=_run)


def check_replicas(text):
    """--replicas as a whole number >= 1; raises GransegError naming the option and the fix."""
    try:
        n = int(str(text).strip())
    except ValueError:
        raise GransegError(f"--replicas {text!r} is not a whole number; fix: use e.g. --replicas 4") from None
    if n < 1:
        raise GransegError(f"--replicas = {n} must be >= 1; fix: use e.g. --replicas 4 (1 is a single run)")
    return n


def _run(args):
    from ..engines import get_engine
    from ..engines.settings import check_duration, check_seed
    # parsed here, not by argparse, so a bad value is one line naming the option and the fix
    args.duration = check_duration(args.duration)
    args.seed = check_seed(args.seed)
    n_replicas = check_replicas(args.replicas)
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
    until = _check_until_error(args, n_replicas, engine)
    _check_from_track(args, n_replicas)
    if n_replicas == 1:
        given = [o for o, v in (("--scheduler", args.scheduler), ("--cluster", args.cluster),
                                ("--workers", args.workers)) if v is not None]
        if given:
            raise GransegError(f"{given[0]} places the replicas of an ensemble on Dask, and this is one run; fix: "
                               f"add --replicas N (N >= 2), or remove {given[0]}")
        return _single(args, engine, knobs)
    execution = execution_from(args)
    case = load_case(args.case)
    from ..ensemble import run_ensemble
    ens = run_ensemble(case, engine, n_replicas, scene_kind=args.scene, t_dagger=args.duration, out=args.out,
                       knobs=knobs, seed=args.seed, n_periods=args.periods, overwrite=args.overwrite,
                       case_source=args.case, execution=execution, oversubscribe=args.oversubscribe)
    _print_ensemble(ens)
    if not ens.is_complete:
        print(f"run the same command again to finish the other replicas (the finished ones are reused); "
              f"`granseg status {ens.path}` lists them")
        return 1
    if until is not None:
        from ..convergence import until_error
        quantity, target = until
        conv = until_error(ens, quantity, target, max_t_dagger=args.max_duration, execution=execution)
        state = "converged" if conv.converged else "not converged"
        print(f"{ens.path}: --until-error {quantity}={target:g} {state} at t-dagger {conv.t_dagger:.4g} "
              f"(largest replica error {conv.max_error:.3g}, {len(conv.rounds)} round(s)): {conv.reason}")
        if not ens.is_complete:
            _print_ensemble(ens)
            return 1
    print(f"analyse with between-replica errors: granseg profiles {ens.path}")
    return 0


def _check_until_error(args, n_replicas, engine):
    """(quantity, target) of --until-error, or None; with --max-duration checked too. Before anything runs."""
    if args.until_error is None:
        if args.max_duration is not None:
            raise GransegError("--max-duration caps the extensions of --until-error; fix: add --until-error "
                               "QUANTITY=X, or remove --max-duration (--duration sets a fixed run length)")
        return None
    from ..engines.settings import check_duration
    if n_replicas < 4:
        raise GransegError(f"--until-error needs errors from at least 4 replicas, got --replicas {n_replicas}; "
                           "fix: use --replicas 4 or more")
    from ..engines import get_engine
    from ..engines.base import Engine
    if type(get_engine(engine)).prepare_extension is Engine.prepare_extension:
        raise GransegError(f"--until-error extends the replicas, and engine '{engine}' cannot continue a run; fix: "
                           "use --engine reference or liggghts, or remove --until-error and give --duration")
    from ..convergence import parse_until_error
    quantity, target = parse_until_error(args.until_error)
    if args.max_duration is not None:
        args.max_duration = check_duration(args.max_duration, option="--max-duration")
        if args.duration is not None and args.max_duration <= args.duration:
            raise GransegError(f"--max-duration {args.max_duration:g} is not beyond --duration {args.duration:g}, "
                               "so --until-error could never extend; fix: give a longer --max-duration")
    return quantity, target


def _check_from_track(args, n_replicas):
    """--from-track / --at: only together, only for one window run; --at a finite number."""
    if args.from_track is None:
        if args.at is not None:
            raise GransegError("--at picks the frame of a track run given with --from-track; fix: add --from-track "
                               "RUN, or remove --at")
        return
    from ..geometry.seed import check_scene_kind
    check_scene_kind(args.scene)
    if n_replicas != 1:
        raise GransegError("--from-track gives one state (the track's sample), so replicas would be identical; fix: "
                           "remove --replicas, or seed one window per track frame with --at")
    if args.at is not None:
        try:
            args.at = float(args.at)
        except ValueError:
            raise GransegError(f"--at {args.at!r} is not a number; fix: give a t-dagger of the track run, "
                               "e.g. --at 200") from None


def _from_track(args, case, periods):
    """(state, scene, record fields) of a window seeded from the track run of --from-track."""
    from ..geometry import window_scene
    from ..geometry.seed import describe, open_track_run, seed_window_from_track
    trk = open_track_run(args.from_track)
    if trk.record.get("case_digest") and trk.record["case_digest"] != case.digest():
        raise GransegError(f"--from-track {args.from_track}: the track run is of case "
                           f"'{trk.case.name}' (or a changed copy), not '{case.name}'; fix: give the track run's "
                           f"own case, granseg run {trk.case.name} --from-track ...")
    sample = seed_window_from_track(trk, window_scene(case, n_periods=periods), at_tdagger=args.at)
    print(describe(sample.info))
    return sample.state, sample.scene, {"from_track": sample.info}


def _single(args, engine, knobs):
    from ..ensemble import is_ensemble
    from ..runner import run
    if args.out and is_ensemble(args.out) and not args.overwrite:
        raise GransegError(f"--out {args.out} holds an ensemble, not a single run; fix: add its --replicas N to "
                           "resume it, choose another folder, or pass --overwrite to replace it")
    case = load_case(args.case)
    state = scene = extra = None
    if args.from_track is not None:
        state, scene, extra = _from_track(args, case, args.periods)
    rd = run(case, engine, scene_kind=args.scene, t_dagger=args.duration, out=args.out, knobs=knobs,
             seed=args.seed, n_periods=args.periods, overwrite=args.overwrite, oversubscribe=args.oversubscribe,
             case_source=args.case, state=state, scene=scene, record_extra=extra)
    st = rd.record.get("stats", {})
    print(f"{rd.path}: {rd.status}, {rd.n_frames} frames, wall time {st.get('wall_time_s', float('nan')):.1f} s")
    return 0


def _print_ensemble(ens):
    wall = ens.stats["wall_time_s"]
    print(f"{ens.path}: ensemble {ens.describe_status()}; {ens.record['engine']} {ens.record.get('scene_kind', '')} "
          f"runs to t-dagger {ens.record['t_dagger']:g}, run time {wall:.1f} s summed over the replicas")
