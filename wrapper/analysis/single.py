"""Analysis of one run directory: open and check it, choose the averaging window, and drive the compute objects
over its frames. The entry points that also take an ensemble directory are in analysis/run.py.

The drivers share one base, `RunAnalysis` (in the spirit of MDAnalysis' AnalysisBase): `_prepare` builds the compute
object from the run's scene and case, `_single_frame` feeds it one `rundir.Frame` (the one frame type; positions
are brought into the observation frame by the scene's `to_observation`), `_conclude` returns the table, the
steadiness and the driver's own meta. No driver asks which scene it is: the scene says where the averaged region
is (`scene.observation`) and how a position maps into it.

Averaging window: by default the second half of the run (t >= t_last / 2), or from t-dagger = t U / Y given by the
user. A run that is still "running" or "failed" is analysed over the frames it finished, and the result says so.
"""

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..errors import RunDirError
from ..rundir import RunDir
from .camera import VirtualCamera, camera_strip_edges
from .development import FlowDevelopment
from .profiles import TransverseProfiles, slice_edges


@dataclass
class AnalysisResult:
    """What an analysis returns: the tidy table, a steadiness table (may be empty) and a JSON-able meta dict
    (run, case, engine, knobs, frames used, time window, partial-run notes) as written to disk; the typed
    properties below are what callers read."""
    table: pd.DataFrame
    steadiness: pd.DataFrame
    meta: dict = field(default_factory=dict)

    @property
    def notes(self):
        """Notes for the user (partial run, rough error bars, camera gaps): list of str."""
        return self.meta.get("notes", [])

    @property
    def nubar(self):
        """(nubar_A, nubar_B): mean volume fractions of the averaged region (profiles; eq 28), None for analyses
        that do not measure them."""
        if "nubar_A" not in self.meta:
            return None
        return float(self.meta["nubar_A"]), float(self.meta["nubar_B"])

    @property
    def t_from_dagger(self):
        """Start of the averaging window, t-dagger = t U / Y."""
        return float(self.meta["t_from_dagger"])

    @property
    def t_to_dagger(self):
        """End of the averaging window (the last frame used), t-dagger."""
        return float(self.meta["t_to_dagger"])

    @property
    def engine(self):
        """Name of the engine that made the run."""
        return self.meta.get("engine")

    @property
    def knobs_set(self):
        """The settings the user changed (dict), for legends."""
        return dict(self.meta.get("knobs_set") or {})

    @property
    def partial(self):
        """True when the run did not complete (analysed over the frames it finished)."""
        return bool(self.meta.get("partial"))

    @property
    def run(self):
        """Path of the run directory (str)."""
        return self.meta.get("run")


def open_single_run(path):
    """Open a run directory and check it holds frames. Returns (RunDir, notes) where notes are strings to show the
    user (partial run). Raises RunDirError for a missing, empty or unknown-format directory."""
    run = RunDir.open(path)
    n = run.n_frames
    planned = run.record.get("t_dagger")
    if n == 0:
        msg = run.record.get("message") or ""
        raise RunDirError(f"{run.path} holds no frames (status '{run.status}'{': ' + msg if msg else ''}); the "
                          "analysis needs at least 2 frames -- fix: let the run write frames (or rerun it)")
    notes = []
    if run.status != "complete":
        t_last = run.frame(-1).t
        notes.append(f"partial run (status '{run.status}'): analysed over the {n} finished frames up to "
                     f"t-dagger = {t_last / run.case.time_scale:.4g}"
                     + (f" of the planned {planned:.4g}" if planned else ""))
    return run, notes


def averaging_times(run, t_from_dagger=None, min_frames=2, t_to_dagger=None, times=None):
    """Times [s] of the frames to average, shape (k,), and the start time [s]. Default: the second half of the
    run, up to its last frame (or t_to_dagger). `times`: the output to choose from (default the frames' times; the
    observed series' image times). Raises RunDirError when the window starts after the last frame or holds fewer
    than min_frames."""
    times = run.times if times is None else np.asarray(times, float)
    ts = run.case.time_scale
    t_last = float(times.max())
    t_min = 0.5 * t_last if t_from_dagger is None else float(t_from_dagger) * ts
    t_max = np.inf if t_to_dagger is None else float(t_to_dagger) * ts
    if t_max <= t_min:
        raise RunDirError(f"the averaging window ends (t-dagger {t_to_dagger}) before it starts "
                          f"({t_min / ts:.4g}) -- fix: pass --to larger than --from")
    tol = 1e-9 * ts
    sel = times[(times >= t_min - tol) & (times <= t_max + tol)]
    if sel.size < min_frames:
        raise RunDirError(
            f"the averaging window starts at t-dagger = {t_min / ts:.4g} but the run has {sel.size} frame(s) from "
            f"there (it holds {times.size} frames up to t-dagger = {t_last / ts:.4g}); at least {min_frames} are "
            "needed -- fix: pass a smaller --from, or run longer / write frames more often")
    return np.sort(sel), t_min


def _base_meta(run, notes, times, t_min):
    case = run.case
    return {
        "run": str(run.path), "case": case.name, "engine": run.record.get("engine"),
        "engine_version": run.record.get("engine_version"), "knobs": run.record.get("knobs", {}),
        "knobs_set": _knobs_set(run.record),
        "scene": run.scene.kind, "status": run.status, "partial": run.status != "complete",
        "notes": list(notes), "n_frames_run": int(run.n_frames), "n_frames_used": int(len(times)),
        "t_from_dagger": t_min / case.time_scale, "t_to_dagger": float(times.max()) / case.time_scale,
        "U": case.U, "Y": case.cell.Y, "m_AB": case.m_AB, "r_AB": case.r_AB,
        "species": [{"name": s.name, "material": s.material, "radius": s.radius} for s in case.species],
    }


def _knobs_set(record):
    """The knobs the user changed, for legends: the record's "knobs_set" (typed, written when the run was created;
    empty for a run recorded without it). The full resolved set stays in "knobs"."""
    return dict(record.get("knobs_set") or {})


def _frames_at(run, times):
    want = set(np.round(times, 12))
    for fr in run.iter_frames(t_min=float(times.min()) - 1e-12, t_max=float(times.max()) + 1e-12):
        if round(fr.t, 12) in want:
            yield fr


#: what an analysis reads: the frames, the observed series (images of the observation region at the camera rate,
#: rundir.ObservedSeries), or "auto": the observed series when the run has one, else the frames
SOURCES = ("auto", "observed", "frames")


def pick_source(run, source):
    """(ObservedSeries or None, name "observed series" / "frames") for `source` in SOURCES; RunDirError for
    "observed" on a run without the series, or an unknown source."""
    if source not in SOURCES:
        raise RunDirError(f"source {source!r} is not one of {', '.join(SOURCES)}; fix: use 'auto'")
    series = None if source == "frames" else run.observed_series()
    if source == "observed" and series is None:
        raise RunDirError(f"{run.path} has no observed series (observed/; the reference engine writes it on the "
                          "track); fix: read its frames (source 'frames' or 'auto')")
    return series, ("observed series" if series is not None else "frames")


class RunAnalysis:
    """One analysis of one run directory: prepare, one frame at a time, conclude (see the module doc).

    Subclasses set up their compute object in `_prepare`, take a `rundir.Frame` in `_single_frame` and return
    (table, steadiness, meta) from `_conclude`; `frame_times` may thin the averaged frames (the camera's rate).
    `run_analysis()` returns the AnalysisResult. `source` (SOURCES): the output read; "frames" unless a driver
    reads the observation region only (the camera)."""

    source = "frames"

    def __init__(self, path, t_from_dagger=None, t_to_dagger=None, n_blocks=10):
        self.run, self.notes = open_single_run(path)
        if self.run.scene is None:
            raise RunDirError(f"{self.run.path}: the run record holds no scene geometry, so there is no region to "
                              "average -- fix: analyse a run written by `granseg run`")
        self.case = self.run.case
        self.scene = self.run.scene
        self.observation = self.scene.observation
        self.t_from_dagger, self.t_to_dagger = t_from_dagger, t_to_dagger
        self.n_blocks = n_blocks

    def observe(self, frame):
        """The spheres of `frame` in the averaged region, in the observation frame: (x, v, species, radius, id)."""
        x, m = self.scene.to_observation(frame.x)
        return x, np.asarray(frame.v)[m], np.asarray(frame.species)[m], np.asarray(frame.radius)[m], \
            np.asarray(frame.id)[m]

    def frame_times(self, times):
        """Times [s] of the frames to analyse, from those of the averaging window."""
        return times

    def _prepare(self):
        raise NotImplementedError

    def _single_frame(self, frame):
        raise NotImplementedError

    def _conclude(self, times):
        raise NotImplementedError

    def run_analysis(self):
        series, self.source_name = pick_source(self.run, self.source)
        times, t_min = averaging_times(self.run, self.t_from_dagger, t_to_dagger=self.t_to_dagger,
                                       times=None if series is None else series.times)
        times = self.frame_times(times)
        self._prepare()
        for fr in (_frames_at(self.run, times) if series is None else series.images(times)):
            self._single_frame(fr)
        table, steady, extra = self._conclude(times)
        meta = _base_meta(self.run, self.notes, times, t_min)
        meta["error"] = "block"   # which error the _se columns are (an ensemble's: "replica")
        meta["source"] = self.source_name
        meta.update(extra)
        return AnalysisResult(table, steady, meta)


class ProfilesAnalysis(RunAnalysis):
    """Center-averaged transverse profiles (TransverseProfiles) over the scene's averaged region."""

    def __init__(self, path, t_from_dagger=None, n_slices=20, slice_width=None, n_blocks=10, t_to_dagger=None):
        super().__init__(path, t_from_dagger, t_to_dagger, n_blocks)
        self.n_slices, self.slice_width = n_slices, slice_width

    def _prepare(self):
        case, obs = self.case, self.observation
        self.edges = slice_edges(0.0, obs.Y, self.n_slices, self.slice_width)
        self.prof = TransverseProfiles(self.edges, obs.cross_section, case.U, [s.mass for s in case.species],
                                       [s.radius for s in case.species], obs.Y,
                                       y_theory_offset=0.5 * (case.cell.d + case.r_AB), n_blocks=self.n_blocks,
                                       y_period=obs.y_period)

    def _single_frame(self, frame):
        x, v, sp, r, _ = self.observe(frame)
        self.prof.accumulate(x, v, sp, r, frame.t)

    def _conclude(self, times):
        prof, n_blocks = self.prof, self.n_blocks
        if len(times) < 2 * n_blocks:
            self.notes.append(f"only {len(times)} frames for {n_blocks} error blocks: error bars are rough")
        nbA, nbB = prof.mean_volume_fractions
        st = prof.steadiness
        meta = dict(nubar_A=nbA, nubar_B=nbB, n_slices=prof.n_slices, slice_width=float(np.diff(self.edges)[0]),
                    n_blocks=n_blocks, steady=bool(st.steady.all()) if len(st) else None)
        return prof.profiles, st, meta


class CameraAnalysis(RunAnalysis):
    """The virtual camera (VirtualCamera) at the case's frame rate F over the scene's observation window."""

    def __init__(self, path, t_from_dagger=None, n_strips=10, depth=None, n_blocks=10, t_to_dagger=None,
                 source="auto"):
        super().__init__(path, t_from_dagger, t_to_dagger, n_blocks)
        self.source = source      # the camera sees the observation region only: its images when the run has them
        self.n_strips = n_strips
        self.depth = self.case.r_AB if depth is None else float(depth)

    def frame_times(self, times):
        self.stride = camera_stride(times, self.case.F)
        return times[::self.stride]

    def _prepare(self):
        case, obs = self.case, self.observation
        self.cam = VirtualCamera(camera_strip_edges(obs.Y, case.cell.image_width, self.n_strips), obs.x_range,
                                 0.5 * obs.Z, self.depth, case.F, case.U, [s.radius for s in case.species],
                                 [s.mass for s in case.species], obs.Y, period=obs.period, n_blocks=self.n_blocks,
                                 strict=False)

    def _single_frame(self, frame):
        x, _, sp, r, ids = self.observe(frame)
        self.cam.accumulate(frame.t, x, sp, r, ids)

    def _conclude(self, times):
        cam, case = self.cam, self.case
        meta = dict(cam.tracking, n_images=cam.n_frames, n_strips=self.n_strips, depth=self.depth, F=case.F,
                    frame_stride=self.stride, gaps=cam.gaps, image_width=case.cell.image_width,
                    x_range=list(self.observation.x_range))
        if cam.gaps:
            self.notes.append(f"{cam.gaps} gap(s) in the frame sequence: no velocities across them")
        lost = meta["lost_fraction"]
        if np.isfinite(lost) and lost > 0.05:
            self.notes.append(f"{100 * lost:.1f} % of visible spheres moved more than a radius between images and "
                              "were not tracked (as in the experiment): velocities near the moving wall are biased low")
        return cam.strips, cam.steadiness, meta


class DevelopmentAnalysis(RunAnalysis):
    """Cross-sectional averaged volume fraction along the scene's loop (FlowDevelopment, Fig 3); a scene without a
    loop says so."""

    def __init__(self, path, t_from_dagger=None, bin_width=0.01, n_blocks=10, t_to_dagger=None):
        super().__init__(path, t_from_dagger, t_to_dagger, n_blocks)
        self.bin_width = bin_width
        self.dev = FlowDevelopment(*self.scene.loop_geometry(), bin_width=bin_width, n_blocks=n_blocks)

    def _prepare(self):
        pass

    def _single_frame(self, frame):
        self.dev.accumulate(frame.x, frame.species, frame.radius, frame.t)

    def _conclude(self, times):
        dev, case = self.dev, self.case
        meta = dict(L=dev.L, Rc=dev.Rc, x1=case.cell.x1, x2=case.cell.x2, bin_width=self.bin_width,
                    nubar_cell=[s.nu for s in case.species])
        return dev.profile, pd.DataFrame(), meta


def camera_stride(times, F):
    """Stride k such that every k-th frame is 1/F apart. times: (n,) [s]. Raises RunDirError if the frames are
    sparser than the camera or not a whole multiple of its period."""
    if times.size < 2:
        raise RunDirError("the camera needs at least 2 frames -- fix: analyse a longer stretch of the run")
    dt = float(np.median(np.diff(times)))
    k = int(round(1.0 / (F * dt)))
    if k < 1 or abs(k * dt * F - 1.0) > 0.02:
        raise RunDirError(
            f"the run's frames are {dt * 1e3:.4g} ms apart but the virtual camera samples at F = {F:g} Hz "
            f"(every {1e3 / F:.4g} ms, Table 2), so frames must be written every 1/F or a whole fraction of it -- "
            f"fix: rerun with `--set output_interval={1 / F:.6g}` (seconds; or a whole fraction of it; the "
            "reference engine's track writes the camera's images itself, setting observed_interval)")
    return k


