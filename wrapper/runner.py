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
from .outdir import check_claim
from .rundir import RunDir


def build_scene(case, scene_kind, n_periods=None):
    """The scene geometry object for 'window' or 'track'."""
    from .geometry import window_scene, track_scene
    if scene_kind == "window":
        return window_scene(case, n_periods=n_periods)
    if scene_kind == "track":
        return track_scene(case)
    raise GransegError(f"unknown scene '{scene_kind}'; choose 'window' or 'track'")


def state_digest(state):
    """Hash of an initial state's arrays (x, v, omega, species, radius) [hex, 20 characters]."""
    h = hashlib.sha256()
    for a in (state.x, state.v, state.omega, state.species, state.radius):
        h.update(a.tobytes())
    return h.hexdigest()[:20]


def run_key(case, engine_name, scene_kind, t_dagger, knobs, seed, n_periods, state):
    """Hash of everything that determines a run's result (for reusing finished runs)."""
    h = hashlib.sha256(json.dumps({"case": case.digest(), "engine": engine_name, "scene": scene_kind,
                                   "t_dagger": t_dagger, "knobs": knobs, "seed": seed, "n_periods": n_periods},
                                  sort_keys=True, default=str).encode())
    for a in (state.x, state.v, state.omega, state.species, state.radius):
        h.update(a.tobytes())
    return h.hexdigest()[:20]


def run(case, engine, scene_kind="window", t_dagger=None, out=None, knobs=None, seed=12345, state=None,
        n_periods=None, overwrite=False, progress=True, command=None, reuse=False, case_source=None):
    """Simulate `case` with `engine` ("reference", "liggghts", "yade") for `t_dagger` (t U / Y; default the
    case's Table 2 value) and return the finished RunDir.

    Everything that can be checked is checked before the run directory is created, so bad input leaves no output.
    A failure marks the run "failed" with the message; frames written so far stay readable.
    reuse=True returns the run already in `out` if it finished with identical inputs (same run_key); otherwise
    the folder is replaced (only what granseg wrote there: wrapper.outdir). case_source: the case as given by the
    user (built-in name or TOML path), recorded, and a file copied into the run.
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
    # the output folder is checked before any work (an existing result is fine when it may be reused)
    check_claim(out, overwrite=overwrite or reuse, busy_file="record.json")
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
                       engine_version=eng.version(), duration_s=duration_s, t_dagger=t_dagger, overwrite=overwrite,
                       case_source=case_source)
    rd.record["run_key"] = key
    rd.record["initial_digest"] = state_digest(state)
    t0 = time.perf_counter()
    try:
        state.save(rd.input_dir / "initial.npz")
        eng.write_input(rd, case, scene, state, duration_s, knobs)
        with rd.heartbeat():
            eng.execute(rd, progress=progress)
            eng.read_results(rd)
    except KeyboardInterrupt:
        rd.finish("interrupted", "interrupted by the user", {"wall_time_s": time.perf_counter() - t0})
        raise
    except GransegError as exc:
        rd.finish("failed", str(exc), {"wall_time_s": time.perf_counter() - t0})
        raise
    except Exception as exc:
        rd.finish("failed", f"internal error: {exc!r}", {"wall_time_s": time.perf_counter() - t0})
        raise
    rd.finish("complete", "", {"wall_time_s": time.perf_counter() - t0})
    return rd


def extend(rd, t_dagger, progress=True, command=None):
    """Continue the run in RunDir `rd` to the longer total duration `t_dagger` (t U / Y from t = 0), with the
    engine that made it, from its last complete state (LIGGGHTS: restart file; reference DEM: last frame).

    The extension is a new segment of the run's history (command, target, result). A failure or an interrupt is
    recorded like a run's; the frames written before stay. Returns `rd`.
    """
    import math
    eng = get_engine(rd.record.get("engine", ""))
    if not hasattr(eng, "extend"):
        raise GransegError(f"engine '{eng.name}' cannot continue runs; fix: start a new run with the longer "
                           "--duration (engines that can: liggghts, reference)")
    t_dagger = float(t_dagger)
    if not math.isfinite(t_dagger):
        raise GransegError(f"--duration must be a finite t-dagger (t U / Y), got {t_dagger}; fix: give the new "
                           "total, e.g. --duration 100")
    status = rd.status
    if status == "running":
        raise GransegError(f"{rd.path} is still running (process {rd.record.get('pid')} on {rd.record.get('host')});"
                           " fix: wait for it to finish, or stop it, before extending")
    ts = rd.case.time_scale
    if rd.n_frames:
        reached = rd.times[-1] / ts
        if t_dagger <= reached * (1 + 1e-9):
            raise GransegError(f"--duration {t_dagger:g} does not go beyond the t-dagger {reached:.6g} this run has "
                               "reached; fix: give a longer --duration (the new total t-dagger from t = 0)")
    eng.check_available()
    rd.begin_segment(command, t_dagger, resumed_from=status)
    t0 = time.perf_counter()
    try:
        with rd.heartbeat():
            eng.extend(rd, t_dagger, progress=progress)
    except KeyboardInterrupt:
        rd.finish("interrupted", "interrupted by the user", {"extend_wall_s": time.perf_counter() - t0})
        raise
    except GransegError as exc:
        rd.finish("failed", str(exc), {"extend_wall_s": time.perf_counter() - t0})
        raise
    except Exception as exc:
        rd.finish("failed", f"internal error: {exc!r}", {"extend_wall_s": time.perf_counter() - t0})
        raise
    rd.finish("complete", "", {"extend_wall_s": time.perf_counter() - t0})
    return rd


def rerun(src, out, overwrite=False, progress=True, command=None):
    """Rebuild the run in RunDir `src` from its record alone into `out`: the same resolved case, engine, scene,
    seed, settings and segments (the first run, then each extension). The initial state is made again from the
    seed and checked against the recorded digest (a run started from a state given through the API uses the
    recorded input/initial.npz instead). The reference DEM and serial LIGGGHTS give bit-identical frames.
    Returns the new RunDir."""
    from .cases import Case
    from .initial import State, make_initial_state
    from .errors import RunDirError
    rec = src.record
    missing = [k for k in ("seed", "t_dagger") if rec.get(k) is None]
    if missing:
        raise RunDirError(f"{src.record_path} has no {' or '.join(missing)}, so the run cannot be rebuilt from it "
                          "-- fix: rerun a run directory written by `granseg run`")
    check_claim(out, overwrite=overwrite, busy_file="record.json")
    case = Case.from_dict(rec["case"])
    kind = rec["scene"].get("kind", "window")
    n_periods = rec["scene"].get("n_periods")
    knobs = rec.get("knobs_set") if rec.get("knobs_set") is not None else rec.get("knobs")
    segs = [s for s in rec.get("segments") or [] if s.get("t_dagger") is not None] or [{"t_dagger": rec["t_dagger"]}]
    seed = rec.get("seed")
    state = make_initial_state(case, build_scene(case, kind, n_periods=n_periods), seed=seed)
    if rec.get("initial_digest") and state_digest(state) != rec["initial_digest"]:
        given = src.input_dir / "initial.npz"
        if not given.is_file():
            raise GransegError(f"{src.path}: its initial state was not made from its seed and input/initial.npz is "
                               "missing, so it cannot be rebuilt -- fix: rerun from the original run directory")
        state = State.load(given)
    rd = run(case, rec["engine"], kind, t_dagger=segs[0]["t_dagger"], out=out, knobs=knobs, seed=seed, state=state,
             n_periods=n_periods, overwrite=overwrite, progress=progress, command=command)
    rd.update(rerun_of=str(src.path))
    for seg in segs[1:]:
        extend(rd, seg["t_dagger"], progress=progress, command=command)
    return rd
