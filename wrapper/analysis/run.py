"""Analysis of run directories: open and check a run, choose the averaging window, map track frames to window
coordinates, and drive the compute objects. The CLI modules call only these functions.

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
    (run, case, engine, knobs, frames used, time window, partial-run notes)."""
    table: pd.DataFrame
    steadiness: pd.DataFrame
    meta: dict = field(default_factory=dict)

    @property
    def notes(self):
        return self.meta.get("notes", [])

    # typed views of the meta the workflow reads (the JSON on disk stays `meta`)
    @property
    def nubar(self):
        """(nubar_A, nubar_B): mean species volume fractions of the averaged region [-] (profiles only)."""
        return float(self.meta["nubar_A"]), float(self.meta["nubar_B"])

    @property
    def t_from_dagger(self):
        """Start of the averaging window, t U / Y [-]."""
        return self.meta.get("t_from_dagger")

    @property
    def t_to_dagger(self):
        """End of the averaging window (the last frame used), t U / Y [-]."""
        return self.meta.get("t_to_dagger")

    @property
    def engine(self):
        return self.meta.get("engine")

    @property
    def knobs_set(self):
        """The settings the user changed (for legends)."""
        return dict(self.meta.get("knobs_set") or {})

    @property
    def partial(self):
        """True when the run had not finished (analysed over the frames it wrote)."""
        return bool(self.meta.get("partial"))


def open_run(path):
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


def averaging_times(run, t_from_dagger=None, min_frames=2, t_to_dagger=None):
    """Times [s] of the frames to average, shape (k,), and the start time [s]. Default: the second half of the
    run, up to its last frame (or t_to_dagger). Raises RunDirError when the window starts after the last frame or
    holds fewer than min_frames."""
    times = run.times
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


def _scene_value(scene, key, run):
    if key not in scene:
        raise RunDirError(f"the scene record of {run.path} has no '{key}' (keys: {sorted(scene)}); it was written "
                          "by an incompatible granseg -- fix: rerun the case")
    return float(scene[key])


class _Geometry:
    """Where the averaged region is and how to bring a frame to window coordinates."""

    def __init__(self, run):
        case, scene = run.case, run.scene
        self.kind = scene.get("kind", "window")
        self.Y, self.Z = case.cell.Y, case.cell.Z
        self.d = case.cell.d
        if self.kind == "window":
            self.Lx = _scene_value(scene, "Lx", run)
            self.x_range = (0.0, self.Lx)
            self.period = self.Lx
            self.offset = 0.0
        elif self.kind == "track":
            # lower straight, observation window x1..x2; y_win = y_track + Rc + Y (contracts.md)
            self.Rc = float(scene.get("Rc", scene.get("R_chain", np.nan)))
            if not np.isfinite(self.Rc):
                raise RunDirError(f"the track scene record of {run.path} has no 'Rc' (chain-axis loop radius) -- "
                                  "fix: rerun with a granseg that records it")
            self.L = float(scene.get("L", case.cell.L))
            self.x_range = (case.cell.x1, case.cell.x2)
            self.period = None
            self.offset = self.Rc + self.Y
        else:
            raise RunDirError(f"{run.path}: unknown scene kind '{self.kind}' -- fix: analyse window or track runs")

    def to_window(self, frame):
        """Window-frame arrays of the spheres in the averaged region: (x, v, species, radius, id)."""
        x = np.array(frame.x, dtype=float)
        if self.kind == "track":
            x[:, 1] += self.offset
            m = (x[:, 0] >= self.x_range[0]) & (x[:, 0] < self.x_range[1]) & (x[:, 1] > -self.Y) & \
                (x[:, 1] < 2 * self.Y)
        else:
            m = np.ones(len(x), dtype=bool)
        return x[m], np.asarray(frame.v)[m], np.asarray(frame.species)[m], np.asarray(frame.radius)[m], \
            np.asarray(frame.id)[m]

    @property
    def cross_section(self):
        return (self.x_range[1] - self.x_range[0]) * self.Z


def _base_meta(run, notes, times, t_min):
    case = run.case
    return {
        "run": str(run.path), "case": case.name, "engine": run.record.get("engine"),
        "engine_version": run.record.get("engine_version"), "knobs": run.record.get("knobs", {}),
        "knobs_set": _knobs_set(run.record),
        "scene": run.scene.get("kind", "window"), "status": run.status, "partial": run.status != "complete",
        "notes": list(notes), "n_frames_run": int(run.n_frames), "n_frames_used": int(len(times)),
        "t_from_dagger": t_min / case.time_scale, "t_to_dagger": float(times.max()) / case.time_scale,
        "U": case.U, "Y": case.cell.Y, "m_AB": case.m_AB, "r_AB": case.r_AB,
        "species": [{"name": s.name, "material": s.material, "radius": s.radius} for s in case.species],
    }


def _knobs_set(record):
    """The knobs the user changed, for legends: the record's "knobs_set" (typed, written when the run was created);
    for runs recorded before it existed, the `--set K=V` / `--np` of the recorded command. The full resolved set
    stays in "knobs"."""
    if isinstance(record.get("knobs_set"), dict):
        return dict(record["knobs_set"])
    cmd = record.get("command") or []
    out = {}
    if isinstance(cmd, (list, tuple)):
        for flag, val in zip(cmd[:-1], cmd[1:]):
            if flag == "--set" and "=" in str(val):
                k, v = str(val).split("=", 1)
                out[k] = v
            elif flag == "--np":
                out["np"] = val
    return out


def _frames_at(run, times):
    want = set(np.round(times, 12))
    for fr in run.iter_frames(t_min=float(times.min()) - 1e-12, t_max=float(times.max()) + 1e-12):
        if round(fr.t, 12) in want:
            yield fr


def run_profiles(path, t_from_dagger=None, n_slices=20, slice_width=None, n_blocks=10, t_to_dagger=None):
    """Center-averaged profiles of a run (window: whole window; track: lower straight, x1 <= x < x2).

    Returns AnalysisResult(table = TransverseProfiles.profiles, steadiness, meta); meta adds nubar_A/B
    (mean volume fractions of the averaged region, used in eq 28) and the slicing.
    """
    run, notes = open_run(path)
    times, t_min = averaging_times(run, t_from_dagger, t_to_dagger=t_to_dagger)
    case = run.case
    geo = _Geometry(run)
    edges = slice_edges(0.0, geo.Y, n_slices, slice_width)
    prof = TransverseProfiles(edges, geo.cross_section, case.U, [s.mass for s in case.species],
                              [s.radius for s in case.species], geo.Y, y_theory_offset=0.5 * (geo.d + case.r_AB),
                              n_blocks=n_blocks)
    for fr in _frames_at(run, times):
        x, v, sp, r, _ = geo.to_window(fr)
        prof.accumulate(x, v, sp, r, fr.t)
    if len(times) < 2 * n_blocks:
        notes.append(f"only {len(times)} frames for {n_blocks} error blocks: error bars are rough")
    meta = _base_meta(run, notes, times, t_min)
    nbA, nbB = prof.mean_volume_fractions
    meta.update(nubar_A=nbA, nubar_B=nbB, n_slices=prof.n_slices, slice_width=float(np.diff(edges)[0]),
                n_blocks=n_blocks)
    st = prof.steadiness
    meta["steady"] = bool(st.steady.all()) if len(st) else None
    return AnalysisResult(prof.profiles, st, meta)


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
            f"fix: rerun with `--set output_interval={1 / F:.6g}` (seconds; or a whole fraction of it)")
    return k


def run_camera(path, t_from_dagger=None, n_strips=10, depth=None, n_blocks=10, t_to_dagger=None):
    """Virtual camera of a run (section 5). depth [m] defaults to r_AB. Returns AnalysisResult with the
    VirtualCamera.strips table; meta adds tracking counts, strips, depth, F and camera gaps."""
    run, notes = open_run(path)
    times, t_min = averaging_times(run, t_from_dagger, t_to_dagger=t_to_dagger)
    case = run.case
    geo = _Geometry(run)
    k = camera_stride(times, case.F)
    cam_times = times[::k]
    depth = case.r_AB if depth is None else float(depth)
    cam = VirtualCamera(camera_strip_edges(geo.Y, case.cell.image_width, n_strips), geo.x_range, 0.5 * geo.Z,
                        depth, case.F, case.U, [s.radius for s in case.species], [s.mass for s in case.species],
                        geo.Y, period=geo.period, n_blocks=n_blocks, strict=False)
    for fr in _frames_at(run, cam_times):
        x, _, sp, r, ids = geo.to_window(fr)
        cam.accumulate(fr.t, x, sp, r, ids)
    meta = _base_meta(run, notes, cam_times, t_min)
    meta.update(cam.tracking, n_images=cam.n_frames, n_strips=n_strips, depth=depth, F=case.F,
                frame_stride=k, gaps=cam.gaps, image_width=case.cell.image_width, x_range=list(geo.x_range))
    if cam.gaps:
        notes.append(f"{cam.gaps} gap(s) in the frame sequence: no velocities across them")
    lost = meta["lost_fraction"]
    if np.isfinite(lost) and lost > 0.05:
        notes.append(f"{100 * lost:.1f} % of visible spheres moved more than a radius between images and were "
                     "not tracked (as in the experiment): velocities near the moving wall are biased low")
    st = cam.steadiness
    return AnalysisResult(cam.strips, st, meta)


def run_development(path, t_from_dagger=None, bin_width=0.01, n_blocks=10, t_to_dagger=None):
    """Cross-sectional averaged volume fraction along a track run (Fig 3). Returns AnalysisResult with the
    FlowDevelopment.profile table; meta adds L, Rc, x1, x2, bin_width."""
    run, notes = open_run(path)
    if run.scene.get("kind") != "track":
        raise RunDirError(f"{run.path} is a '{run.scene.get('kind')}' run; flow development needs a full-track run "
                          "-- fix: granseg run CASE --scene track")
    times, t_min = averaging_times(run, t_from_dagger, t_to_dagger=t_to_dagger)
    case = run.case
    geo = _Geometry(run)
    dev = FlowDevelopment(geo.L, geo.Rc, geo.Y, geo.Z, bin_width=bin_width, n_blocks=n_blocks)
    for fr in _frames_at(run, times):
        dev.accumulate(fr.x, fr.species, fr.radius, fr.t)
    meta = _base_meta(run, notes, times, t_min)
    meta.update(L=geo.L, Rc=geo.Rc, x1=case.cell.x1, x2=case.cell.x2, bin_width=bin_width,
                nubar_cell=[s.nu for s in case.species])
    return AnalysisResult(dev.profile, pd.DataFrame(), meta)


def write_result(result, out_dir, stem):
    """Write result.table to OUT/<stem>.csv and meta (+ steadiness records) to OUT/<stem>.json; returns paths."""
    import json
    from pathlib import Path
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"{stem}.csv"
    result.table.to_csv(csv, index=False, float_format="%.8g")
    meta = dict(result.meta)
    meta["steadiness"] = result.steadiness.to_dict(orient="records") if len(result.steadiness) else []
    js = out / f"{stem}.json"
    js.write_text(json.dumps(meta, indent=1, default=lambda o: o.item() if hasattr(o, "item") else str(o)))
    from ..outdir import note_written
    note_written(csv)
    note_written(js)
    return csv, js
