"""Ensemble directories: N independent replicas of one run (same case, engine, scene, settings and duration; seeds
derived from one base seed), each an ordinary run directory, under one ensemble record.

Layout (format "granseg-ensemble/1")::

    ENSEMBLE_DIR/ensemble.json          case, engine, scene, settings, base seed, the replicas and their seeds,
                                        the command, the convergence history (--until-error)
    ENSEMBLE_DIR/replica-000/ ...       one granseg run directory per replica (granseg.rundir)
    ENSEMBLE_DIR/granseg-manifest.json  what granseg wrote here (granseg.outdir)

The ensemble's status is read from its replicas, never stored: "complete" when every replica is, "running" while
one runs, otherwise "incomplete" (some replicas failed, died, were interrupted or never started; they are named).
Analyses read an ensemble wherever they read a run and then give between-replica errors (granseg.analysis.ensemble).
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from .errors import RunDirError
from .rundir import JsonRecord

FORMAT = "granseg-ensemble/1"
RECORD = "ensemble.json"


def replica_seeds(base_seed, n):
    """n independent seeds (ints in [0, 2^63)) derived from `base_seed` with numpy's SeedSequence.spawn, so the
    replicas' initial states are statistically independent and the same base seed always gives the same seeds."""
    children = np.random.SeedSequence(int(base_seed)).spawn(int(n))
    return [int(c.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)) for c in children]


def replica_name(i):
    return f"replica-{i:03d}"


def is_ensemble(path):
    """True when `path` is a folder holding an ensemble record."""
    return (Path(path) / RECORD).is_file()


class Ensemble(JsonRecord):
    """An ensemble directory. Create with `Ensemble.create`, open with `Ensemble.open`."""

    def __init__(self, path, record):
        self.path = Path(path).absolute()
        self.record = record

    @property
    def record_path(self):
        return self.path / RECORD

    # ---- creation / record ----
    @classmethod
    def create(cls, path, *, case, engine, scene, n_replicas, base_seed, t_dagger, knobs=None, knobs_set=None,
               n_periods=None, command=None, case_source=None, overwrite=False, extra=None):
        """Claim `path` (granseg.outdir rules: new, empty, or written by granseg; overwrite=True replaces an
        ensemble there, removing only what granseg wrote) and write the ensemble record with the replicas' names
        and seeds. No replica is run here. `scene` is a scene object or dict; t_dagger: t U / Y of every replica."""
        from .outdir import claim, note_written, now_iso
        if int(n_replicas) < 1:
            raise RunDirError(f"--replicas = {n_replicas} must be >= 1; fix: use e.g. --replicas 4")
        path = claim(path, "ensemble", overwrite=overwrite, busy_file=RECORD, clear=overwrite)
        seeds = replica_seeds(base_seed, n_replicas)
        scene_d = scene.to_dict() if hasattr(scene, "to_dict") else dict(scene or {})
        rec = {
            "format": FORMAT, "case": case.to_dict(), "case_digest": case.digest(), "case_name": case.name,
            "case_source": None if case_source is None else str(case_source),
            "engine": engine, "scene": scene_d, "n_periods": n_periods, "t_dagger": t_dagger,
            "knobs": dict(knobs or {}), "knobs_set": dict(knobs_set or {}),
            "base_seed": int(base_seed), "n_replicas": int(n_replicas),
            "replicas": [{"name": replica_name(i), "seed": s} for i, s in enumerate(seeds)],
            "command": list(command if command is not None else sys.argv), "cwd": os.getcwd(),
            "created": now_iso(), "history": [], **(extra or {}),
        }
        ens = cls(path, rec)
        ens.save_record()
        note_written(ens.record_path)
        return ens

    @classmethod
    def open(cls, path):
        """Open an ensemble directory; raises RunDirError saying what is there and what is needed."""
        path = Path(path)
        rp = path / RECORD
        if not rp.is_file():
            raise RunDirError(f"{path} has no {RECORD}; it is not a granseg ensemble -- fix: give a folder written "
                              "by `granseg run --replicas N` or `granseg sweep`")
        try:
            rec = json.loads(rp.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise RunDirError(f"{rp} is not valid JSON ({exc}); fix: give an ensemble written by granseg") from None
        if not isinstance(rec, dict) or rec.get("format") != FORMAT:
            got = rec.get("format") if isinstance(rec, dict) else type(rec).__name__
            raise RunDirError(f"{rp} has format {got!r}; this granseg reads {FORMAT!r} -- fix: give an ensemble "
                              "written by `granseg run --replicas N`")
        from .outdir import watch
        watch(path)
        return cls(path, rec)

    def log(self, **event):
        """Append an event (a round of --until-error, a resume) to the record's history, with its time."""
        from .outdir import now_iso
        self.record.setdefault("history", []).append({"time": now_iso(), **event})
        self.save_record()

    # ---- replicas ----
    @property
    def n_replicas(self):
        return len(self.record["replicas"])

    @property
    def seeds(self):
        return [r["seed"] for r in self.record["replicas"]]

    @property
    def replica_paths(self):
        """(n,) paths of the replicas' run directories, in replica order (they may not exist yet)."""
        return [self.path / r["name"] for r in self.record["replicas"]]

    def replica_states(self):
        """Status of each replica: "complete", "running", "failed", "interrupted", "died" (granseg.rundir) or
        "missing" (never started, or unreadable); list in replica order."""
        from .rundir import RunDir
        out = []
        for p in self.replica_paths:
            try:
                out.append(RunDir.open(p).status)
            except RunDirError:
                out.append("missing")
        return out

    def replicas(self, complete_only=True):
        """The replicas' RunDirs (those complete, or every readable one with complete_only=False)."""
        from .rundir import RunDir
        out = []
        for p in self.replica_paths:
            try:
                rd = RunDir.open(p)
            except RunDirError:
                continue
            if rd.is_complete or not complete_only:
                out.append(rd)
        return out

    @property
    def status(self):
        """"complete", "running" or "incomplete" (see the module doc)."""
        states = self.replica_states()
        if all(s == "complete" for s in states):
            return "complete"
        if any(s == "running" for s in states):
            return "running"
        return "incomplete"

    @property
    def is_complete(self):
        return self.status == "complete"

    def describe_status(self):
        """One line: the status and, for an unfinished ensemble, which replicas are in which state."""
        states = self.replica_states()
        st = self.status
        if st == "complete":
            return f"complete ({len(states)} replicas)"
        counts = {}
        for name, s in zip((r["name"] for r in self.record["replicas"]), states):
            counts.setdefault(s, []).append(name)
        return st + ": " + "; ".join(f"{len(v)} {k} ({', '.join(v[:4])}{', ...' if len(v) > 4 else ''})"
                                     for k, v in counts.items())

    # ---- what runs and analyses read (case, scene: JsonRecord) ----
    @property
    def stats(self):
        """Summed over the replicas: wall_time_s (every segment of every replica, the first run and each
        extension) [s], and n_frames."""
        wall = n = 0.0
        for rd in self.replicas(complete_only=False):
            wall += sum(float(s.get("wall_s") or 0.0) for s in rd.record.get("segments") or [])
            n += rd.n_frames
        return {"wall_time_s": wall, "n_frames": int(n)}


def ensemble_key(case, engine, scene_kind, t_dagger, knobs, base_seed, n_replicas, n_periods):
    """Hash of what makes an ensemble (to resume one with identical inputs rather than refuse its folder)."""
    import hashlib
    d = {"case": case.digest(), "engine": engine, "scene": scene_kind, "t_dagger": t_dagger, "knobs": knobs,
         "seed": base_seed, "n": n_replicas, "n_periods": n_periods}
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:20]


def plan_ensemble(case, engine, n_replicas, scene_kind="window", t_dagger=None, out=None, knobs=None, seed=12345,
                  n_periods=None, overwrite=False, command=None, case_source=None, oversubscribe=False):
    """Check an ensemble of `n_replicas` runs like one run (granseg.runner.preflight: settings, duration, binary,
    sizes), claim its folder and write its record; returns (Ensemble, [RunTask]) with one task per replica.

    A folder holding an ensemble with identical inputs is resumed: its record is kept and the tasks reuse the
    finished replicas and continue interrupted ones. A folder with a different ensemble needs overwrite=True."""
    from .execution import RunTask
    from .outdir import check_claim
    from .engines import get_engine
    from .runner import preflight
    eng = get_engine(engine) if isinstance(engine, str) else engine
    knobs = dict(knobs or {})
    if "vtk" in eng.schema:
        # replicas are for statistics: frames carry all that analyses and renders read, VTK files are for viewing
        # one run, N copies of them are disk for nothing, and the reference DEM writes them in a second thread
        # that competes with the other replicas for the cores (docs/ensembles.md); --set vtk=true keeps them
        knobs.setdefault("vtk", False)
    pre = preflight(case, eng, scene_kind, t_dagger, knobs, seed, n_periods, oversubscribe=oversubscribe)
    out = Path(out or f"runs/{case.name}-{pre.engine.name}-{scene_kind}-x{int(n_replicas)}")
    key = ensemble_key(case, pre.engine.name, scene_kind, pre.t_dagger, pre.knobs, seed, int(n_replicas), n_periods)
    check_claim(out, overwrite=True, busy_file=RECORD)
    ens = None
    if is_ensemble(out):
        try:
            old = Ensemble.open(out)
        except RunDirError:
            old = None
        if old is not None and old.record.get("key") == key and not overwrite:
            ens = old
            ens.log(event="resume", command=list(command if command is not None else sys.argv),
                    status=ens.describe_status())
        elif not overwrite:
            raise RunDirError(f"--out {out} holds another ensemble (different case, engine, settings, duration, "
                              "seed or replica count) -- fix: choose another folder, or pass --overwrite to replace "
                              "it (only what granseg wrote is removed)")
    elif (out / "record.json").exists() and not overwrite:
        raise RunDirError(f"--out {out} holds a single run, not an ensemble -- fix: choose another folder, or pass "
                          "--overwrite to replace it")
    if ens is None:
        ens = Ensemble.create(out, case=case, engine=pre.engine.name, scene=pre.scene, n_replicas=n_replicas,
                              base_seed=seed, t_dagger=pre.t_dagger, knobs=pre.knobs, knobs_set=pre.knobs_set,
                              n_periods=n_periods, command=command, case_source=case_source, overwrite=overwrite,
                              extra={"key": key, "scene_kind": scene_kind})
    cmd = tuple(command if command is not None else sys.argv)
    tasks = [RunTask(out=str(p), case=case.to_dict(), engine=pre.engine.name, scene_kind=scene_kind,
                     t_dagger=pre.t_dagger, knobs=knobs, seed=s, n_periods=n_periods, command=cmd,
                     label=f"{ens.path.name}/{p.name}")
             for p, s in zip(ens.replica_paths, ens.seeds)]
    return ens, tasks


def run_ensemble(case, engine, n_replicas, scene_kind="window", t_dagger=None, out=None, knobs=None, seed=12345,
                 n_periods=None, overwrite=False, command=None, case_source=None, execution=None, progress=True,
                 oversubscribe=False):
    """Run (or resume) an ensemble of `n_replicas` independent replicas on Dask (granseg.execution.Execution;
    default: a local cluster, one worker per core). Returns the Ensemble; its status says whether every replica
    finished (a failed replica is recorded in its run directory and in the ensemble's history, the others go on).
    """
    from .execution import outcome_table, run_tasks
    ens, tasks = plan_ensemble(case, engine, n_replicas, scene_kind, t_dagger, out, knobs, seed, n_periods,
                               overwrite, command, case_source, oversubscribe)
    outcomes = run_tasks(tasks, execution, progress=progress, desc=f"{ens.path.name}: replicas")
    ens.log(event="run", t_dagger=ens.record["t_dagger"], outcomes=outcome_table(outcomes),
            status=ens.describe_status())
    return ens


def extend_ensemble(ens, t_dagger, execution=None, progress=True, command=None):
    """Extend every replica of Ensemble `ens` to the total t-dagger `t_dagger` (t U / Y from t = 0) as Dask tasks
    (granseg.runner.extend in each replica). Checked first, before any task: every replica exists and none is
    running, the engine can continue its runs, and `t_dagger` goes beyond what each replica reached. A replica
    already there is reused; a failed extension is recorded in its run directory and the others go on. The record
    keeps the first run's t_dagger (what a resume of the ensemble's command runs to) and notes `extended_to`; the
    extension is logged. Returns `ens`."""
    from .engines import get_engine
    from .errors import GransegError
    from .execution import RunTask, outcome_table, run_tasks
    from .rundir import RunDir
    states = ens.replica_states()
    for r, s in zip(ens.record["replicas"], states):
        if s == "missing":
            raise GransegError(f"{ens.path / r['name']} was never run, so it cannot be extended; fix: finish the "
                               "ensemble first by running its `granseg run --replicas` command again")
        if s == "running":
            raise GransegError(f"{ens.path / r['name']} is still running; fix: wait for it to finish, or stop it, "
                               "before extending")
    eng = get_engine(ens.record["engine"])
    rds = [RunDir.open(p) for p in ens.replica_paths]
    if not all(eng.can_extend(rd) for rd in rds):
        raise GransegError(f"engine '{eng.name}' cannot continue the replicas of {ens.path}; fix: run a new ensemble "
                           "with the longer --duration")
    ts = ens.case.time_scale
    reached = max((rd.times[-1] / ts for rd in rds if rd.n_frames), default=0.0)
    if t_dagger <= reached * (1 + 1e-9):
        raise GransegError(f"--duration {t_dagger:g} does not go beyond the t-dagger {reached:.6g} the replicas "
                           "have reached; fix: give a longer --duration (the new total t-dagger from t = 0)")
    cmd = tuple(command if command is not None else sys.argv)
    tasks = [RunTask(out=str(rd.path), case=ens.record["case"], engine=eng.name,
                     scene_kind=ens.record.get("scene_kind", "window"), t_dagger=ens.record["t_dagger"],
                     knobs=dict(ens.record.get("knobs") or {}), seed=r["seed"],
                     n_periods=ens.record.get("n_periods"), extend_to=float(t_dagger), command=cmd,
                     label=f"{ens.path.name}/{r['name']}")
             for rd, r in zip(rds, ens.record["replicas"])]
    outcomes = run_tasks(tasks, execution, progress=progress, desc=f"{ens.path.name}: extend")
    ens.update(extended_to=float(t_dagger))
    ens.log(event="extend", t_dagger=float(t_dagger), command=list(cmd), outcomes=outcome_table(outcomes),
            status=ens.describe_status())
    return ens
