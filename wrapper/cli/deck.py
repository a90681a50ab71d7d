"""`granseg deck CASE --engine liggghts --scene window|track --out DIR`: render an engine's input without running it;
`granseg extend RUN_DIR --duration TDAGGER`: continue a run from its last restart file to a longer duration (an
ensemble directory: every replica, as Dask tasks, granseg.ensemble.extend_ensemble).

`deck` runs the runner's checks (`granseg.runner.preflight`) and the adapter's `stage` (precompute and prepare:
what `Engine.calculate` does before it executes), so every engine with a `prepare_<scene>` method (LIGGGHTS, YADE, ...) gets the command for
free. DIR becomes a run directory whose record says it was only
rendered; `input/` holds the deck, data file, meshes and initial.npz. `extend` works for engines whose adapter
has `prepare_extension`: LIGGGHTS window runs (from restart/window_<step>.restart) and track runs (from
dump/track_<step>.restart, resuming the chain at that pitch cycle; the deck goes to input/continue_<step>/), and
reference DEM runs (from the last frame, which holds the whole state). Killed, failed and interrupted runs continue
from their last complete state; each extension is a segment of the run's history.
"""
from __future__ import annotations

from pathlib import Path

from ..cases import load_case
from ..engines import engine_names
from ..outdir import check_claim
from ._common import add_case_argument, add_execution_arguments, execution_from, parse_knobs


def register(sub):
    p = sub.add_parser("deck", help="render an engine's deck/script (and inputs) into a folder without running it")
    add_case_argument(p)
    p.add_argument("--engine", default="liggghts", choices=engine_names(), help="engine whose input to render")
    from ..geometry import Scene
    p.add_argument("--scene", default="window", choices=Scene.kinds(),
                   help="the scene (periodic window, full track, periodic box)")
    p.add_argument("--out", required=True, help="folder to write (becomes a run directory, not run)")
    p.add_argument("--duration", default=None,
                   help="simulated t-dagger = t U / Y (default: the case's Table 2 value)")
    p.add_argument("--seed", default=12345, help="seed of the initial state (a whole number >= 0)")
    p.add_argument("--periods", type=int, default=None, help="window length in common rod periods")
    p.add_argument("--np", type=int, default=None, help="MPI ranks / threads the deck is prepared for")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="engine setting (repeatable)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run directory")
    p.set_defaults(func=_deck)
    e = sub.add_parser("extend", help="continue a run (LIGGGHTS, reference DEM) from its last complete state to a "
                                      "longer duration")
    e.add_argument("run_dir", help="run directory written by `granseg run`, or an ensemble directory (`--replicas "
                                   "N`: every replica is extended)")
    e.add_argument("--duration", required=True, help="new total simulated t-dagger = t U / Y from t = 0")
    add_execution_arguments(e)
    e.set_defaults(func=_extend)


def render_deck(case, engine, scene_kind, out, t_dagger=None, knobs=None, seed=12345, n_periods=None,
                overwrite=False):
    """Render `engine`'s input for `case` into the run directory `out` without running; returns (RunDir, deck path
    or None). The run's own checks (granseg.runner.preflight) come first, except the core count and the engine
    binary: a deck may be meant for a larger machine (an engine whose input needs its binary, e.g. YADE's rod
    calibration, still says so)."""
    from ..engines.base import Job
    from ..initial import make_initial_state
    from ..rundir import RunDir
    from ..runner import preflight
    pre = preflight(case, engine, scene_kind, t_dagger, knobs, seed, n_periods, progress=False, oversubscribe=True,
                    check_binary=False)
    eng = pre.engine
    check_claim(out, overwrite=overwrite, busy_file="record.json")
    state = make_initial_state(case, pre.scene, seed=seed)
    rd = RunDir.create(out, case=case, engine=eng.name, scene=pre.scene, knobs=pre.knobs, seed=seed,
                       engine_version="", duration_s=pre.duration_s, t_dagger=pre.t_dagger, overwrite=overwrite,
                       knobs_set=pre.knobs_set)
    state.save(rd.input_dir / "initial.npz")
    deck = eng.stage(rd, Job(case, pre.scene, state, pre.duration_s, pre.knobs), progress=False).input_file(rd)
    rd.update(message="rendered by `granseg deck`; not run")
    return rd, Path(deck) if deck else None


def _deck(args):
    case = load_case(args.case)
    knobs = parse_knobs(args.set)
    if args.np is not None:
        knobs["np"] = args.np
    rd, deck = render_deck(case, args.engine, args.scene, args.out, t_dagger=args.duration, knobs=knobs,
                           seed=args.seed, n_periods=args.periods, overwrite=args.overwrite)
    print(f"{args.engine} {args.scene} input for {case.name} written to {rd.input_dir}")
    if deck:
        print(f"deck: {deck}")
    return 0


def _extend(args):
    from ..ensemble import is_ensemble
    from ..errors import GransegError
    if is_ensemble(args.run_dir):
        return _extend_ensemble(args)
    given = [o for o, v in (("--scheduler", args.scheduler), ("--cluster", args.cluster),
                            ("--workers", args.workers)) if v is not None]
    if given:
        raise GransegError(f"{given[0]} places the replicas of an ensemble on Dask, and {args.run_dir} is one run; "
                           f"fix: remove {given[0]}")
    from ..rundir import RunDir
    from ..runner import extend
    rd = extend(RunDir.open(args.run_dir), args.duration)
    print(f"{rd.path}: {rd.status}, {rd.n_frames} frames, t-dagger {rd.times[-1] / rd.case.time_scale:.4g}")
    return 0


def _extend_ensemble(args):
    from ..engines.settings import check_duration
    from ..ensemble import Ensemble, extend_ensemble
    t_dagger = check_duration(args.duration)
    execution = execution_from(args)
    ens = extend_ensemble(Ensemble.open(args.run_dir), t_dagger, execution=execution)
    print(f"{ens.path}: ensemble {ens.describe_status()}; every replica extended to t-dagger {t_dagger:g}")
    if not ens.is_complete:
        print(f"extend again with the same command to finish the others; `granseg status {ens.path}` lists them")
        return 1
    return 0
