"""`granseg settle CASE [--engine reference|liggghts] [--replicas N] [--duration TDAGGER]`: the pull-up, then the
chain's start at the onset of reduced gravity, per replica (granseg.settle), and the settling time of the
replicas (granseg settling) in OUT/settling."""
from __future__ import annotations

from ..cases import load_case
from ..errors import GransegError
from ._common import add_case_argument, parse_engine_knobs


def register(sub):
    p = sub.add_parser("settle", help="pull-up (LIGGGHTS, chain at rest, the parabola's pull) then the settle "
                                      "(chain moving, reduced gravity with the fluctuations) in the window, per "
                                      "replica, and the settling time of the replicas (granseg settling)")
    add_case_argument(p)
    p.add_argument("--engine", default="reference", choices=("reference", "liggghts"),
                   help="engine of the settle (the pull-up is always LIGGGHTS; default reference)")
    p.add_argument("--scene", default="window", help="window (the only settle scene so far: the track is not wired "
                                                      "yet)")
    p.add_argument("--replicas", type=str, default="1", metavar="N", help="independent replicas (seeds seed..seed+N-1)")
    p.add_argument("--duration", type=str, default=None, help="settle t-dagger (default the case's Table 2 value)")
    p.add_argument("--pull-duration", type=str, default=None,
                   help="pull-up t-dagger (time scale Y/U; default 5: the bed crosses the gap in ~2)")
    p.add_argument("--seed", type=str, default=12345)
    p.add_argument("--set", action="append", metavar="ENGINE.KEY=VALUE",
                   help="setting of the settle engine, or liggghts.KEY for the pull-up run with --engine reference")
    p.add_argument("--out", default=None, help="output folder (default runs/settle-CASE-ENGINE)")
    p.set_defaults(func=_settle)


#: scenes the settle runs in
SETTLE_SCENES = ("window",)


def _settle(args):
    from ..engines.settings import check_duration, check_replicas, check_seed
    from ..settle import PULL_TDAGGER, settle_runs
    if args.scene not in SETTLE_SCENES:
        raise GransegError(f"--scene {args.scene}: the settle runs in the window only for now; fix: --scene window")
    duration = check_duration(args.duration) if args.duration is not None else None
    pull = check_duration(args.pull_duration) if args.pull_duration is not None else PULL_TDAGGER
    seed = check_seed(args.seed)
    replicas = check_replicas(args.replicas)
    knobs = parse_engine_knobs(args.set)
    for eng in knobs:
        if eng not in ("reference", "liggghts"):
            raise GransegError(f"--set {eng}.*: unknown engine '{eng}'; fix: use reference.KEY or liggghts.KEY")
    settle_knobs = knobs.get(args.engine, {})
    pull_knobs = knobs.get("liggghts", {}) if args.engine != "liggghts" else {}
    case = load_case(args.case)
    out = args.out or f"runs/settle-{case.name}-{args.engine}"
    res = settle_runs(case, out, engine=args.engine, replicas=replicas, t_dagger=duration, pull_tdagger=pull,
                      seed=seed, knobs=settle_knobs, pull_knobs=pull_knobs)
    for r in res:
        h = r["handover"]
        rel = h.get("relaxation")
        extra = (f", overlaps relaxed: largest move {rel['largest_move_m'] * 1e6:.1f} um" if rel else "")
        print(f"replica {r['replica']} (seed {r['seed']}): pull-up {r['pull_run'].path} "
              f"(rms speed at the handover {h['speed_rms_m_s']:.3g} m/s{extra}); settle {r['settle_run'].path}, "
              f"from t_on = {r['t_on_s']:g} s into the parabola")
    # the settling time of these replicas (granseg settling's defaults; blocks of 1/25 of the settle, >= 1 t-dagger)
    from pathlib import Path

    from ..analysis.settling import DEFAULT_TOLERANCES
    from .settling import analyse
    runs = [r["settle_run"].path for r in res]
    t_settle = float(case.t_dagger if duration is None else duration)
    again = f"granseg settling {' '.join(str(p) for p in runs)} --out-dir DIR"
    try:
        analyse(runs, Path(out) / "settling", dict(DEFAULT_TOLERANCES), block=max(t_settle / 25, 1.0))
    except GransegError as exc:   # e.g. a settle too short for a late part: the runs stay, analyse them later
        print(f"no settling time from these runs: {exc}\nthe runs are kept; analyse them with: {again}")
        return 0
    print(f"with other options: {again}")
    return 0
