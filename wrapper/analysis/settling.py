"""Settling: how long the profiles across the gap take to reach their steady state, from run directories.

A run that starts from a state that is not the steady flow (the window from its initial state, a bed released
from the pull-up of a parabola) develops. Its frames are cut into time blocks of a fixed width in t-dagger = t U / Y
(counted from t = 0), and each block gives the center-averaged profiles (granseg.analysis.profiles over the block's
frames: phi per species, nu, u/U and sqrt(T)/U of the mixture). The late-time (steady) profile comes from the
run's last part. A block is *within* the steady state when, for every checked quantity, the RMS over the slices of
its difference from the late-time profile is at most that quantity's tolerance, in the quantity's own units
(defaults: phi 0.05 per species, u/U 0.02, sqrt(T)/U 0.01, nu 0.01). The settling t-dagger is the start of the
first block from which every block before the late part is within.

Why per replica, then averaged: the criterion compares one block's profile with the late profile, and the block's
noise counts in that difference. Applied to the mean of N replicas, the noise shrinks as 1/sqrt(N) and the
settling time found would change with N. Applied to each replica (the same noise whatever N) and then averaged,
the expected settling time does not depend on N; only its error shrinks. The error of the mean is the
between-replica standard error; with one run it is a bootstrap over the frames of each block and of the late part
(frames are correlated in time, so this understates the error, as block errors do; replicas are honest). Either is
combined in quadrature with the block resolution w / sqrt(12) (every settling time is a block start, and replicas
that settle alike share that rounding).

The scalar segregation measure of the settling curve is the separation of the species across the gap,
dy/Y = (<y>_B - <y>_A) / Y, with <y>_alpha the number-density-weighted mean slice centre of species alpha.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import warnings

import numpy as np
import pandas as pd

from ..errors import RunDirError
from .profiles import AnalysisError, TransverseProfiles, slice_edges
from .stats import sum_frames

#: default tolerances, in each quantity's own units
DEFAULT_TOLERANCES = {"phi": 0.05, "u_over_U": 0.02, "sqrtT_over_U": 0.01, "nu": 0.01}
#: the profile rows (species, or the mixture) on which each quantity is checked
CHECK_ROWS = {"phi": (0, 1), "nu": (2,), "u_over_U": (2,), "sqrtT_over_U": (2,)}
ROW_LABELS = ("A", "B", "mixture")
NORMS = ("rms", "max")


@dataclass
class SettlingResult:
    """What settling_analysis returns.

    curve: one row per block and replica ("mean" for the replica mean): block, t_dagger_lo, t_dagger_hi,
        t_dagger (block centre), late (bool: block in the late part), dev_<q> (deviation from the late profile,
        in the quantity's units, RMS or max over slices), within (bool), seg (dy/Y) and, for "mean", seg_se.
    profiles: the replica-mean block profiles, one row per block, slice and species: t_dagger, y_over_Y, phi,
        nu, u_over_U, sqrtT_over_U (the heat map's input).
    meta: settling t-dagger and its error, t [s], per-replica times, criterion, blocks, late part, notes.
    """
    curve: pd.DataFrame
    profiles: pd.DataFrame
    meta: dict = field(default_factory=dict)

    @property
    def t_dagger(self):
        """Settling t-dagger (NaN when not every replica settled before the late part)."""
        return float(self.meta["t_settle_dagger"])

    @property
    def t_dagger_se(self):
        return float(self.meta["t_settle_dagger_se"])

    @property
    def notes(self):
        return list(self.meta.get("notes", []))


def expand_runs(paths):
    """Run directories to analyse from RUN arguments: a run directory as it is, an ensemble directory as its
    replicas (the complete ones; see granseg.analysis.ensemble). Returns (list of Path, notes)."""
    from ..ensemble import is_ensemble
    out, notes = [], []
    for p in paths:
        if is_ensemble(p):
            from .ensemble import _replicas_to_read
            _, reps, n = _replicas_to_read(p)
            out += [Path(r) for r in reps]
            notes += list(n)
        else:
            out.append(Path(p))
    if not out:
        raise RunDirError("no run directory given -- fix: pass one or more run directories of `granseg run`")
    return out, notes


class _History:
    """One run's frames accumulated once (per-frame sums of TransverseProfiles), so that any frame range gives
    its profiles without reading the frames again."""

    def __init__(self, path, n_slices):
        from .single import RunAnalysis
        ana = RunAnalysis(path)
        self.run, self.notes, case, obs = ana.run, ana.notes, ana.case, ana.observation
        self.case, self.scene_kind, self.path = case, ana.scene.kind, Path(path)
        self.edges = slice_edges(0.0, obs.Y, n_slices)
        self.prof = TransverseProfiles(self.edges, obs.cross_section, case.U, [s.mass for s in case.species],
                                       [s.radius for s in case.species], obs.Y,
                                       y_theory_offset=0.5 * (case.cell.d + case.r_AB), y_period=obs.y_period)
        for fr in ana.run.iter_frames():
            x, v, sp, r, _ = ana.observe(fr)
            self.prof.accumulate(x, v, sp, r, fr.t)
        self.t_dagger = np.asarray(self.prof.times) / case.time_scale
        if self.t_dagger.size < 2:
            raise RunDirError(f"{path} holds {self.t_dagger.size} frame(s); the settling analysis needs frames "
                              "through the run -- fix: let the run write frames (--set output_dtdagger=0.5)")
        self.per_frame = self.prof._per_frame()
        self.per_frame["_nframes"] = np.ones(self.t_dagger.size)

    def quantities(self, idx):
        """Profile quantities (name -> (M, 3): A, B, mixture) over the frames idx (index array)."""
        pf = {k: v[idx] for k, v in self.per_frame.items()}
        return self.prof._quantities(sum_frames(pf))

    def signature(self):
        c = self.case
        return (c.name, self.scene_kind, round(c.U, 12), round(c.cell.Y, 12))


def gravity_label(run):
    """What body force a run felt, for tables and legends: the case's gravity history (its describe()), the
    engine's constant gravity settings, or "none"."""
    try:
        hist = getattr(run.case, "gravity", None)
    except Exception:   # noqa: BLE001 -- a label must not stop an analysis
        hist = None
    if hist is not None:
        return hist.describe()
    knobs = run.record.get("knobs") or {}
    g = [float(knobs.get(k, 0.0) or 0.0) for k in ("gravity_x", "gravity_y", "gravity_z")]
    if any(g):
        return "constant g = ({:g}, {:g}, {:g}) m/s^2".format(*g)
    accel = knobs.get("residual_accel")
    if accel and any(float(a) for a in str(accel).split()):
        return f"residual_accel {accel} m/s^2" + (f", jitter {knobs['residual_jitter']}"
                                                  if knobs.get("residual_jitter") else "")
    return "none"


def _sampled(qs, tolerances):
    """Per checked quantity, the (slice, row) entries finite in every one of the quantity dicts qs: the slices
    compared. A slice sampled in some blocks only (near a wall, a few centres) would otherwise enter some
    deviations and not others, with a large and noisy difference each time it does."""
    return {name: np.all([np.isfinite(q[name][:, CHECK_ROWS[name]]) for q in qs], axis=0) for name in tolerances}


def _deviation(q, late, tolerances, norm, mask=None):
    """Deviation of block quantities q from the late ones per checked quantity (dict name -> float); mask (from
    _sampled) restricts the slices compared."""
    out = {}
    for name in tolerances:
        rows = CHECK_ROWS[name]
        d = q[name][:, rows] - late[name][:, rows]
        d = d[mask[name]] if mask is not None else d.ravel()
        d = d[np.isfinite(d)]
        if not d.size:
            out[name] = np.nan
        elif norm == "max":
            out[name] = float(np.max(np.abs(d)))
        else:
            out[name] = float(np.sqrt(np.mean(d ** 2)))
    return out


def _separation(q, yc, Y):
    """dy/Y = (<y>_B - <y>_A) / Y from the number densities of a block (see the module doc)."""
    n = q["n"]
    with np.errstate(invalid="ignore", divide="ignore"):
        ya = np.sum(n[:, 0] * yc) / np.sum(n[:, 0])
        yb = np.sum(n[:, 1] * yc) / np.sum(n[:, 1])
    return float((yb - ya) / Y)


def _settle_time(within, lo, n_pre):
    """Start (t-dagger) of the first block from which all blocks before the late part (the first n_pre) are
    within; NaN if the last of them is not."""
    w = np.asarray(within[:n_pre], dtype=bool)
    if not w.size or not w[-1]:
        return np.nan
    bad = np.flatnonzero(~w)
    k = 0 if not bad.size else int(bad[-1]) + 1
    return float(lo[k])


def _evaluate(hist, groups, late_idx, tolerances, norm, noise=None, mask=None):
    """Per block: quantities, deviations, within, separation; returns (list of q, late q, DataFrame).

    noise: None, or dict quantity -> the expected RMS deviation of a block from the late profile by noise alone;
    it is then subtracted in quadrature (dev_<q> the estimate of the noise-free deviation, dev_raw_<q> as
    measured) before the criterion. mask: the slices compared (default: those sampled in every block and in the
    late part)."""
    late = hist.quantities(late_idx)
    yc = 0.5 * (hist.edges[:-1] + hist.edges[1:])
    blocks = [hist.quantities(idx) for idx in groups]
    if mask is None:
        mask = _sampled(blocks + [late], tolerances)
    qs, rows = [], []
    for k, q in enumerate(blocks):
        dev = _deviation(q, late, tolerances, norm, mask)
        row = {"block": k}
        if noise is not None:
            row.update({f"dev_raw_{n}": v for n, v in dev.items()})
            dev = {n: float(np.sqrt(max(v ** 2 - noise[n] ** 2, 0.0))) if np.isfinite(v) else v
                   for n, v in dev.items()}
        within = all(np.isfinite(v) and v <= tolerances[n] for n, v in dev.items())
        qs.append(q)
        row.update({**{f"dev_{n}": v for n, v in dev.items()}, "within": within,
                    "seg": _separation(q, yc, hist.edges[-1])})
        rows.append(row)
    return qs, late, pd.DataFrame(rows), mask


def _block_noise(df, n_pre, tolerances):
    """Expected RMS deviation of one block from the late profile by noise alone, from the late blocks (which
    deviate from their own mean by noise, reduced by (n-1)/n; a block before the late part deviates by its noise
    and the late profile's, a factor (n+1)/n): dict quantity -> value (NaN with fewer than 2 late blocks)."""
    late = df[df.block >= n_pre]
    n = len(late)
    out = {}
    for q in tolerances:
        col = f"dev_raw_{q}" if f"dev_raw_{q}" in late else f"dev_{q}"
        v = late[col].to_numpy(dtype=float)
        v = v[np.isfinite(v)]
        out[q] = float(np.sqrt(np.mean(v ** 2) * (n + 1) / (n - 1))) if n >= 2 and v.size else float("nan")
    return out


def late_start(t_end, block, late_from=None, late_fraction=1.0 / 3.0):
    """Start of the late part in t-dagger, on a block boundary: late_from, or t_end (1 - late_fraction),
    rounded up to a whole number of blocks."""
    t = t_end * (1.0 - late_fraction) if late_from is None else float(late_from)
    return float(np.ceil(t / block - 1e-9) * block)


def settling_analysis(paths, block=1.0, late_from=None, late_fraction=1.0 / 3.0, tolerances=None, n_slices=10,
                      norm="rms", n_boot=100, seed=0, subtract_noise=False):
    """Settling time of one or several runs (replicas of one case and scene).

    paths: run directories (or ensemble directories, expanded to their replicas). block: block width in t-dagger.
    late_from: start of the late part in t-dagger (default: the last late_fraction of the shortest run),
    rounded up to a block boundary. tolerances: dict quantity -> tolerance in its units (keys of
    DEFAULT_TOLERANCES; default all of them); norm: "rms" or "max" over the slices. n_boot: bootstrap samples of
    the one-run error. subtract_noise: subtract one block's noise (estimated from the run's late blocks) from each
    deviation in quadrature before the criterion (rms norm only), so that the criterion tests the noise-free
    deviation and noisy quantities (phi in a small box) can settle. Returns SettlingResult. Raises AnalysisError /
    RunDirError naming the setting or run.
    """
    tol = dict(DEFAULT_TOLERANCES if tolerances is None else tolerances)
    for k, v in tol.items():
        if k not in DEFAULT_TOLERANCES:
            raise AnalysisError(f"unknown settling quantity {k!r} -- fix: use one of {', '.join(DEFAULT_TOLERANCES)}")
        if not np.isfinite(v) or v <= 0:
            raise AnalysisError(f"tolerance of {k} = {v} must be a positive number (in {k}'s own units) -- fix: "
                                f"e.g. {k}={DEFAULT_TOLERANCES[k]}")
    if not tol:
        raise AnalysisError("no quantity to check -- fix: give at least one tolerance, e.g. phi=0.05")
    if norm not in NORMS:
        raise AnalysisError(f"norm {norm!r} -- fix: use one of {', '.join(NORMS)}")
    if subtract_noise and norm != "rms":
        raise AnalysisError("subtracting the noise needs the rms norm (noise adds in quadrature to an RMS, not to a "
                            "maximum) -- fix: drop --norm max or --subtract-noise")
    if not np.isfinite(block) or block <= 0:
        raise AnalysisError(f"block width {block} t-dagger must be positive -- fix: pass e.g. --block 1")
    if not 0.0 < late_fraction < 1.0:
        raise AnalysisError(f"late fraction {late_fraction} must lie strictly between 0 and 1 -- fix: e.g. 0.33")
    run_paths, notes = expand_runs(paths)
    hists = [_History(p, n_slices) for p in run_paths]
    sig = hists[0].signature()
    for h in hists[1:]:
        if h.signature() != sig:
            raise RunDirError(f"{h.path} is a run of {h.signature()[:2]}, {hists[0].path} of {sig[:2]} (case, "
                              "scene): replicas must share case and scene -- fix: pass runs of one case and scene")
    for h in hists:
        notes += [f"{h.path.name}: {n}" for n in h.notes]
    t_end = min(float(h.t_dagger.max()) for h in hists)
    tol_t = 1e-6 * block
    n_blocks = int(np.floor(t_end / block + 1e-6))
    t_late = late_start(t_end, block, late_from, late_fraction)
    n_pre = int(round(t_late / block))
    shortest = min(hists, key=lambda h: float(h.t_dagger.max())).path
    if n_pre < 1 or n_blocks - n_pre < 1:
        raise RunDirError(
            f"{shortest} spans t-dagger {t_end:.4g}: too short for blocks of {block:g} before a late-time part "
            f"from t-dagger {t_late:.4g} (it needs at least one block before it and one in it) -- fix: run longer "
            "(`granseg extend RUN --duration ...`), or pass a smaller --block or --late-from")
    lo = np.arange(n_blocks) * block
    per_run, evals = [], []
    for h in hists:
        t = h.t_dagger
        groups = []
        for k in range(n_blocks):
            hi = lo[k] + block + (tol_t if k == n_blocks - 1 else -tol_t)
            idx = np.flatnonzero((t >= lo[k] - tol_t) & (t < hi))
            if idx.size < 1:
                raise RunDirError(f"{h.path}: no frame in block t-dagger {lo[k]:.4g}-{lo[k] + block:.4g} -- fix: "
                                  "pass a wider --block or write frames more often (output_dtdagger)")
            groups.append(idx)
        late_idx = np.flatnonzero((t >= t_late - tol_t) & (t <= t_end + tol_t))
        qs, late, df, mask = _evaluate(h, groups, late_idx, tol, norm)
        noise = _block_noise(df, n_pre, tol)
        if subtract_noise:
            if n_blocks - n_pre < 2:
                raise RunDirError(f"{h.path}: subtracting the noise needs at least 2 blocks in the late part (from "
                                  f"t-dagger {t_late:.4g}) -- fix: pass a smaller --block or an earlier --late-from")
            qs, late, df, mask = _evaluate(h, groups, late_idx, tol, norm, noise, mask)
        ts = _settle_time(df.within.values, lo, n_pre)
        per_run.append(ts)
        evals.append((h, groups, late_idx, qs, late, df, noise, mask))

    n = len(hists)
    settled = np.isfinite(per_run)
    boot_se = rep_se = np.nan
    resolution = block / np.sqrt(12.0)     # every time is a block start: common to replicas settling alike
    if not settled.all():
        who = [hists[i].path.name for i in np.flatnonzero(~settled)]
        notes.append(f"{len(who)} of {n} run(s) not settled before the late part from t-dagger {t_late:.4g} "
                     f"({', '.join(who)}): run longer or loosen the tolerances")
        t_mean, t_se, err = np.nan, np.nan, "none"
    elif n > 1:
        t_mean = float(np.mean(per_run))
        rep_se = float(np.std(per_run, ddof=1) / np.sqrt(n))
        t_se = float(np.hypot(rep_se, resolution))
        err = "replica"
        if n < 4:
            notes.append(f"only {n} replicas: the between-replica error is itself uncertain by about "
                         f"{100 / np.sqrt(2 * (n - 1)):.0f} %")
    else:
        t_mean = float(per_run[0])
        boot = _bootstrap(evals[0], lo, n_pre, tol, norm, n_boot, seed, subtract_noise)
        boot_se = float(np.nanstd(boot, ddof=1)) if np.isfinite(boot).sum() > 1 else 0.0
        t_se = float(np.hypot(boot_se, resolution))
        err = "bootstrap"
        notes.append("one run: the error is a bootstrap over frames within blocks plus the block resolution; "
                     "frames are correlated in time, so it understates the error (replicas give honest ones)")

    curve, profiles = _tables(evals, lo, block, n_pre, tol, norm, hists)
    # the late part must itself be steady: its halves compared with the same norm (a still-developing run gives a
    # settling time that only tracks where the late part starts)
    # by noise alone the halves differ by about one block's noise x sqrt(2 / blocks per half)
    drift = {q: [] for q in tol}
    for h, _, late_idx, _, _, _, _, mask in evals:
        half = late_idx.size // 2
        if half >= 1:
            a, b = h.quantities(late_idx[:half]), h.quantities(late_idx[half:])
            both = {k: m & _sampled([a, b], tol)[k] for k, m in mask.items()}
            d = _deviation(a, b, tol, norm, both)
            for q in tol:
                drift[q].append(d[q])
    drift = {q: float(np.nanmean(v)) if v else np.nan for q, v in drift.items()}
    half_blocks = max(0.5 * (n_blocks - n_pre), 1.0)
    drift_noise = {q: float(np.nanmean([ev[6][q] for ev in evals])) * np.sqrt(2.0 / half_blocks) for q in tol}
    over = [q for q in tol if np.isfinite(drift[q]) and drift[q] > tol[q]]
    drifting = [q for q in over if not drift[q] <= 2.0 * drift_noise[q]]
    if drifting:
        notes.append("the late part is itself drifting (" + ", ".join(
            f"{q}: halves differ by {drift[q]:.3g} > {tol[q]:g}, noise alone ~{drift_noise[q]:.2g}"
            for q in drifting) + "): the late profile is not steady and the settling time is a lower bound -- "
            "run longer")
    unsure = [q for q in over if q not in drifting]
    if unsure:
        notes.append("the halves of the late part differ by more than the tolerance, but within their noise (" +
                     ", ".join(f"{q}: {drift[q]:.3g}, noise alone ~{drift_noise[q]:.2g}" for q in unsure) +
                     "): too noisy to tell whether the late part is steady -- use a longer late part")
    if settled.all() and np.all(np.asarray(per_run) >= t_late - block - 1e-9):
        notes.append(f"every run settles only in the last block before the late part (t-dagger {t_late:.4g}): the "
                     "profiles may still be approaching it -- check with a longer run or a later --late-from")
    # the late blocks' deviation from their own mean gives the noise of one block: the floor of the criterion
    floor = {q: float(np.nanmean([ev[6][q] for ev in evals])) for q in tol}
    for q, f in floor.items():
        if not subtract_noise and f > 0.7 * tol[q]:
            notes.append(f"{q}: one block's noise ({f:.3g}, from the late blocks' deviation from the late profile) "
                         f"is near or above its tolerance {tol[q]:g}, so the criterion measures noise -- use wider "
                         "blocks (--block), --subtract-noise, a larger box, or a looser tolerance")
        elif subtract_noise and f > 2.0 * tol[q]:
            notes.append(f"{q}: the subtracted noise of one block ({f:.3g}) is over twice its tolerance {tol[q]:g}, "
                         "so the noise-free deviation is uncertain -- use wider blocks (--block)")
    late_rows = curve[(curve.replica == "mean") & curve.late]
    case = hists[0].case
    meta = {
        "runs": [str(h.path) for h in hists], "case": case.name, "scene": hists[0].scene_kind,
        "engine": hists[0].run.record.get("engine"), "n_replicas": n,
        "gravity": sorted({gravity_label(h.run) for h in hists}),
        "t_settle_dagger": t_mean, "t_settle_dagger_se": t_se, "error": err,
        "t_settle_dagger_bootstrap_se": boot_se, "t_settle_dagger_replica_se": rep_se,
        "t_settle_dagger_resolution": float(resolution),
        "t_settle_s": t_mean * case.time_scale, "t_settle_s_se": t_se * case.time_scale,
        "time_scale_s": case.time_scale, "U": case.U, "Y": case.cell.Y,
        "per_replica_t_dagger": [float(x) for x in per_run],
        "criterion": {"tolerances": tol, "norm": norm, "rows": {k: [ROW_LABELS[i] for i in CHECK_ROWS[k]]
                                                                   for k in tol},
                      "applied": "per replica, then averaged", "subtract_noise": bool(subtract_noise)},
        "block_dagger": float(block), "n_blocks": int(n_blocks), "late_from_dagger": t_late,
        "t_end_dagger": t_end, "n_slices": int(n_slices), "noise_floor": floor,
        "late_drift": drift, "late_drift_noise": drift_noise, "late_steady": not drifting,
        "seg_late": float(late_rows.seg.mean()), "seg_late_se": _late_seg_se(evals, n),
        "species": [{"name": s.name, "material": s.material, "radius": s.radius} for s in case.species],
        "notes": notes,
    }
    return SettlingResult(curve, profiles, meta)


def _late_seg_se(evals, n):
    """Error of the late-time separation: between replicas, or over the late blocks of one run."""
    yc = 0.5 * (evals[0][0].edges[:-1] + evals[0][0].edges[1:])
    Y = evals[0][0].edges[-1]
    vals = [_separation(ev[4], yc, Y) for ev in evals]
    if n > 1:
        return float(np.std(vals, ddof=1) / np.sqrt(n))
    h, groups, late_idx = evals[0][0], evals[0][1], evals[0][2]
    seg = [_separation(h.quantities(g), yc, Y) for g in groups if np.isin(g, late_idx).all()]
    return float(np.std(seg, ddof=1) / np.sqrt(len(seg))) if len(seg) > 1 else float("nan")


def _bootstrap(ev, lo, n_pre, tol, norm, n_boot, seed, subtract_noise=False):
    """Settling times of one run with the frames of every block (and of the late part) resampled (the noise
    estimate, when subtracted, kept at the run's)."""
    h, groups, late_idx, noise, mask = ev[0], ev[1], ev[2], ev[6], ev[7]
    rng = np.random.default_rng(seed)
    out = np.empty(int(n_boot))
    for b in range(int(n_boot)):
        g = [rng.choice(idx, idx.size) for idx in groups[:n_pre]]
        li = rng.choice(late_idx, late_idx.size)
        # the run's slices (one left unsampled by the resampling drops out of that block's deviation)
        _, _, df, _ = _evaluate(h, g, li, tol, norm, noise if subtract_noise else None, mask)
        out[b] = _settle_time(df.within.values, lo, n_pre)
    return out


def _tables(evals, lo, block, n_pre, tol, norm, hists):
    """The curve (per replica and their mean) and the mean block profiles."""
    parts = []
    for h, _, _, _, _, df, _, _ in evals:
        d = df.copy()
        d.insert(0, "replica", h.path.name)
        parts.append(d)
    # the replica mean: the mean of the replicas' block quantities, against the mean late profile
    keys = ("phi", "nu", "u_over_U", "sqrtT_over_U", "n")
    nb = len(lo)
    with warnings.catch_warnings():       # a slice empty in every replica stays NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        mean_q = [{k: np.nanmean([ev[3][b][k] for ev in evals], axis=0) for k in keys} for b in range(nb)]
        mean_late = {k: np.nanmean([ev[4][k] for ev in evals], axis=0) for k in keys}
    yc = 0.5 * (hists[0].edges[:-1] + hists[0].edges[1:])
    Y = hists[0].edges[-1]
    rows = []
    mask = _sampled(mean_q + [mean_late], tol)
    for b in range(nb):
        dev = _deviation(mean_q[b], mean_late, tol, norm, mask)
        segs = [r.seg.values[b] for r in parts]
        rows.append({"replica": "mean", "block": b, **{f"dev_{n}": v for n, v in dev.items()},
                     "within": all(np.isfinite(v) and v <= tol[n] for n, v in dev.items()),
                     "seg": _separation(mean_q[b], yc, Y),
                     "seg_se": float(np.std(segs, ddof=1) / np.sqrt(len(segs))) if len(segs) > 1 else np.nan})
    parts.append(pd.DataFrame(rows))
    curve = pd.concat(parts, ignore_index=True)
    curve.insert(2, "t_dagger_lo", lo[curve.block.values])
    curve.insert(3, "t_dagger_hi", lo[curve.block.values] + block)
    curve.insert(4, "t_dagger", lo[curve.block.values] + 0.5 * block)
    curve.insert(5, "late", curve.block.values >= n_pre)
    prow = []
    for b in range(nb):
        for j, lab in enumerate(ROW_LABELS):
            prow.append(pd.DataFrame({"block": b, "t_dagger": lo[b] + 0.5 * block, "slice": np.arange(yc.size),
                                      "species": lab, "y_over_Y": yc / Y,
                                      **{k: mean_q[b][k][:, j] for k in keys if k != "n"}}))
    return curve, pd.concat(prow, ignore_index=True)


def steady_profiles(paths, block=1.0, late_from=None, late_fraction=1.0 / 3.0, n_slices=10):
    """The late-time profiles of a set of runs: one AnalysisResult (granseg.analysis.profiles over each run's
    late part, the same rule as settling_analysis), combined over runs with between-replica errors when there
    are several, the block errors of the one run otherwise."""
    from .ensemble import combine_replicas
    from .single import ProfilesAnalysis, open_single_run
    run_paths, _ = expand_runs(paths)
    results, gravity = [], set()
    for p in run_paths:
        run, _ = open_single_run(p)
        gravity.add(gravity_label(run))
        t_end = float(run.times.max()) / run.case.time_scale
        t_late = late_start(t_end, block, late_from, late_fraction)
        if t_late >= t_end:
            raise RunDirError(f"{p} spans t-dagger {t_end:.4g}, which leaves no late-time part from t-dagger "
                              f"{t_late:.4g} -- fix: run longer, or pass a smaller --late-from")
        results.append(ProfilesAnalysis(p, t_from_dagger=t_late, n_slices=n_slices).run_analysis())
    res = results[0] if len(results) == 1 else combine_replicas(results)
    res.meta["gravity"] = sorted(gravity)
    return res


def compare_steady(paths_a, paths_b, block=1.0, late_from=None, late_fraction=1.0 / 3.0, n_slices=10,
                   tolerances=None):
    """The jitter sensitivity comparator: the steady (late-time) profiles of two sets of runs (e.g. with and
    without residual-gravity jitter) compared in units of their combined errors (granseg.analysis.compare).

    Returns (comparison table, summary, meta). summary (per species and quantity, the checked rows of
    settling_analysis only): rms_diff (in the quantity's units), rms_z, max_abs_z, n_points, agree (rms_z < 2);
    meta["distinguishable"] is True when any checked quantity disagrees (rms_z >= 2)."""
    from .compare import compare_profiles, summarize_comparison
    tol = dict(DEFAULT_TOLERANCES if tolerances is None else tolerances)
    a = steady_profiles(paths_a, block, late_from, late_fraction, n_slices)
    b = steady_profiles(paths_b, block, late_from, late_fraction, n_slices)
    cmp = compare_profiles(a.table, b.table, quantities=list(tol))
    summary = summarize_comparison(cmp)
    keep = np.zeros(len(summary), dtype=bool)
    for q in tol:
        keep |= (summary.quantity == q).values & summary.species.isin([ROW_LABELS[i] for i in CHECK_ROWS[q]]).values
    summary = summary[keep].reset_index(drop=True)
    summary["tolerance"] = [tol[q] for q in summary.quantity]
    summary["exceeds_tolerance"] = summary.rms_diff > summary.tolerance
    notes = []
    for name, r in (("first", a), ("second", b)):
        if r.meta.get("error") != "replica":
            notes.append(f"the {name} set is one run: its errors are block (time) errors, which understate the "
                         "scatter of slowly relaxing quantities (phi of a minority species above all); give "
                         "replicas for honest errors")
    meta = {name: {"runs": r.meta.get("replicas") or [r.run], "error": r.meta.get("error"),
                   "t_from_dagger": r.meta.get("t_from_dagger"), "gravity": r.meta["gravity"]}
            for name, r in (("a", a), ("b", b))}
    meta.update({"distinguishable": bool((~summary.agree).any()), "material": bool(summary.exceeds_tolerance.any()),
                 "n_slices": int(n_slices), "notes": notes})
    return cmp, summary, meta
