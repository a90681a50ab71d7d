"""`granseg status RUN_DIR`: what state a run is in (running, complete, failed, interrupted, or died), how far
it got, and its history of segments (the first run and each extension). For an ensemble directory: the
ensemble's state and one line per replica."""
from __future__ import annotations

from pathlib import Path


def register(sub):
    p = sub.add_parser("status", help="state of a run directory: status (died if its process is gone), frames, "
                                      "t-dagger reached, segments; of an ensemble: each replica's")
    p.add_argument("run_dir", help="run directory written by `granseg run` (or an ensemble: `--replicas N`)")
    p.set_defaults(func=_status)


def _status(args):
    from ..ensemble import is_ensemble
    if is_ensemble(args.run_dir):
        return _ensemble_status(args.run_dir)
    from ..errors import RunDirError
    from ..rundir import RunDir
    rd = RunDir.open(args.run_dir)
    rec = rd.record
    status = rd.status
    ts = rd.case.time_scale
    reached = rd.times[-1] / ts if rd.n_frames else 0.0
    why = f" ({rd.died_reason()})" if status == "died" else ""
    try:
        kind = rd.scene.kind if rd.scene is not None else "?"
    except RunDirError:          # status must still tell what it can about a run whose scene is unreadable
        kind = "unreadable"
    print(f"{rd.path}: {status}{why}; engine {rec['engine']}, scene {kind}, "
          f"{rd.n_frames} frames, t-dagger {reached:.4g} of {rec.get('t_dagger')}")
    try:
        series = rd.observed_series()
    except RunDirError:
        series = None
    if series is not None:   # the camera's images of the observation region (docs/track.md)
        iv = (rec.get("observed") or {}).get("interval_s")
        rate = f" every {iv * 1e3:.4g} ms" if iv else ""
        print(f"observed series: {series.n_images} images{rate} up to t-dagger "
              f"{(series.t_last or 0.0) / ts:.4g}, one chunk per frame ({series.n_chunks})")
    if rec.get("message"):
        print(f"message: {rec['message'].splitlines()[0]}")
    for k, s in enumerate(rec.get("segments") or []):
        cmd = " ".join(str(c) for c in (s.get("command") or [])[1:])
        print(f"segment {k}: to t-dagger {s.get('t_dagger')}: {s.get('status')}"
              f"{', wall ' + format(s['wall_s'], '.1f') + ' s' if s.get('wall_s') is not None else ''}"
              f"{'  [' + cmd + ']' if cmd else ''}")
    if status in ("died", "interrupted", "failed"):
        from ..engines import get_engine
        if get_engine(rec["engine"]).can_extend(rd):
            print(f"continue with: granseg extend {args.run_dir} --duration {rec.get('t_dagger')}")
    return 0


def _ensemble_status(path):
    """The ensemble's state, then per replica: name, seed, state, frames and t-dagger reached, and a failure's
    message; then how to go on."""
    from ..ensemble import Ensemble
    from ..rundir import RunDir
    from ..errors import RunDirError
    ens = Ensemble.open(path)
    rec = ens.record
    ts = ens.case.time_scale
    rds = {}
    for p in ens.replica_paths:
        try:
            rds[p] = RunDir.open(p)
        except RunDirError:
            pass
    # what the replicas reached (extensions and --until-error rounds go beyond the first run's duration)
    reached = [rd.times[-1] / ts if rd.n_frames else 0.0 for rd in rds.values()]
    span = "" if not reached else (f", t-dagger reached {min(reached):.4g}" if max(reached) - min(reached) < 1e-9
                                   else f", t-dagger reached {min(reached):.4g} to {max(reached):.4g}")
    print(f"{ens.path}: ensemble {ens.describe_status()}; case {rec.get('case_name')}, engine {rec.get('engine')}, "
          f"scene {rec.get('scene_kind', '?')}, first run to t-dagger {rec.get('t_dagger')}{span}, base seed "
          f"{rec.get('base_seed')}")
    # a task that failed before its run directory existed has its message only in the ensemble's history
    last_msg = {}
    for ev in rec.get("history") or []:
        for o in ev.get("outcomes") or []:
            last_msg[str(Path(o.get("path", "")).name)] = o.get("message", "") if o.get("status") == "failed" else ""
    for r, p, state in zip(rec["replicas"], ens.replica_paths, ens.replica_states()):
        line = f"{r['name']}: {state}, seed {r['seed']}"
        rd = rds.get(p)
        if rd is not None:
            reached = rd.times[-1] / ts if rd.n_frames else 0.0
            line += f", {rd.n_frames} frames, t-dagger {reached:.4g}"
            if state == "died":
                line += f" ({rd.died_reason()})"
            if state != "complete" and rd.record.get("message"):
                line += f": {rd.record['message'].splitlines()[0]}"
        elif last_msg.get(r["name"]):
            line += f": {last_msg[r['name']].splitlines()[0]}"
        print(line)
    for ev in rec.get("history") or []:
        if ev.get("event") == "until-error":
            fmt = {"t_dagger": "t-dagger {:.4g}", "max_error": "largest replica error {:.3g}",
                   "target": "target {:g}", "steady": "steady {}", "action": "{}"}
            print(f"until-error {ev.get('quantity', '')}: " + ", ".join(f.format(ev[k]) for k, f in fmt.items()
                                                                     if ev.get(k) is not None))
    if ens.status == "incomplete":
        cmd = " ".join(str(c) for c in (rec.get("command") or [])[1:])
        print(f"finish the unfinished replicas by running the same command again{': granseg ' + cmd if cmd else ''}")
    return 0
