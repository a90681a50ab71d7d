"""Impact-level calibration chart: every material pair of a case, every engine, incidences head-on to grazing.

Each engine's own single-impact machinery is used, through the one engine protocol `engine.impacts(case, specs,
workdir, knobs)` (granseg.engines.base; no second copy of any deck or contact tuning):

* liggghts  real LIGGGHTS runs of hooke/stiffness contacts calibrated by `granseg.engines.hooke.hooke_parameters`;
* yade      one real YADE process; flat walls as the window's Box panels, rods as the window's faceted rods;
* reference `reference_dem.simulate` with one or two spheres: sphere-sphere in a periodic Box, sphere-wall and
            sphere-rod inside the real Test window (`Window`), so detection at the overlap tolerance, the stepping
            and the wall kernels are all exercised.

Incidence: psi_1 = |g_t| / |n.g| before impact (walton_model.md), the tangent of the angle from the normal.
The sweep is given as fractions of each pair's Walton crossover psi_c = (7/2) mu_f (1 + e) / (1 + beta0), so
every pair is sampled in its sticking regime, across the crossover and far into sliding (grazing).

All impacts start with the bodies meeting on the first-touch line of centres n (the tangential drift before
touching is compensated), and e, psi_2 are measured along that n and the incoming tangent. A soft contact turns
the line of centres while the spheres slide past each other, so oblique sphere-sphere / sphere-rod impacts depart
from Walton's instantaneous operator as psi_1^2 x (contact time): that departure is measured, not hidden.

Checks: e within 1 % (relative) for psi_1 <= GRAZE_MIN psi_c; beta = -psi_2/psi_1 within 0.03 of
beta0 for psi_1 <= STICK_MAX psi_c; in sliding (SLIDE_MIN..GRAZE_MIN psi_c) the tangential impulse psi_1 - psi_2
within 5 % of Walton's (7/2) mu_f (1 + e) (the friction actually applied -- psi_2 itself tends to psi_1 at grazing
and would hide a friction error). Reported, not pass/fail: the crossover departure max |psi_2 - psi_2,Walton| /
psi_c between STICK_MAX and SLIDE_MIN psi_c (a spring-dashpot contact slides gradually, partial slip within one
contact, where Walton's operator switches sharply) and the grazing errors beyond GRAZE_MIN psi_c.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, asdict
from pathlib import Path

import numpy as np

from ..walton import pair_table, psi1_crossover, walton_psi2
from ..engines import get_engine
from ..engines.base import ImpactSpec
from ..errors import GransegError

__all__ = ["DEFAULT_FRACTIONS", "ENGINES", "impact_sweep", "evaluate", "calibrate", "write_csv", "plot_case",
           "format_table", "PairVerdict"]

#: psi_1 / psi_c of the sweep: head-on (0) through sticking, the crossover, sliding, to grazing (12 psi_c is
#: 78-86 degrees from the normal for the pairs of Table 1)
DEFAULT_FRACTIONS = (0.0, 0.1, 0.25, 0.4, 0.6, 0.8, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0, 3.0, 5.0, 12.0)
STICK_MAX = 0.5         # sticking check at psi_1 <= STICK_MAX psi_c
SLIDE_MIN = 2.0         # sliding check at SLIDE_MIN psi_c <= psi_1 <= GRAZE_MIN psi_c
GRAZE_MIN = 5.0         # beyond: grazing, departures reported, not checked
E_TOL = 0.01            # relative
BETA_TOL = 0.03         # absolute
SLIDE_TOL = 0.05        # relative, on the tangential impulse
ENGINES = ("liggghts", "yade", "reference")


def _pairs(case, pairs=None):
    """(a, b) body keys of every pair the case needs (sphere-sphere and sphere-wall/rod), or the given subset."""
    allp = [(p.a, p.b) for p in pair_table(case)]
    if pairs is None:
        return allp
    bad = [p for p in pairs if tuple(p) not in allp]
    if bad:
        raise GransegError(f"calibrate: pair(s) {bad} are not pairs of case {case.name}; known: {allp}")
    return [tuple(p) for p in pairs]


def _row(case, engine, a, b, frac, psi1, e, psi2):
    ip = case.impact(a, b)
    psi_c = psi1_crossover(ip.e, ip.mu_f, ip.beta0)
    regime = ("sticking" if frac <= STICK_MAX else "crossover" if frac < SLIDE_MIN
              else "sliding" if frac <= GRAZE_MIN else "grazing")
    psi2_w = float(walton_psi2(psi1, ip.e, ip.mu_f, ip.beta0))
    beta = -psi2 / psi1 if psi1 > 0 else float("nan")
    return dict(case=case.name, engine=engine, a=a, b=b, fraction=float(frac), psi_c=psi_c, psi1=float(psi1),
                angle_deg=math.degrees(math.atan(psi1)), e=float(e), psi2=float(psi2), beta=float(beta),
                e_target=ip.e, mu_f=ip.mu_f, beta0_target=ip.beta0, psi2_walton=psi2_w,
                e_rel_err=float(e) / ip.e - 1.0, psi2_err=float(psi2) - psi2_w, regime=regime)


def impact_sweep(case, engine, fractions=DEFAULT_FRACTIONS, workdir="calibration_work", knobs=None, pairs=None):
    """Single impacts of `engine` for every pair of `case` (or `pairs`, list of (a, b)) at psi_1 = f psi_c for
    f in `fractions`; normal approach speed 2U (the stiffness criterion's reference speed).

    Returns a list of row dicts: case, engine, a, b, fraction, psi_c, psi1, angle_deg, e, psi2, beta, targets,
    psi2_walton, e_rel_err, psi2_err, regime ("sticking" / "crossover" / "sliding").
    """
    pairs = _pairs(case, pairs)
    fractions = [float(f) for f in fractions]
    if not fractions or min(fractions) < 0:
        raise GransegError("calibrate: incidence fractions (psi_1 / psi_c) must be a non-empty list of values >= 0")
    eng = get_engine(engine)
    specs, fracs = [], []
    for a, b in pairs:
        ip = case.impact(a, b)
        psi_c = psi1_crossover(ip.e, ip.mu_f, ip.beta0)
        for f in fractions:
            specs.append(ImpactSpec(a, b, f * psi_c))
            fracs.append(f)
    rows = []
    for f, o in zip(fracs, eng.impacts(case, specs, Path(workdir) / f"{case.name}-{engine}", knobs)):
        # an engine that measures the incidence it produced reports it (extra psi1); else the one asked for
        row = _row(case, engine, o.spec.a, o.spec.b, f, o.extra.get("psi1", o.spec.psi1), o.e, o.psi2)
        if "max_contacts" in o.extra:
            row["max_contacts"] = o.extra["max_contacts"]
        rows.append(row)
    return rows


# ---------------------------------------------------------------- verdicts
@dataclass
class PairVerdict:
    """Checks of one (case, engine, pair). Errors are NaN where no incidence fell in that regime."""
    case: str
    engine: str
    a: str
    b: str
    e_err_max: float          # max |e/e_target - 1| for psi1 <= GRAZE_MIN psi_c (head-on to sliding)
    beta_err_max: float       # max |beta - beta0| for 0 < psi1 <= STICK_MAX psi_c
    slide_err_max: float      # max |(psi1-psi2) / (7/2 mu_f (1+e)) - 1| for SLIDE_MIN <= psi1/psi_c <= GRAZE_MIN
    crossover_dev: float      # max |psi2 - psi2_Walton| / psi_c for STICK_MAX < psi1/psi_c < SLIDE_MIN
    crossover_at: float       # psi1 / psi_c where that largest departure occurs
    grazing_e_err: float      # max |e/e_target - 1| for psi1 > GRAZE_MIN psi_c (reported only)
    grazing_slide_err: float  # max tangential-impulse error there (reported only)
    e_ok: bool
    beta_ok: bool
    slide_ok: bool

    @property
    def passed(self):
        return self.e_ok and self.beta_ok and self.slide_ok


def _nanmax(vals):
    vals = [v for v in vals if np.isfinite(v)]
    return max(vals) if vals else float("nan")


def _impulse_err(r):
    """Relative error of the tangential impulse psi1 - psi2 against Walton's sliding value (7/2) mu_f (1 + e)."""
    return abs((r["psi1"] - r["psi2"]) / (3.5 * r["mu_f"] * (1 + r["e_target"])) - 1)


def evaluate(rows):
    """One PairVerdict per (case, engine, a, b) of `rows` (as from impact_sweep), in first-seen order."""
    groups = {}
    for r in rows:
        groups.setdefault((r["case"], r["engine"], r["a"], r["b"]), []).append(r)
    out = []
    for (case, eng, a, b), lst in groups.items():
        e_err = _nanmax([abs(r["e_rel_err"]) for r in lst if r["regime"] != "grazing"])
        b_err = _nanmax([abs(r["beta"] - r["beta0_target"]) for r in lst
                         if r["regime"] == "sticking" and r["psi1"] > 0])
        s_err = _nanmax([_impulse_err(r) for r in lst if r["regime"] == "sliding" and r["mu_f"] > 0])
        cross = [(abs(r["psi2_err"]) / r["psi_c"], r["fraction"]) for r in lst if r["regime"] == "crossover"]
        c_dev, c_at = max(cross) if cross else (float("nan"), float("nan"))
        g_e = _nanmax([abs(r["e_rel_err"]) for r in lst if r["regime"] == "grazing"])
        g_s = _nanmax([_impulse_err(r) for r in lst if r["regime"] == "grazing" and r["mu_f"] > 0])
        out.append(PairVerdict(case, eng, a, b, e_err, b_err, s_err, c_dev, c_at, g_e, g_s,
                               e_ok=not e_err > E_TOL, beta_ok=not b_err > BETA_TOL, slide_ok=not s_err > SLIDE_TOL))
    return out


def format_table(verdicts):
    """Printable pass/fail table of PairVerdicts (one line each)."""
    head = (f"{'case':8s} {'engine':9s} {'pair':14s} {'|de/e|':>7s} {'|dbeta|':>7s} {'slide':>7s} "
            f"{'cross':>6s} {'@psi/pc':>7s} {'graze e':>8s} {'graze J':>8s}  verdict")
    lines = [head, "-" * len(head)]
    for v in verdicts:
        fails = [n for n, ok in (("e", v.e_ok), ("beta0", v.beta_ok), ("sliding", v.slide_ok)) if not ok]
        lines.append(f"{v.case:8s} {v.engine:9s} {v.a + '-' + v.b:14s} {100 * v.e_err_max:6.2f}% "
                     f"{v.beta_err_max:7.3f} {100 * v.slide_err_max:6.2f}% {v.crossover_dev:6.3f} "
                     f"{v.crossover_at:7.2f} {100 * v.grazing_e_err:7.1f}% {100 * v.grazing_slide_err:7.1f}%  "
                     f"{'PASS' if not fails else 'FAIL (' + ', '.join(fails) + ')'}")
    lines.append(f"checked: e within {100 * E_TOL:g} % for psi1 <= {GRAZE_MIN:g} psi_c; beta0 within {BETA_TOL} for "
                 f"psi1 <= {STICK_MAX} psi_c; sliding tangential impulse within {100 * SLIDE_TOL:g} % for "
                 f"{SLIDE_MIN:g}-{GRAZE_MIN:g} psi_c.")
    lines.append(f"reported: 'cross' = max |psi2 - Walton| / psi_c between {STICK_MAX} and {SLIDE_MIN} psi_c (at "
                 f"'@psi/pc'); 'graze' = errors in e and impulse beyond {GRAZE_MIN:g} psi_c.")
    return "\n".join(lines)


def write_csv(path, dict_rows):
    """Write a list of flat dicts as CSV (columns from the union of keys, first-seen order)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = []
    for r in dict_rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in dict_rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return path


# ---------------------------------------------------------------- figures
_STYLE = {"liggghts": ("o", "tab:blue"), "yade": ("s", "tab:orange"), "reference": ("x", "tab:green")}


def plot_case(rows, case_name, out_dir):
    """Two PNGs for one case: psi_2 against psi_1 per pair with Walton's lines, and e against incidence angle.
    Returns the two paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [r for r in rows if r["case"] == case_name]
    pairs = list(dict.fromkeys((r["a"], r["b"]) for r in rows))
    n = len(pairs)
    nc = min(4, n)
    nr = int(math.ceil(n / nc))
    paths = []
    for kind in ("psi", "e"):
        fig, axes = plt.subplots(nr, nc, figsize=(3.3 * nc, 2.8 * nr), squeeze=False)
        for ax, (a, b) in zip(axes.ravel(), pairs):
            pr = [r for r in rows if (r["a"], r["b"]) == (a, b)]
            r0 = pr[0]
            if kind == "psi":      # up to 3 psi_c, so the crossover is readable (grazing: e figure and table)
                pr = [r for r in pr if r["fraction"] <= 3.0]
            if kind == "psi":
                x = np.linspace(0, max(r["psi1"] for r in pr) * 1.02, 400)
                ax.plot(x, walton_psi2(x, r0["e_target"], r0["mu_f"], r0["beta0_target"]), "k-", lw=1,
                        label="Walton")
                ax.axvline(r0["psi_c"], color="0.7", ls=":", lw=1)
            else:
                ax.axhline(r0["e_target"], color="k", lw=1, label="target e")
                ax.axhspan(r0["e_target"] * (1 - E_TOL), r0["e_target"] * (1 + E_TOL), color="0.9")
            for eng in dict.fromkeys(r["engine"] for r in pr):
                er = [r for r in pr if r["engine"] == eng]
                m, c = _STYLE.get(eng, ("+", "k"))
                if kind == "psi":
                    ax.plot([r["psi1"] for r in er], [r["psi2"] for r in er], m, color=c, ms=4, mfc="none",
                            label=eng)
                else:
                    ax.plot([r["angle_deg"] for r in er], [r["e"] for r in er], m + "-", color=c, ms=4, lw=0.6,
                            mfc="none", label=eng)
            ax.set_title(f"{a}-{b} (e={r0['e_target']:g}, mu={r0['mu_f']:g}, b0={r0['beta0_target']:g})",
                         fontsize=8)
            ax.tick_params(labelsize=7)
            if kind == "psi":
                ax.set_xlabel(r"$\psi_1$", fontsize=8)
                ax.set_ylabel(r"$\psi_2$", fontsize=8)
            else:
                ax.set_xlabel("incidence angle from normal [deg]", fontsize=8)
                ax.set_ylabel("e", fontsize=8)
        for ax in axes.ravel()[n:]:
            ax.axis("off")
        h, lab = axes.ravel()[0].get_legend_handles_labels()
        fig.legend(h, lab, loc="lower center", ncol=len(lab), fontsize=8, frameon=False)
        title = ("tangential rebound psi_2 vs psi_1 up to 3 psi_c (dotted: crossover psi_c)" if kind == "psi"
                 else "normal restitution vs incidence (band: 1 %)")
        fig.suptitle(f"{case_name}: {title}", fontsize=10)
        fig.tight_layout(rect=(0, 0.05, 1, 0.96))
        p = Path(out_dir) / f"calibration_{case_name}_{kind}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def calibrate(cases, engines=ENGINES, out_dir="calibration", fractions=DEFAULT_FRACTIONS, knobs=None, pairs=None,
              plot=True, progress=None):
    """Run the whole calibration chart: impact_sweep for every case x engine, CSV of every impact
    (calibration_impacts.csv), per-pair verdicts (calibration_summary.csv), PNGs per case.

    cases: list of Case; engines: names; knobs: dict engine -> knobs dict (or None). progress(msg) is called
    before each sweep. Returns (rows, verdicts).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    for case in cases:
        for eng in engines:
            if progress:
                progress(f"{case.name}: {eng} impacts")
            rows += impact_sweep(case, eng, fractions, out_dir / "work", (knobs or {}).get(eng), pairs)
    verdicts = evaluate(rows)
    write_csv(out_dir / "calibration_impacts.csv", rows)
    write_csv(out_dir / "calibration_summary.csv", [dict(asdict(v), passed=v.passed) for v in verdicts])
    if plot:
        for case in cases:
            plot_case(rows, case.name, out_dir)
    return rows, verdicts
