"""Matplotlib (Agg) figures in the paper's styles.

Conventions from the paper: profiles are drawn against y/Y (y = 0 at the stationary rod axes, y = Y at the chain
rod axes); velocities are scaled by U and energies by U^2 m_AB / 2 (dagger quantities). Fig 4/5: symbols for the
camera, lines for the simulation interior; open symbols / thin lines for x, closed symbols / thick lines for y;
squares small acrylic, circles large acrylic, diamonds ceramic (Fig 6). Every figure's title names the case,
engine, knobs and the averaging window, and says when a run was partial.

Inputs are the tidy tables and meta dicts of granseg.analysis.run (AnalysisResult.table / .meta).
"""

import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from .outdir import note_written  # noqa: E402

COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive")


def species_marker(meta, label):
    """Marker and legend label of species "A"/"B" in the paper's convention (Fig 6): diamond for ceramic, circle for
    the larger acrylic, square for the smaller acrylic; triangle for the mixture."""
    if label == "mixture":
        return "^", "mixture"
    sp = {s["name"]: s for s in meta.get("species", [])}
    s = sp.get(label)
    if s is None:
        return "o", label
    other = [o for n, o in sp.items() if n != label]
    if s["material"].lower().startswith("ceramic"):
        mk = "D"
    elif other and s["radius"] < other[0]["radius"]:
        mk = "s"
    else:
        mk = "o"
    return mk, f"{label}: {s['material']} r = {1e3 * s['radius']:.3g} mm"


def run_label(meta, short=False):
    """'case, engine (knobs)' plus the averaging window and which error the bars show; short drops the window
    and names only the replica count of an ensemble."""
    knobs = meta["knobs_set"] if "knobs_set" in meta else (meta.get("knobs") or {})
    # VTK output settings never change a result (ensembles turn VTK off by default): not worth a legend
    ks = ", ".join(f"{k}={v}" for k, v in sorted(knobs.items()) if not k.startswith("vtk"))
    if len(ks) > 90:
        ks = ks[:87] + "..."
    ks = ks or "defaults"
    lab = f"{meta.get('case', '?')}, {meta.get('engine', '?')} {meta.get('scene', '')} ({ks})"
    if meta.get("error") == "replica":
        lab += f" x{meta.get('n_replicas')} replicas"
    if short:
        return lab
    lab += f"; t$^\\dagger$ {meta.get('t_from_dagger', float('nan')):.4g}-{meta.get('t_to_dagger', float('nan')):.4g}"
    lab += f", {meta.get('n_frames_used', '?')} frames"
    lab += f"; {error_label(meta)}"
    if meta.get("partial"):
        lab += f" [PARTIAL run: {meta.get('status')}]"
    return lab


def error_label(meta):
    """Which error the bars show: "errors: between N replicas" or "errors: block (time) of one run"."""
    from .analysis.ensemble import error_label as label
    return label(meta)


def _eb(ax, d, col, **kw):
    se = d.get(col + "_se")
    ax.errorbar(d["y_over_Y"], d[col], yerr=None if se is None else np.nan_to_num(se), capsize=2, **kw)


def _finish(fig, path):
    for ax in fig.axes:          # long run labels: wrap titles rather than clip them
        t = ax.get_title()
        if len(t) > 100:
            ax.set_title(textwrap.fill(t, 100), fontsize=ax.title.get_fontsize())
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    note_written(path)
    return path


def plot_profiles(table, meta, path):
    """Six panels of center-averaged profiles vs y/Y: nu, phi (eq 28), u/U (eq 3 for the mixture), sqrt(T_dagger)
    (eq 4), mixture fluctuation velocity components, number fraction. Error bars: one standard error."""
    fig, axs = plt.subplots(2, 3, figsize=(13, 7.5), sharex=True)
    panels = [
        ("nu", r"volume fraction $\nu$ [-]", ("A", "B", "mixture")),
        ("phi", r"relative number fraction $\phi$ (eq 28) [-]", ("A", "B")),
        ("u_over_U", r"mean velocity $u/U$ [-]", ("A", "B", "mixture")),
        ("sqrtT_over_U", r"$\sqrt{T^\dagger}$ [-]", ("A", "B", "mixture")),
        (None, r"fluctuation velocity $\sqrt{\langle u_i'^2\rangle}/U$ [-]", ()),
        ("f", r"number fraction $f$ [-]", ("A", "B")),
    ]
    for ax, (col, ylab, species) in zip(axs.flat, panels):
        for k, sp in enumerate(species):
            d = table[table.species == sp]
            mk, lab = species_marker(meta, sp)
            _eb(ax, d, col, marker=mk, ms=4, lw=1, color=COLORS[k], label=lab, mfc="none" if sp == "B" else None)
        if col is None:
            d = table[table.species == "mixture"]
            for k, (c, lab) in enumerate((("ux_rms_over_U", "x"), ("uy_rms_over_U", "y"), ("uz_rms_over_U", "z"))):
                _eb(ax, d, c, marker="^", ms=4, lw=1, color=COLORS[3 + k], label=f"mixture, {lab}")
        if col == "phi":
            ax.axhline(1.0, color="0.6", lw=0.8, ls=":")
        ax.set_ylabel(ylab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axs[1]:
        ax.set_xlabel(r"$y/Y$ [-] (0: stationary rods, 1: moving chain)")
    fig.suptitle(f"Center-averaged profiles: {run_label(meta)}\n{meta.get('n_slices', '?')} slices, "
                 f"$\\bar\\nu_A$ = {meta.get('nubar_A', float('nan')):.3f}, "
                 f"$\\bar\\nu_B$ = {meta.get('nubar_B', float('nan')):.3f}", fontsize=10)
    fig.tight_layout()
    return _finish(fig, path)


def plot_camera_fluctuations(table, meta, path, interior=None, interior_meta=None):
    """Fig 4 style: camera fluctuation velocities per species vs y/Y, open symbols x, closed symbols y; optional
    interior center-averaged profiles (profiles table) as thin (x) and thick (y) lines."""
    fig, ax = plt.subplots(figsize=(7, 5))
    for k, sp in enumerate(("A", "B")):
        d = table[table.species == sp]
        mk, lab = species_marker(meta, sp)
        _eb(ax, d, "ux_rms_over_U", marker=mk, ls="none", mfc="none", color=COLORS[k], label=f"camera x, {lab}")
        _eb(ax, d, "uy_rms_over_U", marker=mk, ls="none", color=COLORS[k], label=f"camera y, {lab}")
        if interior is not None:
            di = interior[interior.species == sp]
            ax.plot(di.y_over_Y, di.ux_rms_over_U, lw=0.8, color=COLORS[k], label=f"interior x, {sp}")
            ax.plot(di.y_over_Y, di.uy_rms_over_U, lw=2.2, color=COLORS[k], label=f"interior y, {sp}")
    ax.set_xlabel(r"$y/Y$ [-] (0: stationary rods, 1: moving chain)")
    ax.set_ylabel(r"fluctuation velocity $\sqrt{\langle u'^2\rangle}/U$ [-]")
    ax.set_xlim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"Virtual camera (F = {meta.get('F', float('nan')):g} Hz, depth "
                 f"{1e3 * meta.get('depth', float('nan')):.3g} mm): {run_label(meta)}", fontsize=8)
    fig.tight_layout()
    return _finish(fig, path)


def plot_camera_phi(table, meta, path, interior=None):
    """Fig 5 style: camera relative number fraction per strip (area fractions in eq 28) vs y/Y; optional interior
    phi (eq 28 with slice volume fractions) as lines."""
    fig, ax = plt.subplots(figsize=(7, 5))
    for k, sp in enumerate(("A", "B")):
        d = table[table.species == sp]
        mk, lab = species_marker(meta, sp)
        _eb(ax, d, "phi", marker=mk, ls="none", color=COLORS[k], label=f"camera, {lab}")
        if interior is not None:
            di = interior[interior.species == sp]
            ax.plot(di.y_over_Y, di.phi, lw=1.5, color=COLORS[k], label=f"interior (eq 28), {sp}")
    ax.axhline(1.0, color="0.6", lw=0.8, ls=":")
    ax.set_xlabel(r"$y/Y$ [-] (0: stationary rods, 1: moving chain)")
    ax.set_ylabel(r"relative number fraction $\phi$ [-]")
    ax.set_xlim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"Virtual camera: {run_label(meta)}", fontsize=8)
    fig.tight_layout()
    return _finish(fig, path)


def plot_development(table, meta, path):
    """Fig 3 style: cross-sectional averaged solid volume fraction along the loop (abscissa from the upstream
    sprocket axis of the observed straight), sections shaded, observation window x1..x2 marked."""
    fig, ax = plt.subplots(figsize=(10, 4.5))
    s = table.s.values
    for col, lab, ls in (("nu", r"$\nu$ total", "-"), ("nu_A", r"$\nu_A$", "--"), ("nu_B", r"$\nu_B$", ":")):
        ax.errorbar(s, table[col], yerr=np.nan_to_num(table[col + "_se"]), ls=ls, lw=1.2, capsize=1.5, label=lab)
    for sec, c in (("right bend", "0.9"), ("left bend", "0.9")):
        d = table[table.section == sec]
        if len(d):
            ax.axvspan(d.s_lo.min(), d.s_hi.max(), color=c, zorder=0)
    x1, x2 = meta.get("x1"), meta.get("x2")
    if x1 is not None:
        ax.axvspan(x1, x2, color="gold", alpha=0.4, zorder=0, label="observation window $x_1..x_2$")
    nub = meta.get("nubar_cell")
    if nub:
        ax.axhline(sum(nub), color="k", lw=0.8, ls="-.", label=r"cell mean $\bar\nu_A+\bar\nu_B$ (Table 2)")
    ax.set_xlabel("abscissa along the channel mid-line s [m] (0: upstream sprocket axis of the observed straight; "
                  "grey: bends)", fontsize=8)
    ax.set_ylabel(r"cross-sectional averaged $\nu$ [-]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(f"Flow development: {run_label(meta)}", fontsize=9)
    fig.tight_layout()
    return _finish(fig, path)


def plot_compare(runs, path, theory=None, theory_label="kinetic theory", scene_title="Fully developed window"):
    """Fig 6 style, side by side: mixture u/U, mixture fluctuation velocity sqrt(T_dagger), and phi per species.

    runs: list of (profiles table, meta); theory: DataFrame with y_over_Y, u_over_U, sqrtT_over_U, phi_A, phi_B
    (granseg.theory.TheoryResult.profiles) or None. Runs are symbols with error bars, theory lines; scene_title
    opens the figure title."""
    fig, axs = plt.subplots(1, 3, figsize=(15, 6.5))
    for k, (table, meta) in enumerate(runs):
        c = COLORS[k % len(COLORS)]
        lab = run_label(meta, short=True)
        mix = table[table.species == "mixture"]
        _eb(axs[0], mix, "u_over_U", marker="^", ls="none", ms=4, color=c, label=lab)
        _eb(axs[1], mix, "sqrtT_over_U", marker="^", ls="none", ms=4, color=c, label=lab)
        for sp in ("A", "B"):
            d = table[table.species == sp]
            mk, slab = species_marker(meta, sp)
            _eb(axs[2], d, "phi", marker=mk, ls="none", ms=4, color=c, mfc="none" if sp == "B" else None,
                label=f"{lab}: {slab}")
    if theory is not None:
        axs[0].plot(theory.y_over_Y, theory.u_over_U, "k-", lw=1.5, label=theory_label)
        axs[1].plot(theory.y_over_Y, theory.sqrtT_over_U, "k-", lw=1.5, label=theory_label)
        axs[2].plot(theory.y_over_Y, theory.phi_A, "k-", lw=1.5, label=f"{theory_label}, A")
        axs[2].plot(theory.y_over_Y, theory.phi_B, "k--", lw=1.5, label=f"{theory_label}, B")
    axs[0].set_ylabel(r"mixture mean velocity $u/U$ (eq 3) [-]")
    axs[1].set_ylabel(r"mixture fluctuation velocity $\sqrt{T^\dagger}$ (eq 4) [-]")
    axs[2].set_ylabel(r"relative number fraction $\phi$ (eq 28) [-]")
    axs[2].axhline(1.0, color="0.6", lw=0.8, ls=":")
    windows = "; ".join(f"{m.get('engine', '?')}: t$^\\dagger$ {m.get('t_from_dagger', float('nan')):.4g}-"
                        f"{m.get('t_to_dagger', float('nan')):.4g}" + (" PARTIAL" if m.get("partial") else "")
                        for _, m in runs)
    errors = "; ".join(dict.fromkeys(error_label(m) for _, m in runs))
    fig.suptitle(textwrap.fill(f"{scene_title}, {runs[0][1].get('case', '?') if runs else ''}: "
                               f"simulations (symbols, 1 s.e.; {errors}) vs {theory_label if theory is not None else 'each other'}"
                               f". Averaging: {windows}", 160), fontsize=9)
    for ax in axs:
        ax.set_xlabel(r"$y/Y$ [-] (0: stationary rods, 1: moving chain)")
        ax.set_xlim(0, 1)
        ax.grid(alpha=0.3)
        # legends below the panels: run labels are long and the profiles fill the panels
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), frameon=False)
    fig.tight_layout()
    return _finish(fig, path)
