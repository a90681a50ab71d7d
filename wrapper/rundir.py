"""The common run directory: what every engine writes and every post-processor reads.

Layout (format "granseg-run/1")::

    RUN_DIR/record.json    resolved case, engine, versions, scene, seed, knobs, command, status, stats
    RUN_DIR/input/         rendered deck or script, initial.npz, meshes
    RUN_DIR/frames/        frame_NNNNNN.npz: t [s], x, v, omega (N, 3), species (N,) int8, radius (N,), id (N,)
    RUN_DIR/observed/      images_NNNNNN.npz: the observation region's spheres at the camera rate between frame
                           NNNNNN-1 (excluded) and frame NNNNNN (included), when the engine writes them (ObservedSeries)
    RUN_DIR/vtk/           particles_NNNNNN.vtu and meshes, for viewing
    RUN_DIR/log.txt        engine output
    RUN_DIR/heartbeat      touched every HEARTBEAT_S while the run's process works on it
    RUN_DIR/granseg-manifest.json   what granseg wrote here (granseg.outdir)

Every file is written atomically (temporary file + rename), so a killed run leaves complete frames. The record
says "running" while a process works on the run; `RunDir.status` reports "died" for a run whose process is gone
(same host: its pid no longer runs; another host: no heartbeat for STALE_S), "interrupted" after Ctrl-C or a
termination signal. Frame times are strictly increasing: the writer and the reader refuse anything else.
The record keeps the provenance (granseg version and git commit, working directory, the case file as given) and
the history of segments (the first run and each extension: command, target duration, result).
"""
from __future__ import annotations

import io
import json
import os
import platform
import subprocess
import sys
import threading
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import RunDirError
# the file primitives live in the lower layer (outdir); rundir.atomic_write_bytes stays importable from here
from .outdir import atomic_write_bytes, now_iso as _now  # noqa: F401

FORMAT = "granseg-run/1"
STATUSES = ("running", "complete", "failed", "interrupted")
HEARTBEAT_S = 10.0        # a running run's heartbeat file is touched this often [s]
STALE_S = 120.0           # a run on another host whose heartbeat is older than this is reported as died [s]
#: names directly inside a run directory that granseg (or an engine on its behalf) writes: the manifest lists them
#: when the run is created, so --overwrite can remove them and nothing else
LAYOUT = {"record.json": "file", "log.txt": "file", "log.stdout": "file", "liggghts.log": "file",
          "heartbeat": "file", "input": "dir", "frames": "dir", "vtk": "dir", "dump": "dir", "restart": "dir",
          "yade_out": "dir", "observed": "dir"}
FRAME_KEYS = ("t", "x", "v", "omega", "species", "radius", "id")
#: one chunk of the observed series: M images, image k holds the spheres start[k]:start[k+1] of the flat arrays
OBSERVED_KEYS = ("t", "start", "x", "v", "species", "id")


def atomic_write_text(path, text):
    atomic_write_bytes(path, text.encode())


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON-serialisable: {type(o)}")


@dataclass(frozen=True)
class Frame:
    """One output time. Arrays: x, v, omega (N, 3) [m, m/s, rad/s]; species (N,) int8 (0 = A, 1 = B);
    radius (N,) [m]; id (N,) int64. t [s]."""
    t: float
    x: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    species: np.ndarray
    radius: np.ndarray
    id: np.ndarray

    @property
    def n(self):
        return len(self.radius)


class JsonRecord:
    """A folder described by one JSON record (`self.record`, a dict, stored at `self.record_path`): a run
    directory, an ensemble."""

    def save_record(self):
        atomic_write_text(self.record_path, json.dumps(self.record, indent=1, default=_json_default))

    def update(self, **fields):
        """Set record fields and save."""
        self.record.update(fields)
        self.save_record()

    _case = _scene = _scene_src = None

    @property
    def case(self):
        """The resolved Case of the record."""
        if self._case is None:
            from .cases import Case
            self._case = Case.from_dict(self.record["case"])
        return self._case

    @property
    def scene(self):
        """The scene (a granseg.geometry.Scene rebuilt from record["scene"], the dict on disk), or None for a
        record without scene geometry. RunDirError when the record cannot be rebuilt."""
        d = self.record["scene"]
        if self._scene_src is not d:
            from .geometry import Scene
            self._scene = Scene.from_dict(d) if d else None
            self._scene_src = d
        return self._scene


class RunDir(JsonRecord):
    """A run directory. Create with `RunDir.create`, open with `RunDir.open`."""

    def __init__(self, path, record):
        # absolute once, here: engines run in other working directories and must never see a relative path
        self.path = Path(path).absolute()
        self.record = record

    # ---- layout ----
    @property
    def input_dir(self):
        return self.path / "input"

    @property
    def frames_dir(self):
        return self.path / "frames"

    @property
    def observed_dir(self):
        return self.path / "observed"

    @property
    def vtk_dir(self):
        return self.path / "vtk"

    @property
    def log_path(self):
        return self.path / "log.txt"

    @property
    def record_path(self):
        return self.path / "record.json"

    # ---- creation / record ----
    @classmethod
    def create(cls, path, *, case, engine, scene, knobs=None, seed=None, command=None, engine_version="",
               duration_s=None, t_dagger=None, overwrite=False, knobs_set=None, case_source=None):
        """Start a run directory (status "running"). `case` is a Case, `scene` a scene object or dict.

        The folder must be new, empty, or a run directory granseg wrote (granseg.outdir rules); one that already
        holds a run is replaced only with overwrite=True, which removes only what granseg wrote there.
        case_source: the case as the user gave it (built-in name or TOML path); a file is copied into input/.
        """
        from .outdir import claim, note_written
        path = claim(path, "run", overwrite=overwrite, busy_file="record.json", clear=overwrite)
        for name, kind in LAYOUT.items():
            note_written(path / name, kind)
        for sub in ("input", "frames", "vtk"):
            (path / sub).mkdir(parents=True, exist_ok=True)
        scene_d = scene.to_dict() if hasattr(scene, "to_dict") else dict(scene or {})
        import numpy, scipy  # noqa: E401  (versions for the record)
        command = list(command if command is not None else sys.argv)
        rec = {
            "format": FORMAT, "status": "running", "message": "",
            "case": case.to_dict(), "case_digest": case.digest(),
            "case_source": _case_source(case_source, path),
            "engine": engine, "engine_version": engine_version,
            "scene": scene_d, "seed": seed, "knobs": dict(knobs or {}),
            "knobs_set": None if knobs_set is None else dict(knobs_set),   # as the user gave them (None: unknown)
            "command": command, "cwd": os.getcwd(), "path": str(path),
            "duration_s": duration_s, "t_dagger": t_dagger,
            "versions": {"python": platform.python_version(), "numpy": numpy.__version__,
                         "scipy": scipy.__version__, "granseg": _granseg_version(), "git": _git_commit()},
            "host": platform.node(), "pid": os.getpid(), "pid_start": _proc_start(os.getpid()),
            "started": _now(), "finished": None, "stats": {},
            "segments": [{"command": command, "t_dagger": t_dagger, "started": _now(), "finished": None,
                          "status": "running", "message": "", "wall_s": None}],
        }
        run = cls(path, rec)
        run.save_record()
        return run

    @classmethod
    def open(cls, path):
        """Open an existing run directory; raises RunDirError with what is there and what is needed."""
        path = Path(path)
        if not path.is_dir():
            what = "is a file" if path.exists() else "does not exist"
            raise RunDirError(f"{path} is not a directory (it {what}); fix: give a run directory written by "
                              "`granseg run`")
        rp = path / "record.json"
        if not rp.is_file():
            there = sorted(p.name for p in path.iterdir())[:10]
            raise RunDirError(f"{path} has no record.json (it holds {there or 'nothing'}); it is not a granseg run "
                              "directory -- fix: give a folder written by `granseg run`")
        try:
            rec = json.loads(rp.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise RunDirError(f"{rp} is not valid JSON ({exc}); fix: give a run directory written by "
                              "`granseg run`, or rebuild it with `granseg rerun`") from None
        if not isinstance(rec, dict) or rec.get("format") != FORMAT:
            got = rec.get("format") if isinstance(rec, dict) else type(rec).__name__
            raise RunDirError(f"{rp} has format {got!r}; this granseg reads {FORMAT!r} -- fix: give a run "
                              "directory written by `granseg run`")
        for key in ("case", "engine", "scene", "status"):
            if key not in rec:
                raise RunDirError(f"{rp} lacks the field '{key}'; fix: give a complete run directory written by "
                                  "`granseg run`")
        from .outdir import watch
        watch(path)     # what an analysis command writes here becomes the run's (listed in its manifest)
        return cls(path, rec)

    def finish(self, status="complete", message="", stats=None, wall_s=None):
        """Mark the run finished ("complete", "failed" or "interrupted") with a message and statistics; closes
        the current segment of the history, whose wall time [s] is `wall_s` (default stats["wall_time_s"])."""
        if status not in STATUSES[1:]:
            raise ValueError(f"status must be one of {STATUSES[1:]}, got {status!r}")
        self.record["stats"].update(stats or {})
        segs = self.record.setdefault("segments", [])
        if segs and segs[-1].get("finished") is None:
            seg = segs[-1]
            seg.update(finished=_now(), status=status, message=message, n_frames=self.n_frames,
                       t_dagger_reached=self._t_dagger_reached())
            seg["wall_s"] = wall_s if wall_s is not None else (stats or {}).get("wall_time_s", seg.get("wall_s"))
        self.update(status=status, message=message, finished=_now(), n_frames=self.n_frames)

    def begin_segment(self, command, t_dagger, **extra):
        """Start a new segment (an extension) of the run: status "running" again, this process owns it."""
        command = list(command if command is not None else sys.argv)
        self.record.setdefault("segments", []).append(
            {"command": command, "t_dagger": t_dagger, "t_dagger_from": self._t_dagger_reached(),
             "started": _now(), "finished": None, "status": "running", "message": "", "wall_s": None, **extra})
        self.update(status="running", message="", finished=None, host=platform.node(), pid=os.getpid(),
                    pid_start=_proc_start(os.getpid()), cwd=os.getcwd())

    def _t_dagger_reached(self):
        """t-dagger of the last frame (0 without frames, None if that frame is unreadable)."""
        paths = self.frame_paths()
        if not paths:
            return 0.0
        try:
            return self._load(paths[-1], time_only=True) / self.case.time_scale
        except RunDirError:
            return None

    def local(self, p):
        """A path recorded in this run's record, mapped into this run directory: a path below the folder where the
        run was created is re-based onto `self.path` (so a copied or moved run directory only ever reads and
        writes itself); a relative path is taken relative to `self.path`; any other path is returned as is."""
        p = Path(p)
        if not p.is_absolute():
            return self.path / p
        born = self.record.get("path")
        if born:
            try:
                return self.path / p.relative_to(born)
            except ValueError:
                pass
        return p

    @property
    def recorded_status(self):
        """The status as written in the record (see `status` for the truthful one)."""
        return self.record.get("status")

    @property
    def status(self):
        """"running", "complete", "failed", "interrupted", or "died" for a run recorded as running whose process is
        gone (killed, or its machine went down)."""
        s = self.record.get("status")
        if s == "running" and self.died_reason():
            return "died"
        return s

    def died_reason(self):
        """Why a run recorded as running is known to be dead ('' if it may still be running)."""
        rec = self.record
        pid, host = rec.get("pid"), rec.get("host")
        if pid is None:
            return ""
        if host == platform.node():
            start = _proc_start(pid)
            if start is None or (rec.get("pid_start") is not None and start != rec.get("pid_start")):
                return f"its process {pid} on {host} is gone"
            return ""
        hb = self.path / "heartbeat"
        age = time.time() - (hb.stat().st_mtime if hb.exists() else self.record_path.stat().st_mtime)
        if age > STALE_S:
            return f"no heartbeat from {host} for {age:.0f} s"
        return ""

    def heartbeat(self):
        """Context manager: touch RUN_DIR/heartbeat every HEARTBEAT_S while the block runs (a daemon thread)."""
        return _Heartbeat(self.path / "heartbeat")

    @property
    def is_complete(self):
        return self.status == "complete"


    # ---- frames ----
    def _frame_path(self, i):
        return self.frames_dir / f"frame_{i:06d}.npz"

    def frame_paths(self):
        return sorted(self.frames_dir.glob("frame_*.npz"))

    @property
    def n_frames(self):
        return len(self.frame_paths())

    def write_frame(self, t, x, v, omega, species, radius, ids=None, index=None):
        """Append one frame atomically. Shapes: x, v, omega (N, 3); species, radius, ids (N,). Returns its index.
        t [s] must be later than the previous frame's (frame times are strictly increasing)."""
        i = self.n_frames if index is None else index
        if i > 0:
            prev = getattr(self, "_last_written", None)
            t_prev = prev[1] if prev and prev[0] == i - 1 else self._load(self._frame_path(i - 1)).t
            if not float(t) > t_prev:
                raise RunDirError(f"{self.path}: frame {i} at t = {float(t)!r} s is not later than frame {i - 1} "
                                  f"at t = {t_prev!r} s; frame times must increase -- fix: continue runs with "
                                  "`granseg extend`, which starts after the last frame")
        x = np.asarray(x, dtype=np.float64)
        n = len(x)
        arrays = dict(t=np.float64(t), x=x.reshape(n, 3), v=np.asarray(v, np.float64).reshape(n, 3),
                      omega=np.asarray(omega, np.float64).reshape(n, 3),
                      species=np.asarray(species, np.int8).reshape(n),
                      radius=np.asarray(radius, np.float64).reshape(n),
                      id=(np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, np.int64).reshape(n)))
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        atomic_write_bytes(self._frame_path(i), buf.getvalue(), note=False)   # frames/ is listed as a whole
        self._last_written = (i, float(t))
        return i

    def _load(self, p, time_only=False):
        """Frame file `p` as a Frame (or its time only); a truncated or foreign file is a RunDirError."""
        try:
            with np.load(p) as z:
                missing = [k for k in (("t",) if time_only else FRAME_KEYS) if k not in z.files]
                if missing:
                    raise KeyError(", ".join(missing))
                if time_only:
                    return float(z["t"])
                return Frame(float(z["t"]), z["x"], z["v"], z["omega"], z["species"], z["radius"], z["id"])
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
            raise RunDirError(f"{p} is not a complete granseg frame ({type(exc).__name__}: {exc}); fix: delete it "
                              "(it and the frames after it, if it was cut short by a kill) and continue with "
                              "`granseg extend`, or rebuild the run with `granseg rerun`") from None

    def frame(self, i):
        """Frame i (negative counts from the end)."""
        paths = self.frame_paths()
        if not paths:
            raise RunDirError(f"{self.path} has no frames yet (status: {self.status})")
        return self._load(paths[i])

    @property
    def times(self):
        """Times of all frames [s], shape (n_frames,); refuses a run whose frame times do not increase."""
        paths = self.frame_paths()
        out = np.array([self._load(p, time_only=True) for p in paths])
        bad = np.flatnonzero(np.diff(out) <= 0)
        if len(bad):
            k = int(bad[0]) + 1
            raise RunDirError(f"{paths[k]} has t = {out[k]!r} s, not later than {paths[k - 1].name} "
                              f"(t = {out[k - 1]!r} s): the frames of {self.path} are duplicated or out of order -- "
                              "fix: rebuild the run with `granseg rerun`")
        return out

    def iter_frames(self, t_min=None, t_max=None):
        """Yield frames lazily, optionally only those with t_min <= t <= t_max [s]; refuses out-of-order times."""
        t_prev = -np.inf
        for p in self.frame_paths():
            t = self._load(p, time_only=True)
            if not t > t_prev:
                raise RunDirError(f"{p} has t = {t!r} s, not later than the frame before (t = {t_prev!r} s): the "
                                  f"frames of {self.path} are duplicated or out of order -- fix: rebuild the run "
                                  "with `granseg rerun`")
            t_prev = t
            if (t_min is not None and t < t_min) or (t_max is not None and t > t_max):
                continue
            yield self._load(p)

    # ---- the observed series (images of the observation region between frames) ----
    def _observed_path(self, i):
        return self.observed_dir / f"images_{i:06d}.npz"

    def write_observed(self, i, images):
        """Write chunk i of the observed series atomically: the images taken after frame i-1 up to and including
        frame i's time. images: list of (t [s], x (n, 3) [m], v (n, 3) [m/s], species (n,) int8, id (n,)), in time
        order; an empty list writes an empty chunk (frame i then still has its chunk)."""
        n = [len(im[1]) for im in images]
        start = np.concatenate([[0], np.cumsum(n)]).astype(np.int64)
        cat = (lambda k, shape, dt: np.concatenate([np.asarray(im[k], dt).reshape(shape) for im in images])
               if images else np.zeros((0,) + shape[1:], dt))
        arrays = dict(t=np.array([im[0] for im in images], np.float64), start=start,
                      x=cat(1, (-1, 3), np.float64), v=cat(2, (-1, 3), np.float32),
                      species=cat(3, (-1,), np.int8), id=cat(4, (-1,), np.int32))
        self.observed_dir.mkdir(exist_ok=True)
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        atomic_write_bytes(self._observed_path(i), buf.getvalue(), note=False)   # observed/ is listed whole

    def drop_observed_after(self, i):
        """Delete the chunks of the observed series past frame i (left by a killed segment)."""
        for p in sorted(self.observed_dir.glob("images_*.npz")):
            if int(p.stem.split("_")[1]) > i:
                p.unlink()

    def observed_series(self):
        """The run's observed series (ObservedSeries) when the record says it was written and frame 0 has its
        chunk; None otherwise (runs of engines or scenes without it: read the frames)."""
        if not self.record.get("observed") and not (self.observed_dir / "images_000000.npz").exists():
            return None
        series = ObservedSeries(self)
        return series if series.n_chunks else None

    # ---- viewing ----
    def write_vtk_particles(self, i, frame):
        """Write vtk/particles_{i:06d}.vtu with species, radius, velocity and spin (for ParaView/pyvista)."""
        import meshio
        n = frame.n
        mesh = meshio.Mesh(np.asarray(frame.x, float), [("vertex", np.arange(n).reshape(-1, 1))],
                           point_data={"species": frame.species.astype(np.int32), "radius": frame.radius,
                                       "velocity": frame.v, "omega": frame.omega, "id": frame.id})
        path = self.vtk_dir / f"particles_{i:06d}.vtu"
        tmp = path.with_name(f".{path.name}.tmp.vtu")
        meshio.write(tmp, mesh, binary=True)
        os.replace(tmp, path)
        return path


class ObservedSeries:
    """The observed series of a run: images of the observation region at the camera rate (observed/, written by the
    reference engine on the track; docs/contracts.md). Only the chunks of frames on disk count (0 .. n_frames-1,
    contiguous from 0): a chunk past the last frame (a kill between the two) is ignored, so images and frames
    always end together. Image t [s], x (n, 3) [m] in the run's scene coordinates, v (n, 3) [m/s] (float32 on
    disk), species (n,), id (n,) (the frames' ids); the region and interval are in run.record["observed"]."""

    def __init__(self, run):
        self.run = run
        paths = []
        for i in range(run.n_frames):
            p = run._observed_path(i)
            if not p.exists():
                break
            paths.append(p)
        self.paths = paths
        self._times = None

    @property
    def n_chunks(self):
        return len(self.paths)

    def _load(self, p, keys):
        try:
            with np.load(p) as z:
                return {k: z[k] for k in keys}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
            raise RunDirError(f"{p} is not a complete chunk of the observed series ({type(exc).__name__}: {exc}); "
                              "fix: delete it and the frames from its index on, then `granseg extend` the run") \
                from None

    @property
    def times(self):
        """(M,) image times [s], strictly increasing (else RunDirError)."""
        if self._times is None:
            self._chunk_times = parts = [self._load(p, ("t",))["t"] for p in self.paths]
            t = np.concatenate(parts) if parts else np.zeros(0)
            if np.any(np.diff(t) <= 0):
                raise RunDirError(f"{self.run.observed_dir}: image times do not increase -- fix: rebuild the run "
                                  "with `granseg rerun`")
            self._times = t
        return self._times

    @property
    def n_images(self):
        return int(len(self.times))

    @property
    def t_last(self):
        """Time of the last image [s] (None without images)."""
        return float(self.times[-1]) if self.n_images else None

    def images(self, times=None):
        """Yield the images (rundir.Frame: omega is not recorded, NaN; radius from the case's species) in time
        order, only those at `times` [s] (rounded to 1e-12 s) when given."""
        want = None if times is None else set(np.round(np.asarray(times, float), 12))
        radii = np.array([s.radius for s in self.run.case.species])
        self.times   # noqa: B018  (the chunks' times: chunks without a wanted image are not read)
        for p, tc in zip(self.paths, self._chunk_times):
            if want is not None and not any(round(float(t), 12) in want for t in tc):
                continue
            z = self._load(p, OBSERVED_KEYS)
            st = z["start"]
            for k, t in enumerate(z["t"]):
                if want is not None and round(float(t), 12) not in want:
                    continue
                s = slice(st[k], st[k + 1])
                sp = z["species"][s]
                n = len(sp)
                yield Frame(float(t), z["x"][s], z["v"][s].astype(np.float64), np.full((n, 3), np.nan), sp,
                            radii[sp.astype(np.int64)], z["id"][s].astype(np.int64))


class _Heartbeat:
    """Touches a file every HEARTBEAT_S from a daemon thread while active (context manager)."""

    def __init__(self, path):
        self.path = Path(path)
        self._stop = threading.Event()
        self._thread = None

    def _beat(self):
        while True:
            try:
                self.path.touch()
            except OSError:
                pass
            if self._stop.wait(HEARTBEAT_S):
                return

    def __enter__(self):
        self._thread = threading.Thread(target=self._beat, name="granseg-heartbeat", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=5)
        return False


def _proc_start(pid):
    """Start time of process `pid` in clock ticks since boot (Linux /proc), or None if it does not run."""
    try:
        stat = Path(f"/proc/{int(pid)}/stat").read_text()
    except (OSError, ValueError):
        if sys.platform.startswith("linux"):
            return None
        try:                        # elsewhere: existence only
            os.kill(int(pid), 0)
            return 0
        except (OSError, ValueError):
            return None
    return int(stat.rsplit(")", 1)[1].split()[19])


def _case_source(given, run_path):
    """How the case was given: {"given": text, "file": absolute path, "copy": path in the run} for a TOML file
    (copied into input/case_given.toml), {"given": name} for a built-in case, {} if unknown."""
    if given is None:
        return {}
    p = Path(str(given))
    if p.is_file():
        dest = Path(run_path) / "input" / "case_given.toml"
        dest.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(dest, p.read_bytes(), note=False)
        return {"given": str(given), "file": str(p.absolute()), "copy": "input/case_given.toml"}
    return {"given": str(given)}


_GIT = None


def _git_commit():
    """Git commit (with "+dirty" for uncommitted changes) of the granseg checkout this code runs from, or ""."""
    global _GIT
    if _GIT is None:
        root = Path(__file__).resolve().parents[1]
        _GIT = ""
        if (root / ".git").exists():
            try:
                head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                      timeout=10)
                if head.returncode == 0:
                    dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                           capture_output=True, text=True, timeout=10).stdout.strip()
                    _GIT = head.stdout.strip() + ("+dirty" if dirty else "")
            except (OSError, subprocess.TimeoutExpired):
                pass
    return _GIT


def _granseg_version():
    try:
        from importlib.metadata import version
        return version("granseg")
    except Exception:  # not installed (running from a checkout)
        return "dev"
