"""Run one engine on one scene of a case into a run directory: the single path every engine takes.

case -> scene geometry -> initial state -> engine.write_input -> execute -> read_results -> run directory
"""
from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

from .engines import get_engine
from .errors import GransegError
from .rundir import RunDir


def build_scene(case, scene_kind, n_periods=None):
    """The scene geometry object for 'window' or 'track'."""
    from .geometry import window_scene, track_scene
    if scene_kind == "window":
        return window_scene(case, n_periods=n_periods)
    if scene_kind == "track":
        return track_scene(case)
    raise GransegError(f"unknown scene '{scene_kind}'; choose 'window' or 'track'")


def run_key(case, engine_name, scene_kind, t_dagger, knobs, seed, n_periods, state):
    """Hash of everything that determines a run's result (for reusing finished runs)."""
    h = hashlib.sha256(json.dumps({"case": case.digest(), "engine": engine_name, "scene": scene_kind,
                                   "t_dagger": t_dagger, "knobs": knobs, "seed": seed, "n_periods": n_periods},
                                  sort_keys=True, default=str).encode())
    for a in (state.x, state.v, state.omega, state.species, state.radius):
        h.update(a.tobytes())
    return h.hexdigest()[:20]


def run(case, engine, scene_kind="window", t_dagger=None, out=None, knobs=None, seed=12345, state=None,
        n_periods=None, overwrite=False, progress=True, command=None, reuse=False):
    """Simulate `case` with `engine` ("reference", "liggghts", "yade") for `t_dagger` (t U / Y; default the
    case's Table 2 value) and return the finished RunDir.

    Everything that can be checked is checked before the run directory is created, so bad input leaves no output.
    A failure marks the run "failed" with the message; frames written so far stay readable.
    reuse=True returns the run already in `out` if it finished with identical inputs (same run_key); otherwise
    the folder is replaced.
    """
    eng = get_engine(engine) if isinstance(engine, str) else engine
    eng.check_scene(scene_kind)
    eng.check_available()
    knobs = eng.resolve_knobs(knobs)
    t_dagger = case.t_dagger if t_dagger is None else float(t_dagger)
    if t_dagger <= 0:
        raise GransegError(f"--duration must be > 0 (t-dagger = t U / Y), got {t_dagger}")
    scene = build_scene(case, scene_kind, n_periods=n_periods)
    duration_s = t_dagger * case.time_scale
    out = Path(out or f"runs/{case.name}-{eng.name}-{scene_kind}")
    if state is None:
        from .initial import make_initial_state
        state = make_initial_state(case, scene, seed=seed)
    key = run_key(case, eng.name, scene_kind, t_dagger, knobs, seed, n_periods, state)
    if reuse and (out / "record.json").exists():
        try:
            old = RunDir.open(out)
            if old.is_complete and old.record.get("run_key") == key:
                return old
        except GransegError:
            pass
        overwrite = True
    rd = RunDir.create(out, case=case, engine=eng.name, scene=scene, knobs=knobs, seed=seed, command=command,
                       engine_version=eng.version(), duration_s=duration_s, t_dagger=t_dagger, overwrite=overwrite)
    rd.record["run_key"] = key
    t0 = time.perf_counter()
    try:
        state.save(rd.input_dir / "initial.npz")
        eng.write_input(rd, case, scene, state, duration_s, knobs)
        eng.execute(rd, progress=progress)
        eng.read_results(rd)
    except KeyboardInterrupt as exc:
        sig = str(exc.args[0]) if exc.args and str(exc.args[0]) in ("SIGTERM", "SIGHUP") else ""
        rd.finish("interrupted", f"stopped by {sig}" if sig else "interrupted by the user",
                  {"wall_time_s": time.perf_counter() - t0})
        exc.granseg_run = rd   # the CLI names the run, its frames and how to continue
        raise
    except GransegError as exc:
        rd.finish("failed", str(exc), {"wall_time_s": time.perf_counter() - t0})
        raise
    except Exception as exc:
        rd.finish("failed", f"internal error: {exc!r}", {"wall_time_s": time.perf_counter() - t0})
        raise
    rd.finish("complete", "", {"wall_time_s": time.perf_counter() - t0})
    return rd
