"""`granseg status RUN_DIR`: what state a run is in (running, complete, failed, interrupted, or died), how far
it got, and its history of segments (the first run and each extension)."""
from __future__ import annotations


def register(sub):
    p = sub.add_parser("status", help="state of a run directory: status (died if its process is gone), frames, "
                                      "t-dagger reached, segments")
    p.add_argument("run_dir", help="run directory written by `granseg run`")
    p.set_defaults(func=_status)


def _status(args):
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
