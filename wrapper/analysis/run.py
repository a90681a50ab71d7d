"""Entry points of the analyses, for a run directory or an ensemble directory (granseg.ensemble): open and check
it, and compute profiles, the virtual camera or the flow development. The CLI modules call only these functions.

One run is analysed by the drivers of analysis/single.py (block errors over time); an ensemble by
analysis/ensemble.py, which combines its replicas' results with between-replica errors.
"""

from .single import (AnalysisResult, CameraAnalysis, DevelopmentAnalysis, ProfilesAnalysis, RunAnalysis,  # noqa: F401
                     averaging_times, camera_stride, open_single_run)

__all__ = ["AnalysisResult", "RunAnalysis", "ProfilesAnalysis", "CameraAnalysis", "DevelopmentAnalysis",
           "averaging_times", "camera_stride", "open_run", "open_single_run", "run_profiles", "run_camera",
           "run_development", "write_result"]


def open_run(path):
    """Open a run directory and check it holds frames. Returns (RunDir, notes) where notes are strings to show the
    user (partial run). An ensemble directory (granseg.ensemble) gives (Ensemble, notes), checked to have a replica
    with frames. Raises RunDirError for a missing, empty or unknown-format directory."""
    from ..ensemble import is_ensemble
    if is_ensemble(path):
        from .ensemble import _replicas_to_read
        ens, paths, notes = _replicas_to_read(path)
        open_run(paths[0])
        return ens, notes
    return open_single_run(path)


def run_profiles(path, t_from_dagger=None, n_slices=20, slice_width=None, n_blocks=10, t_to_dagger=None):
    """Center-averaged profiles of a run over its scene's averaged region (window: whole window; track: lower
    straight, x1 <= x < x2; box: whole box).

    Returns AnalysisResult(table = TransverseProfiles.profiles, steadiness, meta); meta adds nubar_A/B
    (mean volume fractions of the averaged region, used in eq 28; also `result.nubar`), the slicing and
    error = "block". An ensemble directory gives the replicas' profiles combined, with error = "replica"
    (granseg.analysis.ensemble.ensemble_profiles).
    """
    from ..ensemble import is_ensemble
    if is_ensemble(path):
        from .ensemble import ensemble_profiles
        return ensemble_profiles(path, t_from_dagger, n_slices, slice_width, n_blocks, t_to_dagger)
    return ProfilesAnalysis(path, t_from_dagger, n_slices, slice_width, n_blocks, t_to_dagger).run_analysis()


def run_camera(path, t_from_dagger=None, n_strips=10, depth=None, n_blocks=10, t_to_dagger=None, source="auto"):
    """Virtual camera of a run (section 5). depth [m] defaults to r_AB. source: "auto" reads the run's observed
    series (the observation region at the camera rate, rundir.ObservedSeries) when it has one, else its frames;
    "observed" or "frames" force one (meta["source"] says which was read). Returns AnalysisResult with the
    VirtualCamera.strips table; meta adds tracking counts, strips, depth, F and camera gaps. An ensemble directory
    gives the replicas' cameras combined with between-replica errors (granseg.analysis.ensemble)."""
    from ..ensemble import is_ensemble
    if is_ensemble(path):
        from .ensemble import ensemble_camera
        return ensemble_camera(path, t_from_dagger, n_strips, depth, n_blocks, t_to_dagger, source)
    return CameraAnalysis(path, t_from_dagger, n_strips, depth, n_blocks, t_to_dagger, source).run_analysis()


def run_development(path, t_from_dagger=None, bin_width=0.01, n_blocks=10, t_to_dagger=None):
    """Cross-sectional averaged volume fraction along a track run (Fig 3). Returns AnalysisResult with the
    FlowDevelopment.profile table; meta adds L, Rc, x1, x2, bin_width."""
    return DevelopmentAnalysis(path, t_from_dagger, bin_width, n_blocks, t_to_dagger).run_analysis()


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

