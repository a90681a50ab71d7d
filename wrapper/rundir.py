"""The common run directory: what every engine writes and every post-processor reads.

Layout (format "granseg-run/1")::

    RUN_DIR/record.json    resolved case, engine, versions, scene, seed, knobs, command, status, stats
    RUN_DIR/input/         rendered deck or script, initial.npz, meshes
    RUN_DIR/frames/        frame_NNNNNN.npz: t [s], x, v, omega (N, 3), species (N,) int8, radius (N,), id (N,)
    RUN_DIR/vtk/           particles_NNNNNN.vtu and meshes, for viewing
    RUN_DIR/log.txt        engine output

Every file is written atomically (temporary file + rename), so a killed run leaves complete frames and a record
whose status is still "running" (or "failed").
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import RunDirError

FORMAT = "granseg-run/1"
STATUSES = ("running", "complete", "failed", "interrupted")


def atomic_write_bytes(path, data):
    """Write bytes to `path` through a temporary file in the same folder and an atomic rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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


class RunDir:
    """A run directory. Create with `RunDir.create`, open with `RunDir.open`."""

    def __init__(self, path, record):
        # absolute once, here: engines run in other working directories and must never see a relative path
        self.path = Path(path).absolute()
        self.record = record
        self._case = None

    # ---- layout ----
    @property
    def input_dir(self):
        return self.path / "input"

    @property
    def frames_dir(self):
        return self.path / "frames"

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
               duration_s=None, t_dagger=None, overwrite=False):
        """Start a run directory (status "running"). `case` is a Case, `scene` a scene object or dict.
        Refuses to overwrite a directory holding a record unless overwrite=True."""
        path = Path(path)
        if (path / "record.json").exists():
            if not overwrite:
                raise RunDirError(f"{path} already holds a run; choose another --out or remove it first")
            # replace the whole run: stale engine outputs (dumps, restarts) must not leak into the new one
            shutil.rmtree(path)
        for sub in ("input", "frames", "vtk"):
            (path / sub).mkdir(parents=True, exist_ok=True)
        scene_d = scene.to_dict() if hasattr(scene, "to_dict") else dict(scene or {})
        import numpy, scipy  # noqa: E401  (versions for the record)
        rec = {
            "format": FORMAT, "status": "running", "message": "",
            "case": case.to_dict(), "case_digest": case.digest(),
            "engine": engine, "engine_version": engine_version,
            "scene": scene_d, "seed": seed, "knobs": dict(knobs or {}),
            "command": command if command is not None else sys.argv,
            "duration_s": duration_s, "t_dagger": t_dagger,
            "versions": {"python": platform.python_version(), "numpy": numpy.__version__,
                         "scipy": scipy.__version__, "granseg": _granseg_version()},
            "host": platform.node(), "started": _now(), "finished": None, "stats": {},
        }
        run = cls(path, rec)
        run.save_record()
        return run

    @classmethod
    def open(cls, path):
        """Open an existing run directory; raises RunDirError with what is there and what is needed."""
        path = Path(path)
        if not path.is_dir():
            raise RunDirError(f"{path} is not a directory; give a run directory written by `granseg run`")
        rp = path / "record.json"
        if not rp.is_file():
            there = sorted(p.name for p in path.iterdir())[:10]
            raise RunDirError(f"{path} has no record.json (it holds {there or 'nothing'}); "
                              "it is not a granseg run directory")
        try:
            rec = json.loads(rp.read_text())
        except json.JSONDecodeError as exc:
            raise RunDirError(f"{rp} is not valid JSON ({exc})") from None
        if rec.get("format") != FORMAT:
            raise RunDirError(f"{rp} has format {rec.get('format')!r}; this granseg reads {FORMAT!r}")
        return cls(path, rec)

    def save_record(self):
        atomic_write_text(self.record_path, json.dumps(self.record, indent=1, default=_json_default))

    def update(self, **fields):
        """Set record fields and save."""
        self.record.update(fields)
        self.save_record()

    def finish(self, status="complete", message="", stats=None):
        """Mark the run finished ("complete", "failed" or "interrupted") with a message and statistics."""
        if status not in STATUSES[1:]:
            raise ValueError(f"status must be one of {STATUSES[1:]}, got {status!r}")
        self.record["stats"].update(stats or {})
        self.update(status=status, message=message, finished=_now(), n_frames=self.n_frames)

    @property
    def status(self):
        return self.record.get("status")

    @property
    def is_complete(self):
        return self.status == "complete"

    @property
    def case(self):
        """The resolved Case of this run."""
        if self._case is None:
            from .cases import Case
            self._case = Case.from_dict(self.record["case"])
        return self._case

    @property
    def scene(self):
        """Scene geometry as stored (dict, see wrapper.geometry)."""
        return self.record["scene"]

    # ---- frames ----
    def _frame_path(self, i):
        return self.frames_dir / f"frame_{i:06d}.npz"

    def frame_paths(self):
        return sorted(self.frames_dir.glob("frame_*.npz"))

    @property
    def n_frames(self):
        return len(self.frame_paths())

    def write_frame(self, t, x, v, omega, species, radius, ids=None, index=None):
        """Append one frame atomically. Shapes: x, v, omega (N, 3); species, radius, ids (N,). Returns its index."""
        i = self.n_frames if index is None else index
        x = np.asarray(x, dtype=np.float64)
        n = len(x)
        arrays = dict(t=np.float64(t), x=x.reshape(n, 3), v=np.asarray(v, np.float64).reshape(n, 3),
                      omega=np.asarray(omega, np.float64).reshape(n, 3),
                      species=np.asarray(species, np.int8).reshape(n),
                      radius=np.asarray(radius, np.float64).reshape(n),
                      id=(np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, np.int64).reshape(n)))
        import io
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        atomic_write_bytes(self._frame_path(i), buf.getvalue())
        return i

    def frame(self, i):
        """Frame i (negative counts from the end)."""
        paths = self.frame_paths()
        if not paths:
            raise RunDirError(f"{self.path} has no frames yet (status: {self.status})")
        with np.load(paths[i]) as z:
            return Frame(float(z["t"]), z["x"], z["v"], z["omega"], z["species"], z["radius"], z["id"])

    @property
    def times(self):
        """Times of all frames [s], shape (n_frames,)."""
        out = []
        for p in self.frame_paths():
            with np.load(p) as z:
                out.append(float(z["t"]))
        return np.array(out)

    def iter_frames(self, t_min=None, t_max=None):
        """Yield frames lazily, optionally only those with t_min <= t <= t_max [s]."""
        for p in self.frame_paths():
            with np.load(p) as z:
                t = float(z["t"])
                if (t_min is not None and t < t_min) or (t_max is not None and t > t_max):
                    continue
                yield Frame(t, z["x"], z["v"], z["omega"], z["species"], z["radius"], z["id"])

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


def _now():
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _granseg_version():
    try:
        from importlib.metadata import version
        return version("granseg")
    except Exception:  # not installed (running from a checkout)
        return "dev"
