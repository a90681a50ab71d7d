"""`granseg profiles RUN_DIR [--from TDAGGER] [--slices N | --slice-width MM]`: center-averaged profiles."""
from __future__ import annotations

from ._common import analysis_out


def add_window_arguments(p):
    p.add_argument("run_dir", help="run directory written by `granseg run` (an ensemble directory of "
                                   "`--replicas N`: the replicas combined, with between-replica errors)")
    p.add_argument("--from", dest="t_from", type=float, default=None, metavar="TDAGGER",
                   help="start of the averaging window in t-dagger = t U / Y (default: second half of the run)")
    p.add_argument("--to", dest="t_to", type=float, default=None, metavar="TDAGGER",
                   help="end of the averaging window in t-dagger (default: the last frame)")
    p.add_argument("--blocks", type=int, default=10, help="time blocks for the error bars (default 10)")
    p.add_argument("--out-dir", default=None, help="where to write the outputs (default: the run directory)")


def print_notes(result):
    for n in result.notes:
        print(f"note: {n}")


def print_errors(result, quantities=("nu", "phi", "u_over_U", "sqrtT_over_U"), indent=""):
    """Say which error the outputs show and, for an ensemble, how the block (time) errors compare with the
    between-replica errors (block/replica < 1: one run's block errors understate its uncertainty)."""
    from ..analysis.ensemble import error_label
    m = result.meta
    print(f"{indent}{error_label(m)}" + (" (the _se columns; the block errors of the mean are in _se_block)"
                                         if m.get("error") == "replica" else ""))
    cal = [r for r in m.get("error_calibration") or [] if r["quantity"] in quantities]
    if cal:
        print(f"{indent}calibration, block / replica error (rms over slices): " + ", ".join(
            f"{r['quantity']}[{r['species']}] {r['block_over_replica']:.2f}" for r in cal))


def register(sub):
    p = sub.add_parser("profiles", help="center-averaged transverse profiles (section 3) -> profiles.csv, .png")
    add_window_arguments(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--slices", type=int, default=20, help="number of slices across the gap (default 20)")
    g.add_argument("--slice-width", type=float, default=None, metavar="MM", help="slice width [mm] instead")
    p.set_defaults(func=_profiles)


def _profiles(args):
    from ..analysis.run import run_profiles, write_result
    from ..figures import plot_profiles
    width = None if args.slice_width is None else args.slice_width * 1e-3
    res = run_profiles(args.run_dir, t_from_dagger=args.t_from, n_slices=args.slices, slice_width=width,
                       n_blocks=args.blocks, t_to_dagger=args.t_to)
    out = analysis_out(args)
    csv, js = write_result(res, out, "profiles")
    png = plot_profiles(res.table, res.meta, out / "profiles.png")
    m = res.meta
    nubar_A, nubar_B = res.nubar
    reps = f" ({m['n_replicas']} replicas)" if m.get("error") == "replica" else ""
    print(f"{res.run}{reps}: {m['n_frames_used']} of {m['n_frames_run']} frames{' in all' if reps else ''}, t-dagger {res.t_from_dagger:.4g}"
          f"-{res.t_to_dagger:.4g}, {m['n_slices']} slices; nubar_A = {nubar_A:.4f}, "
          f"nubar_B = {nubar_B:.4f}")
    st = res.steadiness
    if len(st):
        bad = st[~st.steady]
        print(f"steadiness (first vs second half, {'replica' if m.get('error') == 'replica' else 'block'} errors): "
              + ("steady" if bad.empty else "DRIFTING in " + ", ".join(
            f"{r.quantity}[{r.species}] rms z = {r.rms_z:.2f}" for r in bad.itertuples())))
    print_errors(res)
    print_notes(res)
    print(f"wrote {csv}, {js}, {png}")
    return 0
