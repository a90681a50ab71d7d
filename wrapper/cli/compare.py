"""`granseg compare RUN_DIR [RUN_DIR ...] [--theory] --out FIG.png`: Fig 6-style overlay of runs (and theory) with
a CSV of RMS differences over the gap per quantity and run."""
from __future__ import annotations

from ..errors import GransegError


def register(sub):
    p = sub.add_parser("compare", help="overlay runs' u/U, fluctuation velocity and phi profiles (Fig 6), with theory")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                   help="run directories written by `granseg run` (or ensemble directories: between-replica errors)")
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
    from ..analysis.run import open_run
    from ..outdir import out_file
    from ..workflow import run_workflow

    runs = {str(k): open_run(r)[0] for k, r in enumerate(args.run_dirs)}   # every run checked before any output
    theory = None
    if args.theory:
        from ..theory import TheoryOptions
        cases = {rd.case.name for rd in runs.values()}
        if len(cases) > 1:
            raise GransegError(f"--theory needs runs of one case, got {sorted(cases)} -- fix: compare runs of the "
                               "same case, or drop --theory")
        theory = TheoryOptions.from_strings(args.theory_option)
    out = out_file(args.out)
    tl = "kinetic theory" + (f" ({', '.join(args.theory_option)})" if args.theory_option else "")

    # theory at the runs' mean measured fractions, every run against it; without theory every run against the first
    wf = run_workflow(runs, t_from_dagger=args.t_from, t_to_dagger=args.t_to, n_slices=args.slices,
                      n_blocks=args.blocks, theory=theory, compare=None if args.theory else "first", figure=out,
                      theory_label=tl)
    from .profiles import print_errors
    for res in wf.profiles.values():
        print(f"{res.meta['run']}:")
        print_errors(res, indent="  ")
        for n in res.notes:
            print(f"note: {res.meta['run']}: {n}")
    if wf.theory is not None:
        nu = wf.theory.nu
        print(f"theory at the runs' mean volume fractions nu_A = {nu[0]:.4f}, nu_B = {nu[1]:.4f}")
    print(f"wrote {wf.figure}")
    table = wf.rms_table()
    if len(table):
        csv = out.with_name(out.stem + "_rms.csv")
        table.to_csv(csv, index=False, float_format="%.6g")
        with pd.option_context("display.width", 160, "display.max_columns", 20):
            print(table.drop(columns=["run"]).to_string(index=False))
        print(f"wrote {csv}")
    return 0
