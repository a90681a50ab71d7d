"""Figures of the settling analysis (granseg.analysis.settling): phi(y, t) as heat maps per species, and the
settling curve of the scalar segregation measure with its steady band and the settling time.

Inputs are SettlingResult.profiles / .curve / .meta. Axes follow the paper: y/Y across the gap (0 at the stationary
rod axes, 1 at the chain's), time in t-dagger = t U / Y.
"""

import numpy as np

from .figures import _finish, plt, species_marker


def _title(meta):
    reps = meta.get("n_replicas", 1)
    return (f"{meta.get('case', '?')}, {meta.get('engine', '?')} {meta.get('scene', '')}, "
            f"{reps} run{'s' if reps != 1 else ''}; blocks of t$^\\dagger$ {meta.get('block_dagger', 0):g}")


def _settle_marks(ax, meta, vertical=True):
    t, se = meta.get("t_settle_dagger"), meta.get("t_settle_dagger_se")
    ax.axvline(meta["late_from_dagger"], color="0.4", ls=":", lw=1.0, label="late part starts")
    if t is not None and np.isfinite(t):
        ax.axvline(t, color="k", lw=1.2, label=f"settled: t$^\\dagger$ = {t:.3g} $\\pm$ "
                                               f"{se:.2g} ({meta.get('error')})")
        if se is not None and np.isfinite(se) and se > 0:
            ax.axvspan(t - se, t + se, color="k", alpha=0.12)


def plot_settling_heatmap(profiles, meta, path):
    """phi(y, t) of each species (replica mean of the block profiles) as a heat map; phi = 1 is the mixed state
    (eq 28), so the colour scale is centred on it."""
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.6), sharey=True)
    for ax, sp in zip(axs, ("A", "B")):
        d = profiles[profiles.species == sp]
        grid = d.pivot(index="slice", columns="block", values="phi")
        t = d.groupby("block").t_dagger.first().values
        y = d.groupby("slice").y_over_Y.first().values
        blk = float(meta.get("block_dagger", 1.0))
        dy = np.diff(y).mean() if y.size > 1 else 1.0
        t_edges = np.r_[t - 0.5 * blk, t[-1] + 0.5 * blk]
        y_edges = np.r_[y - 0.5 * dy, y[-1] + 0.5 * dy]
        v = grid.values
        span = np.nanmax(np.abs(v - 1.0)) if np.isfinite(v).any() else 1.0
        mesh = ax.pcolormesh(t_edges, y_edges, v, cmap="RdBu_r", vmin=1 - span, vmax=1 + span, shading="flat")
        fig.colorbar(mesh, ax=ax, label=r"$\phi$ (eq 28) [-]")
        _settle_marks(ax, meta)
        ax.set_xlabel(r"t$^\dagger$ = t U / Y")
        ax.set_title(species_marker(meta, sp)[1], fontsize=9)
    axs[0].set_ylabel("y/Y (0: stationary rods, 1: chain)")
    axs[0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Settling, phi(y, t): {_title(meta)}", fontsize=9)
    fig.tight_layout()
    return _finish(fig, path)


def plot_settling_curve(curve, meta, path):
    """Top: the separation of the species across the gap dy/Y against t-dagger per run (thin) and their mean
    (thick, with its between-replica error), the steady band (late value +- 2 standard errors) and the settling
    time. Bottom: each checked quantity's deviation from its late profile over its tolerance (within: <= 1), per
    run and averaged over the runs (the criterion is applied per run)."""
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    mean = curve[curve.replica == "mean"]
    runs = [r for r in curve.replica.unique() if r != "mean"]
    for r in runs:
        d = curve[curve.replica == r]
        ax.plot(d.t_dagger, d.seg, lw=0.6, color="0.6")
    ax.errorbar(mean.t_dagger, mean.seg, yerr=np.nan_to_num(mean.get("seg_se", 0 * mean.seg)), color="tab:blue",
                lw=1.6, capsize=2, label="mean of runs" if len(runs) > 1 else "run")
    late, se = meta["seg_late"], meta.get("seg_late_se")
    se = se if se is not None and np.isfinite(se) else 0.0
    ax.axhspan(late - 2 * se, late + 2 * se, color="tab:green", alpha=0.25,
               label=f"steady band: late value {late:.3g} $\\pm$ 2 se")
    _settle_marks(ax, meta)
    ax.set_ylabel(r"separation $(\langle y\rangle_B - \langle y\rangle_A)/Y$ [-]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    tol = meta["criterion"]["tolerances"]
    # the criterion is applied per run: show the runs' own deviations, averaged over runs
    per = curve[curve.replica != "mean"].groupby("block")
    for i, (q, t) in enumerate(tol.items()):
        dev = per[f"dev_{q}"].mean()
        bx.plot(per.t_dagger.first(), dev / t, marker="o", ms=3, lw=1, label=f"{q} (tolerance {t:g})",
                color=f"C{i}")
    bx.axhline(1.0, color="k", lw=0.8)
    _settle_marks(bx, meta)
    bx.set_yscale("log")
    bx.set_ylabel(f"{meta['criterion']['norm']} deviation from late profile / tolerance\n(mean over runs)",
                  fontsize=8)
    bx.set_xlabel(r"t$^\dagger$ = t U / Y (block centres)")
    bx.grid(alpha=0.3, which="both")
    bx.legend(fontsize=7)
    ax.set_title(f"Settling curve: {_title(meta)}", fontsize=9)
    fig.tight_layout()
    return _finish(fig, path)
