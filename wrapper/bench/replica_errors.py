"""Calibration of the error bars: two independent ensembles of the same window, compared in units of their errors.

Protocol: two ensembles (granseg.ensemble.run_ensemble) of `n_replicas` replicas each of the case's periodic
window, from two different base seeds (so all 2 n initial states are independent), run for t-dagger T and averaged
from t_from. The ensembles' mean profiles differ only by statistics, so z = (mean_1 - mean_2) / sqrt(se_1^2 +
se_2^2) over the profile points should have rms 1 when the errors se are honest:
* with the between-replica errors (Q_se of granseg.analysis.ensemble.combine_replicas), and
* with the block errors of the means (Q_se_block), for comparison: an rms z well above 1 says the block errors
  understate the scatter, by about that factor.
The points compared are those of the speed-accuracy benchmark: phi and nu of species A and B, u/U and sqrt(T)/U
of the mixture, every slice where both are finite. The block/replica error ratio per quantity
(granseg.analysis.ensemble.error_calibration) of each ensemble is reported too.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["POINTS", "ensemble_z", "replica_error_calibration"]

#: (quantity, species) compared: the fractions per species, the mixture's velocity and temperature
POINTS = (("phi", "A"), ("phi", "B"), ("nu", "A"), ("nu", "B"), ("u_over_U", "mixture"),
          ("sqrtT_over_U", "mixture"))


def ensemble_z(table_1, table_2, error="replica"):
    """Per-point z of two combined profiles tables (same slices): DataFrame quantity, species, slice, y_over_Y,
    diff, se, z, with se = sqrt(se_1^2 + se_2^2) of the replica errors (error="replica", the Q_se columns) or of
    the block errors (error="block", Q_se_block). Only the POINTS quantities, finite points."""
    col = "_se" if error == "replica" else "_se_block"
    rows = []
    for q, sp in POINTS:
        a = table_1[table_1.species == sp].set_index("slice")
        b = table_2[table_2.species == sp].set_index("slice").loc[a.index]
        diff = a[q].to_numpy(float) - b[q].to_numpy(float)
        se = np.hypot(a[q + col].to_numpy(float), b[q + col].to_numpy(float))
        ok = np.isfinite(diff) & np.isfinite(se) & (se > 0)
        rows.append(pd.DataFrame({"quantity": q, "species": sp, "slice": a.index.to_numpy()[ok],
                                  "y_over_Y": a.y_over_Y.to_numpy()[ok], "diff": diff[ok], "se": se[ok],
                                  "z": diff[ok] / se[ok], "error": error}))
    return pd.concat(rows, ignore_index=True)


def _rms(z):
    z = np.asarray(z, float)
    return float(np.sqrt(np.mean(z ** 2))) if z.size else float("nan")


def replica_error_calibration(case, out_dir, n_replicas=8, t_dagger=250.0, t_from=100.0, n_slices=12,
                              engine="reference", seeds=(1001, 2002), n_periods=None, execution=None,
                              progress=True, say=None):
    """Run (or resume: finished replicas are reused) the two ensembles under out_dir/ensemble-1, -2 and compare
    them. Returns (summary dict, detail DataFrame of every z). summary: rmsz_replica, rmsz_block (over every
    point), per-quantity rms z for both errors (rmsz_replica_<q>_<sp>, rmsz_block_<q>_<sp>), block_over_replica
    per quantity and ensemble (the error_calibration records), n_points, wall times."""
    import time

    from ..analysis.ensemble import ensemble_profiles
    from ..ensemble import run_ensemble
    say = say or (lambda m: None)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tables, cal, walls = [], [], []
    for k, seed in enumerate(seeds):
        t0 = time.perf_counter()
        say(f"ensemble {k + 1}/{len(seeds)}: {n_replicas} replicas of {case.name} ({engine}), t-dagger "
            f"{t_dagger:g}, base seed {seed}")
        ens = run_ensemble(case, engine, n_replicas, "window", t_dagger, out_dir / f"ensemble-{k + 1}", seed=seed,
                           n_periods=n_periods, execution=execution, progress=progress)
        walls.append(time.perf_counter() - t0)
        if not ens.is_complete:
            raise RuntimeError(f"{ens.path}: {ens.describe_status()}; rerun the benchmark to resume it")
        res = ensemble_profiles(ens.path, t_from_dagger=t_from, n_slices=n_slices, steadiness=False)
        tables.append(res.table)
        for r in res.meta["error_calibration"]:
            cal.append({"ensemble": k + 1, **r})
    detail = pd.concat([ensemble_z(tables[0], tables[1], e) for e in ("replica", "block")], ignore_index=True)
    summary = {"case": case.name, "engine": engine, "n_replicas": n_replicas, "t_dagger": t_dagger,
               "t_from": t_from, "n_slices": n_slices, "seeds": list(seeds), "n_periods": n_periods,
               "ensemble_wall_s": walls}
    for e in ("replica", "block"):
        d = detail[detail.error == e]
        summary[f"rmsz_{e}"] = _rms(d.z)
        summary[f"n_points_{e}"] = int(len(d))
        for (q, sp), g in d.groupby(["quantity", "species"], sort=False):
            summary[f"rmsz_{e}_{q}_{sp}"] = _rms(g.z)
    summary["block_over_replica"] = cal
    sel = [r for r in cal if (r["quantity"], r["species"]) in POINTS]
    summary["block_over_replica_compared"] = {f"{q}_{sp}": float(np.mean([r["block_over_replica"] for r in sel
                                                                           if (r["quantity"], r["species"]) ==
                                                                           (q, sp)]))
                                              for q, sp in POINTS if any((r["quantity"], r["species"]) == (q, sp)
                                                                         for r in sel)}
    return summary, detail
