"""Headline numbers of one profiles result: the few numbers a sweep tabulates and maps per point.

y = 0 is the stationary ("cold") wall's rod-axis plane, y = Y the chain's. Mixture quantities unless a species is
named. Every headline Q comes with Q_se:

- phi_A_cold, phi_B_cold: phi (eq 28) of the first slice lying wholly inside the theory's domain, the loci of
  sphere centres (d + r_AB)/2 from the rod-axis planes (nearer the wall the larger spheres' volume cannot reach,
  so phi there measures the excluded volume, not segregation);
- phi_A_mid, phi_B_mid: phi of the slice holding y = Y/2;
- phi_A_chain, phi_B_chain: phi of the last slice lying wholly inside the theory's domain;
- seg_B = phi_B_cold - phi_B_chain: the segregation measure of the maps (> 0: B gathers at the cold wall);
- slip_cold = u/U of the first sampled slice; slip_chain = 1 - u/U of the last sampled slice (both / U);
- T_ratio = T_dagger(last sampled slice) / T_dagger(first sampled slice): granular temperature across the gap;
- nu_mean = nubar_A + nubar_B: mean volume fraction of the averaged region.

`headline(result)` gives the block (time) errors of one run propagated to each headline (slices treated as
independent; nu_mean's error from the mixture's slice nu). With replicas, a sweep computes the headline of every
replica from its own profiles and takes the between-replica error of the mean (`combine_headlines`).
`theory_headline` evaluates the same numbers on kinetic-theory profiles (granseg.theory) at the same positions.
"""
from __future__ import annotations

import math

import numpy as np

#: (name, description with units) of the headline numbers, in table order
HEADLINES = (
    ("phi_A_cold", "phi of A at the cold wall"),
    ("phi_B_cold", "phi of B at the cold wall"),
    ("phi_A_mid", "phi of A at mid-gap"),
    ("phi_B_mid", "phi of B at mid-gap"),
    ("phi_A_chain", "phi of A at the chain"),
    ("phi_B_chain", "phi of B at the chain"),
    ("seg_B", "segregation phi_B(cold) - phi_B(chain)"),
    ("slip_cold", "slip at the cold wall u/U"),
    ("slip_chain", "slip at the chain 1 - u/U"),
    ("T_ratio", "temperature ratio T(chain) / T(cold)"),
    ("nu_mean", "mean volume fraction nubar_A + nubar_B"),
)
NAMES = tuple(n for n, _ in HEADLINES)
LABELS = dict(HEADLINES)


def _rows(table, species):
    d = table[table.species == species].sort_values("slice")
    return d.reset_index(drop=True)


def _first_last(values):
    """Indices of the first and last finite entries of `values` (None, None when there are none)."""
    ok = np.flatnonzero(np.isfinite(np.asarray(values, dtype=float)))
    return (int(ok[0]), int(ok[-1])) if ok.size else (None, None)


def _mid_index(d):
    """Index of the slice holding y = Y/2 (y_over_Y of its edges brackets 0.5)."""
    Y = float(d.y.iloc[0] / d.y_over_Y.iloc[0])
    lo, hi = d.y_lo.values / Y, d.y_hi.values / Y
    hit = np.flatnonzero((lo <= 0.5) & (0.5 < hi))
    return int(hit[0]) if hit.size else int(np.argmin(np.abs(d.y_over_Y.values - 0.5)))


def _at(d, col, i):
    if i is None:
        return math.nan, math.nan
    return float(d[col].iloc[i]), float(d[col + "_se"].iloc[i])


def _phi_ends(table):
    """Indices of the first and last slices lying wholly inside the theory's domain (the loci of sphere centres,
    (d + r_AB)/2 from each rod-axis plane: the table's y - y_th) with both phi finite. Nearer a wall the larger
    spheres' volume cannot reach, so phi there is set by the excluded volume rather than by segregation. Slicing
    too coarse for such a slice: the first and last slices whose centres lie inside."""
    a, b = _rows(table, "A"), _rows(table, "B")
    Y = float(a.y.iloc[0] / a.y_over_Y.iloc[0])
    off = float((a.y - a.y_th).iloc[0]) if "y_th" in a else 0.0
    ok = np.isfinite(a.phi.values) & np.isfinite(b.phi.values)
    inside = ok & (a.y_lo.values >= off - 1e-12 * Y) & (a.y_hi.values <= Y - off + 1e-12 * Y)
    if not inside.any():
        inside = ok & (a.y.values >= off) & (a.y.values <= Y - off)
    return _first_last(np.where(inside, 1.0, np.nan))


def positions(table):
    """y / Y where each headline is taken, from a profiles table: dict with phi_A_cold/phi_B_cold/..., and
    u_cold, u_chain, T_cold, T_chain (the sampled slices of the mixture's u and T)."""
    out = {}
    i0, i1 = _phi_ends(table)
    for sp in ("A", "B"):
        d = _rows(table, sp)
        yy = d.y_over_Y.values
        out[f"phi_{sp}_cold"] = float(yy[i0]) if i0 is not None else math.nan
        out[f"phi_{sp}_chain"] = float(yy[i1]) if i1 is not None else math.nan
        out[f"phi_{sp}_mid"] = float(yy[_mid_index(d)])
    m = _rows(table, "mixture")
    yy = m.y_over_Y.values
    for q, key in (("u_over_U", "u"), ("T_dagger", "T")):
        i0, i1 = _first_last(m[q].values)
        out[f"{key}_cold"] = float(yy[i0]) if i0 is not None else math.nan
        out[f"{key}_chain"] = float(yy[i1]) if i1 is not None else math.nan
    return out


def headline_of_table(table, nubar=None):
    """Headline numbers (dict name -> value, name_se -> block error) of a profiles table (TransverseProfiles
    .profiles). nubar: (nubar_A, nubar_B) of the averaged region; None: the mean of the mixture's slice nu."""
    h = {}
    i0, i1 = _phi_ends(table)
    for sp in ("A", "B"):
        d = _rows(table, sp)
        h[f"phi_{sp}_cold"], h[f"phi_{sp}_cold_se"] = _at(d, "phi", i0)
        h[f"phi_{sp}_mid"], h[f"phi_{sp}_mid_se"] = _at(d, "phi", _mid_index(d))
        h[f"phi_{sp}_chain"], h[f"phi_{sp}_chain_se"] = _at(d, "phi", i1)
    h["seg_B"] = h["phi_B_cold"] - h["phi_B_chain"]
    h["seg_B_se"] = math.hypot(h["phi_B_chain_se"], h["phi_B_cold_se"])
    m = _rows(table, "mixture")
    i0, i1 = _first_last(m.u_over_U.values)
    h["slip_cold"], h["slip_cold_se"] = _at(m, "u_over_U", i0)
    u1, u1_se = _at(m, "u_over_U", i1)
    h["slip_chain"], h["slip_chain_se"] = 1.0 - u1, u1_se
    j0, j1 = _first_last(m.T_dagger.values)
    t0, t0_se = _at(m, "T_dagger", j0)
    t1, t1_se = _at(m, "T_dagger", j1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = t1 / t0 if t0 else math.nan
        h["T_ratio"] = float(r)
        h["T_ratio_se"] = float(abs(r) * math.hypot(t1_se / t1, t0_se / t0)) if t0 and t1 else math.nan
    nu = m.nu.values.astype(float)
    nu_se = m.nu_se.values.astype(float)
    ok = np.isfinite(nu)
    h["nu_mean"] = float(sum(nubar)) if nubar is not None else float(np.mean(nu[ok])) if ok.any() else math.nan
    # the slices tile the averaged region with equal widths, so nubar is their mean nu
    h["nu_mean_se"] = float(np.sqrt(np.nansum(nu_se[ok] ** 2)) / ok.sum()) if ok.any() else math.nan
    return {k: h[k] for n in NAMES for k in (n, n + "_se")}


def headline(result):
    """Headline numbers of one AnalysisResult of profiles (granseg.analysis.run.run_profiles): dict name -> value
    and name_se -> its error (block errors of one run propagated; see the module doc for the definitions)."""
    return headline_of_table(result.table, result.nubar)


def combine_headlines(headlines):
    """Mean and between-replica standard error (std(ddof=1)/sqrt(n)) of per-replica headline dicts; one replica:
    its own (block) errors. Returns (dict, error kind "replica" or "block")."""
    headlines = list(headlines)
    if not headlines:
        return {k: math.nan for n in NAMES for k in (n, n + "_se")}, "none"
    if len(headlines) == 1:
        return dict(headlines[0]), "block"
    out = {}
    for n in NAMES:
        v = np.array([h[n] for h in headlines], dtype=float)
        ok = v[np.isfinite(v)]
        out[n] = float(ok.mean()) if ok.size else math.nan
        out[n + "_se"] = float(ok.std(ddof=1) / math.sqrt(ok.size)) if ok.size >= 2 else math.nan
    return out, "replica"


def theory_headline(theory_profiles, case, at=None):
    """The headline numbers of kinetic-theory profiles (TheoryResult.profiles: y_over_Y in simulation
    coordinates, u_over_U, T_dagger, nu, phi_A, phi_B): dict with the names of `headline` (no errors).

    at: y / Y of each headline (as `positions` gives them for the simulation's slices), so theory and simulation
    are compared at the same place; positions outside the theory's domain (the loci of sphere centres,
    (d + r_AB)/2 from each rod-axis plane of `case`) are clamped to its edges. Default: the domain's edges and
    y = Y/2."""
    yt = np.asarray(theory_profiles.y_over_Y, dtype=float)
    order = np.argsort(yt)
    yt = yt[order]
    edge = 0.5 * (case.cell.d + case.r_AB) / case.cell.Y
    default = {"cold": max(edge, yt[0]), "chain": min(1.0 - edge, yt[-1])}
    at = dict(at or {})

    def pos(name, where):
        y = at.get(name)
        if y is None or not np.isfinite(y):
            y = 0.5 if where == "mid" else default[where]
        return float(np.clip(y, yt[0], yt[-1]))

    def val(col, y):
        return float(np.interp(y, yt, np.asarray(theory_profiles[col], dtype=float)[order]))

    h = {}
    for sp in ("A", "B"):
        for where in ("cold", "mid", "chain"):
            h[f"phi_{sp}_{where}"] = val(f"phi_{sp}", pos(f"phi_{sp}_{where}", where))
    h["seg_B"] = h["phi_B_cold"] - h["phi_B_chain"]
    h["slip_cold"] = val("u_over_U", pos("u_cold", "cold"))
    h["slip_chain"] = 1.0 - val("u_over_U", pos("u_chain", "chain"))
    t0, t1 = val("T_dagger", pos("T_cold", "cold")), val("T_dagger", pos("T_chain", "chain"))
    h["T_ratio"] = t1 / t0 if t0 else math.nan
    nu = np.asarray(theory_profiles.nu, dtype=float)[order]
    h["nu_mean"] = float(np.trapezoid(nu, yt) / (yt[-1] - yt[0])) if yt[-1] > yt[0] else float(nu.mean())
    return {n: h[n] for n in NAMES}
