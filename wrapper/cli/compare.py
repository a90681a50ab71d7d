"""`granseg compare RUN_DIR [RUN_DIR ...] [--theory] --out FIG.png`: Fig 6-style overlay of runs (and theory) with
a CSV of RMS differences over the gap per quantity and run."""
from __future__ import annotations

from pathlib import Path

from ..errors import GransegError


def register(sub):
    p = sub.add_parser("compare", help="overlay runs' u/U, fluctuation velocity and phi profiles (Fig 6), with theory")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="run directories written by `granseg run`")
    p.add_argument("--theory", action="store_true",
                   help="add the kinetic theory of the window at the runs' measured volume fractions")
    p.add_argument("--theory-option", action="append", metavar="KEY=VALUE",
                   help="kinetic-theory option (repeatable), e.g. wall_form=linear; see `granseg theory --help`")
    p.add_argument("--from", dest="t_from", type=float, default=None, metavar="TDAGGER",
                   help="start of the averaging window in t-dagger (default: second half of each run)")
    p.add_argument("--to", dest="t_to", type=float, default=None, metavar="TDAGGER",
                   help="end of the averaging window in t-dagger (default: each run's last frame)")
    p.add_argument("--slices", type=int, default=20, help="slices across the gap (default 20)")
    p.add_argument("--blocks", type=int, default=10, help="time blocks for the error bars (default 10)")
    p.add_argument("--out", required=True, metavar="FIG.png",
                   help="figure path; the RMS table goes to FIG_rms.csv next to it")
    p.set_defaults(func=_compare)


def _compare(args):
    import pandas as pd
    from ..analysis.compare import compare_profiles, rms_vs_theory, summarize_comparison
    from ..analysis.run import open_run, run_profiles
    from ..figures import plot_compare, run_label

    results = [run_profiles(r, t_from_dagger=args.t_from, n_slices=args.slices, n_blocks=args.blocks,
                            t_to_dagger=args.t_to)
               for r in args.run_dirs]
    for res in results:
        for n in res.notes:
            print(f"note: {res.meta['run']}: {n}")
    theory = None
    rows = []
    if args.theory:
        from ..theory import TheoryOptions, solve_window
        cases = {res.meta["case"] for res in results}
        if len(cases) > 1:
            raise GransegError(f"--theory needs runs of one case, got {sorted(cases)} -- fix: compare runs of the "
                               "same case, or drop --theory")
        run, _ = open_run(args.run_dirs[0])
        nu = (sum(r.meta["nubar_A"] for r in results) / len(results),
              sum(r.meta["nubar_B"] for r in results) / len(results))
        th = solve_window(run.case, nu=nu, options=TheoryOptions.from_strings(args.theory_option))
        theory = th.profiles
        print(f"theory at the runs' mean volume fractions nu_A = {nu[0]:.4f}, nu_B = {nu[1]:.4f}")
        for res in results:
            d = rms_vs_theory(res.table, theory)
            d.insert(0, "reference", "theory")
            d.insert(0, "run", res.meta["run"])
            d.insert(1, "label", run_label(res.meta, short=True))
            rows.append(d)
    elif len(results) > 1:
        ref = results[0]
        for res in results[1:]:
            d = summarize_comparison(compare_profiles(res.table, ref.table))
            d.insert(0, "reference", ref.meta["run"])
            d.insert(0, "run", res.meta["run"])
            d.insert(1, "label", run_label(res.meta, short=True))
            rows.append(d)
    from ..outdir import out_file
    out = out_file(args.out)
    tl = "kinetic theory" + (f" ({', '.join(args.theory_option)})" if args.theory_option else "")
    fig = plot_compare([(r.table, r.meta) for r in results], out, theory=theory, theory_label=tl)
    print(f"wrote {fig}")
    if rows:
        table = pd.concat(rows, ignore_index=True)
        csv = out.with_name(out.stem + "_rms.csv")
        table.to_csv(csv, index=False, float_format="%.6g")
        with pd.option_context("display.width", 160, "display.max_columns", 20):
            print(table.drop(columns=["run"]).to_string(index=False))
        print(f"wrote {csv}")
    return 0
