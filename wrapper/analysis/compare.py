"""Differences between profiles: run vs run (engines cross-check) and run vs kinetic theory (Fig 6 overlay)."""

import numpy as np
import pandas as pd

from .profiles import QUANTITIES, AnalysisError

# quantities of the Fig 6 overlay: (profiles species row, profiles column, theory column)
THEORY_QUANTITIES = (
    ("mixture", "u_over_U", "u_over_U"),
    ("mixture", "sqrtT_over_U", "sqrtT_over_U"),
    ("A", "phi", "phi_A"),
    ("B", "phi", "phi_B"),
)


def compare_profiles(profiles_a, profiles_b, quantities=None):
    """Per slice, species and quantity, the difference a - b in units of the combined standard error.

    profiles_a, profiles_b: tidy tables of TransverseProfiles.profiles on the same slicing.
    Returns a tidy DataFrame: slice, species, y_over_Y, quantity, a, b, diff, se (sqrt(se_a^2 + se_b^2)),
    z (diff / se; NaN where se is 0 or unknown). Raises AnalysisError if the slices differ.
    """
    key = ["slice", "species"]
    a = profiles_a.set_index(key)
    b = profiles_b.set_index(key)
    if len(a) != len(b) or not a.index.equals(b.index) or not np.allclose(a.y, b.loc[a.index].y, rtol=1e-9):
        raise AnalysisError("the two profiles use different slices -- fix: compute both with the same --slices "
                            "(and the same cell Y)")
    b = b.loc[a.index]
    rows = []
    for q in quantities or QUANTITIES:
        if q not in a or q not in b:
            continue
        se = np.sqrt(a[q + "_se"].values ** 2 + b[q + "_se"].values ** 2)
        diff = a[q].values - b[q].values
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(se > 0, diff / se, np.nan)
        rows.append(pd.DataFrame({"slice": a.index.get_level_values(0), "species": a.index.get_level_values(1),
                                  "y_over_Y": a.y_over_Y.values, "quantity": q, "a": a[q].values,
                                  "b": b[q].values, "diff": diff, "se": se, "z": z}))
    return pd.concat(rows, ignore_index=True)


def summarize_comparison(cmp):
    """Per species and quantity of a compare_profiles table: rms_diff, rms_z, max_abs_z, n_points (finite z),
    and agree = rms_z < 2 (two samples of one steady flow give rms_z near 1). Quantities with no finite z are
    left out."""
    out = []
    for (sp, q), d in cmp.groupby(["species", "quantity"], sort=False):
        z = d.z.values[np.isfinite(d.z.values)]
        diff = d["diff"].values[np.isfinite(d["diff"].values)]
        out.append({"species": sp, "quantity": q,
                    "rms_diff": float(np.sqrt(np.mean(diff ** 2))) if diff.size else np.nan,
                    "rms_z": float(np.sqrt(np.mean(z ** 2))) if z.size else np.nan,
                    "max_abs_z": float(np.max(np.abs(z))) if z.size else np.nan,
                    "n_points": int(z.size)})
    res = pd.DataFrame(out, columns=["species", "quantity", "rms_diff", "rms_z", "max_abs_z", "n_points"])
    res = res[res.n_points > 0].reset_index(drop=True)     # e.g. the mixture's f (= 1) and phi (undefined)
    res["agree"] = res.rms_z < 2.0
    return res


def rms_vs_theory(profiles, theory):
    """RMS over the gap of run - theory for the Fig 6 quantities.

    profiles: TransverseProfiles.profiles table; theory: DataFrame with y_over_Y (simulation y / Y) and the
    theory columns of THEORY_QUANTITIES (granseg.theory TheoryResult.profiles). The theory is interpolated
    linearly onto the slice centres; slices outside the theory's domain (the loci of sphere centres,
    (d + r_AB)/2 from each rod-axis plane) are left out. Returns a DataFrame: quantity, species, rms_diff,
    rms_z (in units of the run's standard errors), n_points.
    """
    yt = np.asarray(theory.y_over_Y, dtype=float)
    order = np.argsort(yt)
    rows = []
    for sp, col, tcol in THEORY_QUANTITIES:
        d = profiles[profiles.species == sp]
        y = d.y_over_Y.values
        inside = (y >= yt.min()) & (y <= yt.max())
        th = np.interp(y[inside], yt[order], np.asarray(theory[tcol], float)[order])
        diff = d[col].values[inside] - th
        se = d[col + "_se"].values[inside]
        ok = np.isfinite(diff)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = diff[ok] / se[ok]
        z = z[np.isfinite(z)]
        rows.append({"quantity": col if sp == "mixture" else f"{col}_{sp}", "species": sp,
                     "rms_diff": float(np.sqrt(np.mean(diff[ok] ** 2))) if ok.any() else np.nan,
                     "rms_z": float(np.sqrt(np.mean(z ** 2))) if z.size else np.nan,
                     "n_points": int(ok.sum())})
    return pd.DataFrame(rows)


def camera_vs_interior(camera, profiles, quantities=("phi", "ux_rms_over_U", "uy_rms_over_U")):
    """How well the virtual camera represents the interior (section 4: "profiles of phi produced by this method
    closely represent the state of segregation in the interior").

    camera: VirtualCamera.strips table; profiles: TransverseProfiles.profiles table. The interior profile is
    interpolated linearly onto the strip centres. Returns a DataFrame per species and quantity: rms_diff,
    rms_z (in units of the combined standard errors, the interior's interpolated), n_points.
    """
    rows = []
    for sp in ("A", "B"):
        c = camera[camera.species == sp]
        p = profiles[profiles.species == sp]
        for q in quantities:
            ok_p = np.isfinite(p[q].values)
            if ok_p.sum() < 2:
                continue
            yi, vi, si = p.y_over_Y.values[ok_p], p[q].values[ok_p], p[q + "_se"].values[ok_p]
            inter = np.interp(c.y_over_Y.values, yi, vi)
            inter_se = np.interp(c.y_over_Y.values, yi, np.nan_to_num(si))
            diff = c[q].values - inter
            se = np.sqrt(np.nan_to_num(c[q + "_se"].values) ** 2 + inter_se ** 2)
            ok = np.isfinite(diff)
            with np.errstate(invalid="ignore", divide="ignore"):
                z = diff[ok] / se[ok]
            z = z[np.isfinite(z)]
            rows.append({"species": sp, "quantity": q,
                         "rms_diff": float(np.sqrt(np.mean(diff[ok] ** 2))) if ok.any() else np.nan,
                         "rms_z": float(np.sqrt(np.mean(z ** 2))) if z.size else np.nan, "n_points": int(ok.sum())})
    return pd.DataFrame(rows, columns=["species", "quantity", "rms_diff", "rms_z", "n_points"])
