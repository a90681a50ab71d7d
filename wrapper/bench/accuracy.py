"""Speed-accuracy chart on the periodic window: cost (wall s per unit t-dagger) against deviation of the profiles
from a converged hard-sphere reference, in units of the statistical error.

Protocol (one case, one initial state shared by every run):
* reference: the reference DEM (the paper's method) at a fine overlap tolerance (`REFERENCE_KNOBS`), run for the
  same t-dagger T as every sweep point. It is the hard-sphere limit the soft-sphere engines approximate.
* noise floor: the same reference settings from a different seed; its deviation from the reference is what
  statistics alone gives (rms z near 1 when the standard errors are honest). A point whose deviation is at the
  noise floor is as accurate as this run length can tell -- not "more accurate" than another such point.
* each sweep point: engine + resolution knobs (LIGGGHTS/YADE: overlap_fraction -> contact time, and
  steps_per_contact = tc/dt; reference: overlap_tolerance). Measured: wall seconds per unit t-dagger (runner's
  wall time / T), profiles (`granseg.analysis.run.run_profiles`, averaged over t-dagger >= t_from) compared with
  the reference (`granseg.analysis.compare.compare_profiles`: per slice z = diff / combined standard error) for
  nu, u/U, sqrt(T)/U and phi; mean/max overlap and multi-contact fraction from the frames
  (`granseg.bench.metrics`); impact-level errors in e and beta0 from sticking-regime single impacts at the same
  knobs (`granseg.bench.calibrate.impact_sweep`).
* Pareto front: points no other point beats in both cost and deviation (rms z over all quantities).
* replicas > 1: the reference and the noise floor are ensembles of that many independent replicas
  (granseg.ensemble; the noise floor's from base seed + 1), so their errors are between-replica errors, which are
  calibrated (docs/analysis.md), and the noise floor is their comparison. Each sweep point stays one run (from
  `seed`) with its block errors; column `error` of every row says which error it carries. With replicas the
  reference no longer shares the points' initial state, so use it on the developed state (e.g. T = 250, from 100).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import GransegError

__all__ = ["Point", "DEFAULT_POINTS", "REFERENCE_KNOBS", "accuracy_sweep", "pareto_front", "plot_chart"]

REFERENCE_KNOBS = {"overlap_tolerance": 0.001}
COMPARE_QUANTITIES = ("nu", "u_over_U", "sqrtT_over_U", "phi")


@dataclass
class Point:
    """One sweep point: engine and its resolution knobs; label for the chart."""
    engine: str
    knobs: dict = field(default_factory=dict)

    @property
    def label(self):
        short = {"overlap_fraction": "ovl", "steps_per_contact": "spc", "overlap_tolerance": "tol"}
        return self.engine + " " + " ".join(f"{short.get(k, k)}={v:g}" for k, v in sorted(self.knobs.items()))

    @classmethod
    def parse(cls, text):
        """A point from 'ENGINE:KEY=VALUE,KEY=VALUE' (values are numbers)."""
        eng, _, kv = text.partition(":")
        return cls(eng, {k: float(v) for k, v in (x.split("=") for x in kv.split(",") if x)})


DEFAULT_POINTS = (
    Point("reference", {"overlap_tolerance": 0.1}),
    Point("reference", {"overlap_tolerance": 0.03}),
    Point("reference", {"overlap_tolerance": 0.01}),
    Point("reference", {"overlap_tolerance": 0.003}),
    Point("liggghts", {"overlap_fraction": 0.05, "steps_per_contact": 50}),
    Point("liggghts", {"overlap_fraction": 0.02, "steps_per_contact": 50}),
    Point("liggghts", {"overlap_fraction": 0.005, "steps_per_contact": 20}),
    Point("liggghts", {"overlap_fraction": 0.005, "steps_per_contact": 50}),
    Point("yade", {"overlap_fraction": 0.02, "steps_per_contact": 50}),
    Point("yade", {"overlap_fraction": 0.005, "steps_per_contact": 20}),
    Point("yade", {"overlap_fraction": 0.005, "steps_per_contact": 50}),
)

_IMPACT_FRACTIONS = (0.1, 0.25, 0.4)


def _profiles(path, t_from, n_slices, result=False):
    """Profiles table (or the AnalysisResult) of a run or ensemble directory."""
    from ..analysis.run import run_profiles
    res = run_profiles(path, t_from_dagger=t_from, n_slices=n_slices)
    return res if result else res.table


def _deviation(prof, ref):
    """(rms z over every compared value, per-quantity rms z dict) of prof against ref."""
    from ..analysis.compare import compare_profiles, summarize_comparison
    cmp = compare_profiles(prof, ref, quantities=COMPARE_QUANTITIES)
    cmp = cmp[((cmp.quantity == "phi") & cmp.species.isin(["A", "B"]))
              | ((cmp.quantity == "nu") & cmp.species.isin(["A", "B"]))
              | (cmp.quantity.isin(["u_over_U", "sqrtT_over_U"]) & (cmp.species == "mixture"))]
    z = cmp.z.values[np.isfinite(cmp.z.values)]
    summ = summarize_comparison(cmp)
    per = {f"rmsz_{r.quantity}" + ("" if r.species == "mixture" else f"_{r.species}"): float(r.rms_z)
           for r in summ.itertuples()}
    return (float(np.sqrt(np.mean(z ** 2))) if z.size else float("nan")), per


def _impact_errors(case, point, workdir):
    """Largest |e/e0 - 1| and |beta - beta0| over every pair's sticking-regime impacts at the point's knobs."""
    from .calibrate import impact_sweep
    ck = {k: v for k, v in point.knobs.items() if k in ("overlap_fraction", "steps_per_contact", "contact_time",
                                                         "overlap_tolerance")}
    rows = impact_sweep(case, point.engine, _IMPACT_FRACTIONS, workdir, knobs=ck)
    return (max(abs(r["e_rel_err"]) for r in rows), max(abs(r["beta"] - r["beta0_target"]) for r in rows))


def _one_run(case, point, t_dagger, out, seed, progress):
    """One window run of the point, reused when finished with the same inputs; the runner makes its initial state
    from `seed`, so every run of one seed starts from the same state. Returns (RunDir, wall s)."""
    from ..rundir import RunDir
    from ..runner import run
    from .metrics import output_knobs
    knobs = dict(point.knobs)
    # frames every 0.05 t+, but at most 500 per run (a t+ = 250 run would otherwise write 5000 frames)
    knobs.update(output_knobs(point.engine, case, t_dagger, min(500, int(round(t_dagger / 0.05)))))
    t0 = time.perf_counter()
    rd = run(case, point.engine, "window", t_dagger, out, knobs=knobs, seed=seed, reuse=True, progress=progress)
    wall = rd.record.get("stats", {}).get("wall_time_s") or (time.perf_counter() - t0)
    return RunDir.open(out), float(wall)


def _reference_runs(case, point, t_dagger, out, seed, replicas, execution, progress):
    """The reference (or noise floor): one run, or an ensemble of `replicas` (resumed/reused when it matches).
    Returns (RunDir or Ensemble, RunDir of its first replica for the contact statistics, wall s per run)."""
    if int(replicas) <= 1:
        rd, wall = _one_run(case, point, t_dagger, out, seed, progress)
        return rd, rd, wall
    from ..ensemble import run_ensemble
    from .metrics import output_knobs
    knobs = dict(point.knobs)
    knobs.update(output_knobs(point.engine, case, t_dagger, min(500, int(round(t_dagger / 0.05)))))
    ens = run_ensemble(case, point.engine, int(replicas), "window", t_dagger, out, knobs=knobs, seed=seed,
                       execution=execution, progress=progress)
    if not ens.is_complete:
        raise GransegError(f"bench accuracy: the reference ensemble {ens.path} is {ens.describe_status()}; fix: see "
                           "the replicas' logs and run the benchmark again to resume it")
    return ens, ens.replicas()[0], ens.stats["wall_time_s"] / ens.n_replicas


def accuracy_sweep(case, out_dir, points=DEFAULT_POINTS, t_dagger=3.0, t_from=1.0, n_slices=12, seed=12345,
                   impacts=True, progress=None, engine_progress=False, replicas=1, execution=None):
    """Run the sweep (see module docstring); finished runs in out_dir are reused when their inputs match.

    Returns a DataFrame, one row per point plus the noise-floor row: label, engine, knobs, wall_s,
    wall_s_per_tdagger, rmsz (deviation from the reference in units of the statistical error), per-quantity
    rmsz_*, mean_overlap, max_overlap, multi_contact_fraction, impact_e_err, impact_beta_err, pareto (bool),
    status, message. The reference row itself is included with its cost (rmsz 0 by definition).
    """
    from .metrics import run_contact_stats
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not 0 <= t_from < t_dagger:
        raise GransegError(f"bench accuracy: --from ({t_from}) must be >= 0 and below --duration ({t_dagger})")
    say = progress or (lambda m: None)
    ref_point = Point("reference", dict(REFERENCE_KNOBS))
    say(f"reference run: {ref_point.label}, t+ = {t_dagger}")
    sfx = "" if int(replicas) <= 1 else f"-x{int(replicas)}"
    ref_rd, ref_first, ref_wall = _reference_runs(case, ref_point, t_dagger, out_dir / f"reference{sfx}", seed,
                                                  replicas, execution, engine_progress)
    ref = _profiles(ref_rd.path, t_from, n_slices)
    rows = []

    def add(label, point, rd, wall, kind, first=None):
        res = _profiles(rd.path, t_from, n_slices, result=True)
        rmsz, per = _deviation(res.table, ref) if kind != "reference" else (0.0, {})
        row = dict(label=label, kind=kind, engine=point.engine, knobs=dict(point.knobs), wall_s=wall,
                   wall_s_per_tdagger=wall / t_dagger, rmsz=rmsz, **per, status=rd.status, message="",
                   error=res.meta.get("error", "block"), n_replicas=int(res.meta.get("n_replicas", 1)))
        row.update({k: v for k, v in run_contact_stats(first or rd, max_frames=10).items() if k != "frames_used"})
        rows.append(row)
        return row

    reps = "" if int(replicas) <= 1 else f" x{int(replicas)} replicas"
    add(ref_point.label + reps + " (reference)", ref_point, ref_rd, ref_wall, "reference", ref_first)
    say("noise floor: reference settings, another seed" + ("" if not reps else f" ({reps.strip()})"))
    rd2, first2, w2 = _reference_runs(case, ref_point, t_dagger, out_dir / f"noise_floor{sfx}", seed + 1, replicas,
                                      execution, engine_progress)
    add(ref_point.label + reps + " seed+1 (noise floor)", ref_point, rd2, w2, "noise", first2)
    for k, p in enumerate(points):
        say(f"point {k + 1}/{len(points)}: {p.label}")
        try:
            rd, wall = _one_run(case, p, t_dagger, out_dir / f"p{k:02d}_{p.engine}", seed, engine_progress)
            row = add(p.label, p, rd, wall, "point")
        except GransegError as exc:
            rows.append(dict(label=p.label, kind="point", engine=p.engine, knobs=dict(p.knobs), status="failed",
                             message=str(exc), wall_s=float("nan"), wall_s_per_tdagger=float("nan"),
                             rmsz=float("nan")))
            continue
        if impacts:
            try:
                row["impact_e_err"], row["impact_beta_err"] = _impact_errors(case, p, out_dir / "impacts" / f"p{k:02d}")
            except Exception as exc:     # an auxiliary measurement: record why, keep the sweep's runs
                row["message"] = f"impacts failed: {type(exc).__name__}: {exc}"
    df = pd.DataFrame(rows)
    df["pareto"] = pareto_front(df)
    return df


def pareto_front(df):
    """Boolean Series: sweep points (kind == "point") not dominated in (wall_s_per_tdagger, rmsz) by another."""
    pts = df[(df.kind == "point") & np.isfinite(df.wall_s_per_tdagger) & np.isfinite(df.rmsz)]
    flags = pd.Series(False, index=df.index)
    for i, r in pts.iterrows():
        dominated = ((pts.wall_s_per_tdagger <= r.wall_s_per_tdagger) & (pts.rmsz <= r.rmsz)
                     & ((pts.wall_s_per_tdagger < r.wall_s_per_tdagger) | (pts.rmsz < r.rmsz))).any()
        flags[i] = not dominated
    return flags


def plot_chart(df, path, title=""):
    """Accuracy (rms z against the reference) against cost (wall s per t-dagger), one curve per engine, Pareto
    front marked, noise floor as a band. Writes a PNG; returns the path."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7.5, 5))
    style = {"liggghts": ("o", "tab:blue"), "yade": ("s", "tab:orange"), "reference": ("x", "tab:green")}
    pts = df[(df.kind == "point") & np.isfinite(df.rmsz)]
    for eng, d in pts.groupby("engine"):
        d = d.sort_values("wall_s_per_tdagger")
        m, c = style.get(eng, ("+", "k"))
        ax.plot(d.wall_s_per_tdagger, d.rmsz, m + "-", color=c, label=eng, ms=7, mfc="none", lw=0.8)
        for r in d.itertuples():
            ax.annotate(r.label.split(" ", 1)[1], (r.wall_s_per_tdagger, r.rmsz), fontsize=6,
                        xytext=(4, 3), textcoords="offset points")
    front = df[df.pareto].sort_values("wall_s_per_tdagger")
    ax.plot(front.wall_s_per_tdagger, front.rmsz, "k--", lw=1, marker="o", ms=13, mfc="none", label="Pareto front")
    noise = df[df.kind == "noise"]
    if len(noise):
        nz = float(noise.rmsz.iloc[0])
        reps = int(noise.n_replicas.iloc[0]) if "n_replicas" in noise else 1
        what = "other seed" if reps <= 1 else f"two ensembles of {reps} replicas, replica errors"
        ax.axhspan(0, nz, color="0.85", label=f"noise floor ({what}): rms z = {nz:.2f}")
    ref = df[df.kind == "reference"]
    if len(ref):
        ax.axvline(float(ref.wall_s_per_tdagger.iloc[0]), color="tab:green", ls=":", lw=1,
                   label="converged reference cost")
    ax.set_xscale("log")
    ax.set_xlabel("cost: wall seconds per unit t-dagger (2-core VM, shared)")
    ax.set_ylabel("deviation from converged reference: rms z (nu, u, sqrt T, phi)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def repeat_point(case, point, out_dir, t_dagger, t_from, n_slices=12, seed=12346, progress=None):
    """Second-seed check of one sweep point: the point and the converged reference (REFERENCE_KNOBS) both run
    from the initial state of `seed` (the sweep's noise-floor run is reused when it matches), deviation as in the
    sweep. Returns dict(label, seed, wall_s, rmsz, rmsz_<quantity>...)."""
    out_dir = Path(out_dir)
    ref_point = Point("reference", dict(REFERENCE_KNOBS))
    ref_rd, _ = _one_run(case, ref_point, t_dagger, out_dir / "noise_floor", seed, progress)
    rd, wall = _one_run(case, point, t_dagger, out_dir / f"repeat_{point.engine}_s{seed}", seed, progress)
    rmsz, per = _deviation(_profiles(rd.path, t_from, n_slices), _profiles(ref_rd.path, t_from, n_slices))
    return dict(label=point.label, seed=seed, wall_s=wall, wall_s_per_tdagger=wall / t_dagger, rmsz=rmsz, **per)
