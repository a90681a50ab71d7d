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


class Ensemble:
    """An ensemble directory. Create with `Ensemble.create`, open with `Ensemble.open`."""

    def __init__(self, path, record):
        self.path = Path(path).absolute()
        self.record = record
        self._case = None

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

    def save_record(self):
        from .rundir import _json_default, atomic_write_text
        atomic_write_text(self.record_path, json.dumps(self.record, indent=1, default=_json_default))

    def update(self, **fields):
        self.record.update(fields)
        self.save_record()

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

    # ---- what runs and analyses read ----
    @property
    def case(self):
        if self._case is None:
            from .cases import Case
            self._case = Case.from_dict(self.record["case"])
        return self._case

    @property
    def scene(self):
        from .geometry import Scene
        return Scene.from_dict(self.record["scene"]) if self.record.get("scene") else None

    @property
    def stats(self):
        """Summed over the replicas: wall_time_s (every segment of every replica, the first run and each
        extension) [s], and n_frames."""
        wall = n = 0.0
        for rd in self.replicas(complete_only=False):
            wall += sum(float(s.get("wall_s") or 0.0) for s in rd.record.get("segments") or [])
            n += rd.n_frames
        return {"wall_time_s": wall, "n_frames": int(n)}
