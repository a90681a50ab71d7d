"""Analyses of an ensemble directory (granseg.ensemble): the same analysis on every replica, combined into one
result whose error bars are the scatter between independent replicas.

Why: the block (time) errors of one run come from contiguous blocks of frames of one trajectory. When the flow
remembers its state longer than a block (slow layering, segregation creeping across the gap) the blocks are not
independent and the block errors are too small. Replicas started from independent initial states are independent
by construction, so the standard error of their mean is honest whatever the correlation time. The block error of
the mean is kept beside it (`Q_se_block`) and the ratio of the two is reported (`error_calibration`): a ratio
well below 1 says the block errors of a single run understate its uncertainty by that factor.

Columns: every quantity Q with a `Q_se` column (profiles: nu, phi, u_over_U, ...; camera: area_fraction, ...)
becomes the mean over replicas, `Q_se` the between-replica standard error of that mean (std(ddof=1)/sqrt(n),
over the replicas where Q is finite) and `Q_se_block` the block error of the mean (sqrt(sum se_i^2)/n). Counts are
summed. meta["error"] says which error `Q_se` is: "replica" here, "block" for a single run.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import RunDirError

__all__ = ["combine_replicas", "ensemble_profiles", "ensemble_camera", "error_calibration", "ensemble_steadiness",
           "error_label", "STEADINESS_QUANTITIES"]

#: quantities of the steadiness check, as TransverseProfiles.steadiness
STEADINESS_QUANTITIES = ("nu", "u_over_U", "sqrtT_over_U", "phi")
_SUMMED = ("count",)
#: columns of a steadiness table (as TransverseProfiles.steadiness)
_NO_STEADINESS = ["quantity", "species", "max_abs_z", "rms_z", "n_points", "steady"]


def _quantities(table):
    """Quantities of a table that carry an error: names Q with a Q_se column (in column order)."""
    return [c for c in table.columns if f"{c}_se" in table.columns]


def combine_replicas(results):
    """One AnalysisResult from the same analysis of every replica (list of AnalysisResult, same rows), with
    between-replica errors (see the module doc). steadiness is left empty (ensemble_steadiness fills it)."""
    from .single import AnalysisResult
    results = list(results)
    if not results:
        raise RunDirError("no replica to combine -- fix: let at least one replica of the ensemble finish "
                          "(`granseg status ENSEMBLE`)")
    first = results[0]
    shape = first.table.shape
    for r in results[1:]:
        if r.table.shape != shape or list(r.table.columns) != list(first.table.columns):
            raise RunDirError(f"replica {r.run} has a table of shape {r.table.shape}, the first replica "
                              f"{shape}; fix: analyse every replica with the same slices")
    n = len(results)
    table = first.table.copy()
    qs = _quantities(table)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for q in qs:
            v = np.stack([r.table[q].to_numpy(dtype=float) for r in results])          # (n, rows)
            s = np.stack([r.table[f"{q}_se"].to_numpy(dtype=float) for r in results])
            k = np.isfinite(v).sum(0)
            mean = np.nanmean(v, axis=0)
            rep = np.nanstd(v, axis=0, ddof=1) / np.sqrt(k) if n > 1 else np.full(len(table), np.nan)
            rep = np.where(k >= 2, rep, np.nan)
            block = np.sqrt(np.nansum(np.where(np.isfinite(v), s, np.nan) ** 2, axis=0)) / k
            block = np.where(k >= 1, block, np.nan)
            table[q] = mean
            table[f"{q}_se"] = rep
            table[f"{q}_se_block"] = block
    for c in _SUMMED:
        if c in table.columns and c not in qs:
            table[c] = np.sum([r.table[c].to_numpy() for r in results], axis=0)
    # keep Q, Q_se, Q_se_block together
    order = []
    for c in first.table.columns:
        if c.endswith("_se") and c[:-3] in qs:
            order += [c, f"{c}_block"]
        else:
            order.append(c)
    table = table[order]
    meta = dict(first.meta)
    meta.update(error="replica" if n > 1 else "block", n_replicas=n, replicas=[str(r.run) for r in results])
    for key in ("nubar_A", "nubar_B"):
        if key in first.meta:
            meta[key] = float(np.mean([float(r.meta[key]) for r in results]))
    for key in ("n_frames_used", "n_frames_run", "n_images", "tracked", "lost", "gaps"):
        if key in first.meta:
            meta[key] = int(sum(int(r.meta.get(key) or 0) for r in results))
    meta["partial"] = any(r.partial for r in results)
    by_note = {}                      # one line per distinct note, naming the replicas it concerns
    for r in results:
        for x in r.notes:
            by_note.setdefault(x, []).append(Path(str(r.run)).name)
    notes = [f"{'every replica' if len(who) == n and n > 1 else ', '.join(who)}: {x}" for x, who in by_note.items()]
    if n == 1:
        notes.append("only one replica: the errors are the block (time) errors of that run")
    elif n < 4:
        notes.append(f"only {n} replicas: the between-replica errors are themselves uncertain by about "
                     f"{100 / np.sqrt(2 * (n - 1)):.0f} %")
    meta["notes"] = notes
    cal = error_calibration(table) if n > 1 else pd.DataFrame(columns=["quantity", "species", "block_over_replica",
                                                                       "n_points"])
    meta["error_calibration"] = cal.to_dict(orient="records")
    return AnalysisResult(table, pd.DataFrame(columns=_NO_STEADINESS), meta)


def error_calibration(table):
    """Block error against replica error, per quantity and species of a combined table: block_over_replica =
    rms(Q_se_block) / rms(Q_se) over the points where both are finite and the replica error is positive; n_points.
    Below 1: the block errors of a single run understate the scatter between independent runs."""
    rows = []
    species = table["species"] if "species" in table.columns else pd.Series(["all"] * len(table))
    for q in _quantities(table):
        if f"{q}_se_block" not in table.columns:
            continue
        for sp in pd.unique(species):
            sel = (species == sp).to_numpy()
            rep = table[f"{q}_se"].to_numpy(dtype=float)[sel]
            blk = table[f"{q}_se_block"].to_numpy(dtype=float)[sel]
            ok = np.isfinite(rep) & np.isfinite(blk) & (rep > 0)
            if not ok.any():
                continue
            ratio = float(np.sqrt(np.mean(blk[ok] ** 2)) / np.sqrt(np.mean(rep[ok] ** 2)))
            rows.append({"quantity": q, "species": sp, "block_over_replica": ratio, "n_points": int(ok.sum())})
    return pd.DataFrame(rows, columns=["quantity", "species", "block_over_replica", "n_points"])


def error_label(meta):
    """The words saying which error a figure or table shows: "errors: between N replicas" or
    "errors: block (time) of one run"."""
    if meta.get("error") == "replica":
        return f"errors: between {meta.get('n_replicas')} replicas"
    return "errors: block (time) of one run"


def _replicas_to_read(path):
    """(Ensemble, [replica run paths to analyse], notes). Complete replicas; when fewer than 2 are complete, every
    replica holding frames (a partial ensemble, said so)."""
    from ..ensemble import Ensemble
    ens = Ensemble.open(path)
    complete = [rd.path for rd in ens.replicas(complete_only=True)]
    notes = []
    if len(complete) == ens.n_replicas:
        return ens, complete, notes
    if len(complete) >= 2:
        notes.append(f"ensemble {ens.describe_status()}: analysed over its {len(complete)} complete replicas")
        return ens, complete, notes
    some = [rd.path for rd in ens.replicas(complete_only=False) if rd.n_frames >= 2]
    if not some:
        raise RunDirError(f"{ens.path}: no replica holds frames yet ({ens.describe_status()}) -- fix: run the "
                          "ensemble (`granseg run ... --replicas N --out` the same folder resumes it)")
    notes.append(f"partial ensemble ({ens.describe_status()}): analysed over the frames its {len(some)} "
                 "replicas finished")
    return ens, some, notes


def _finish(ens, res, notes):
    res.meta.update(run=str(ens.path), ensemble=str(ens.path), status=ens.status,
                    partial=res.meta["partial"] or ens.status != "complete", n_replicas_planned=ens.n_replicas)
    res.meta["notes"] = notes + res.meta["notes"]
    return res


def ensemble_profiles(path, t_from_dagger=None, n_slices=20, slice_width=None, n_blocks=10, t_to_dagger=None,
                      steadiness=True):
    """Center-averaged profiles of every replica of the ensemble at `path` (arguments as
    granseg.analysis.run.run_profiles; t-dagger = t U / Y), combined with between-replica errors
    (combine_replicas). steadiness=True adds ensemble_steadiness (first vs second half of the averaging window)."""
    from .single import ProfilesAnalysis
    ens, paths, notes = _replicas_to_read(path)
    res = combine_replicas([ProfilesAnalysis(p, t_from_dagger, n_slices, slice_width, n_blocks,
                                             t_to_dagger).run_analysis() for p in paths])
    if steadiness and len(paths) >= 2:
        res.steadiness = _steadiness(paths, res, n_slices, slice_width, n_blocks)
        res.meta["steady"] = bool(res.steadiness.steady.all()) if len(res.steadiness) else None
    return _finish(ens, res, notes)


def ensemble_camera(path, t_from_dagger=None, n_strips=10, depth=None, n_blocks=10, t_to_dagger=None, source="auto"):
    """The virtual camera (granseg.analysis.run.run_camera, same arguments) of every replica, combined with
    between-replica errors. The steadiness table is the first replica's (block errors)."""
    from .single import CameraAnalysis
    ens, paths, notes = _replicas_to_read(path)
    results = [CameraAnalysis(p, t_from_dagger, n_strips, depth, n_blocks, t_to_dagger, source).run_analysis()
               for p in paths]
    res = combine_replicas(results)
    res.steadiness = results[0].steadiness
    return _finish(ens, res, notes)


def _halves(run_path, t_from_dagger, t_to_dagger):
    """(t_from, t_split_lo, t_split_hi, t_to) in t-dagger: the averaging window's frames cut in two halves."""
    from ..rundir import RunDir
    from .single import averaging_times
    rd = RunDir.open(run_path)
    times, _ = averaging_times(rd, t_from_dagger, min_frames=4, t_to_dagger=t_to_dagger)
    ts = rd.case.time_scale
    h = len(times) // 2
    return times[0] / ts, times[h - 1] / ts, times[h] / ts, times[-1] / ts


def _steadiness(paths, full, n_slices, slice_width, n_blocks):
    """The replica steadiness table; empty when a replica has fewer than 4 frames in the window (as one run's)."""
    from .single import ProfilesAnalysis
    halves = [[], []]
    try:
        cuts = [_halves(p, full.t_from_dagger, full.t_to_dagger) for p in paths]
    except RunDirError:
        return pd.DataFrame(columns=_NO_STEADINESS)
    for p, (a, b1, b2, c) in zip(paths, cuts):
        halves[0].append(ProfilesAnalysis(p, a, n_slices, slice_width, max(2, n_blocks // 2), b1).run_analysis())
        halves[1].append(ProfilesAnalysis(p, b2, n_slices, slice_width, max(2, n_blocks // 2), c).run_analysis())
    from .compare import compare_profiles, summarize_comparison
    h1, h2 = combine_replicas(halves[0]).table, combine_replicas(halves[1]).table
    # second half against first, in units of the halves' combined replica errors
    st = summarize_comparison(compare_profiles(h2, h1, quantities=STEADINESS_QUANTITIES))
    st = st.rename(columns={"agree": "steady"})
    st["species"] = pd.Categorical(st.species, ["A", "B", "mixture"])
    st["quantity"] = pd.Categorical(st.quantity, STEADINESS_QUANTITIES)
    st = st.sort_values(["species", "quantity"]).astype({"species": str, "quantity": str})
    return st[_NO_STEADINESS].reset_index(drop=True)


def ensemble_steadiness(path, t_from_dagger=None, n_slices=20, slice_width=None, n_blocks=10, t_to_dagger=None):
    """Drift of the ensemble between the first and second half of the averaging window (t-dagger), from replica
    errors: ensemble means of each half, z = (second - first) / sqrt(se_1^2 + se_2^2) with the between-replica
    errors of each half. DataFrame like TransverseProfiles.steadiness: quantity, species, max_abs_z, rms_z,
    n_points, steady (rms_z < 2). Needs 2 replicas with frames."""
    _, paths, _ = _replicas_to_read(path)
    if len(paths) < 2:
        raise RunDirError(f"{path}: the replica steadiness check needs at least 2 replicas with frames -- fix: run "
                          "more replicas (--replicas 4)")
    full = ensemble_profiles(path, t_from_dagger, n_slices, slice_width, n_blocks, t_to_dagger, steadiness=False)
    return _steadiness(paths, full, n_slices, slice_width, n_blocks)
