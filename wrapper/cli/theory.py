"""`granseg theory CASE [--option KEY=VALUE ...] [--nu NU_A NU_B | --nu-from RUN_DIR] --out FILE`: kinetic-theory profiles of the
fully developed window (paper section 2) as a tidy CSV, with the wall summary printed and saved beside it."""
from __future__ import annotations

from ..cases import load_case
from ..errors import GransegError
from ..theory import TheoryOptions
from ._common import add_case_argument

_SUMMARY_ROWS = [
    ("slip_0_over_U", "slip at the stationary wall  v_0/U", "-"),
    ("slip_Y_over_U", "slip at the moving wall  (U - u(Y'))/U", "-"),
    ("slip_ratio_0", "slip ratio  v_0/sqrt(Tt)", "-"),
    ("slip_ratio_Y", "slip ratio  v_Y/sqrt(Tt)", "-"),
    ("stress_ratio_0", "stress ratio S/P at y = 0", "-"),
    ("stress_ratio_Y", "stress ratio S/P at y = Y'", "-"),
    ("pressure_Pa", "pressure P", "Pa"),
    ("b_0", "b_0 of eq 19 (> 0: wall feeds the flow)", "-"),
    ("b_Y", "b_Y of eq 20", "-"),
    ("T_dagger_0", "T/(mbar U^2) at y = 0", "-"),
    ("T_dagger_Y", "T/(mbar U^2) at y = Y'", "-"),
    ("nu_bar", "mean volume fraction", "-"),
    ("fbar_A", "mean number fraction of A", "-"),
    ("n_nodes", "mesh nodes", ""),
    ("max_residual", "max collocation residual", "-"),
]


def register(sub):
    p = sub.add_parser("theory", help="solve the kinetic theory of the fully developed window (tidy CSV)",
                       description="Solve the z-averaged fully developed kinetic theory (paper eqs 7-27) for the "
                                   "case's window and write the profiles y/Y, u/U, sqrt(T)/U, nu, f_A, phi_A, "
                                   "phi_B to a CSV; the wall summary goes to <stem>.summary.json.")
    add_case_argument(p)
    p.add_argument("--option", "-o", action="append", default=[], metavar="KEY=VALUE",
                   help="model option, repeatable; keys: " + ", ".join(
                       f"{k} ({'|'.join(v)})" for k, v in TheoryOptions.CHOICES.items())
                        + ", k_s (7|2), tol, max_nodes, n_out")
    p.add_argument("--nu", nargs=2, type=float, metavar=("NU_A", "NU_B"),
                   help="species volume fractions (e.g. measured from a run), as fractions; default the case's "
                        "window values (nu_window)")
    p.add_argument("--nu-from", metavar="RUN_DIR",
                   help="take the species volume fractions measured in a run directory (mean over the averaged "
                        "frames, fractions of the Y x Z box; see --option nu_domain)")
    p.add_argument("--t-from", type=float, metavar="T_DAGGER",
                   help="with --nu-from: average frames from this t-dagger on (default: the analysis default)")
    p.add_argument("--out", required=True, help="output CSV path")
    p.set_defaults(func=_run)


def _run(args):
    opts = TheoryOptions.from_strings(args.option)
    case = load_case(args.case)
    if args.nu and args.nu_from:
        raise GransegError("give either --nu or --nu-from, not both")
    from ..workflow import run_workflow
    # the window's theory at the given fractions, the ones measured in --nu-from, or the case's (nu_window)
    wf = run_workflow({"run": args.nu_from} if args.nu_from else {}, t_from_dagger=args.t_from, theory=opts,
                      case=case, nu=tuple(args.nu) if args.nu else None)
    if args.nu_from:
        nu = wf.theory.nu
        print(f"volume fractions measured in {args.nu_from}: nu_A = {nu[0]:.4f}, nu_B = {nu[1]:.4f}")
        run_case = wf.runs["run"].case
        if run_case.digest() != case.digest():
            print(f"note: the run was made with case '{run_case.name}' ({run_case.digest()}), which differs from "
                  f"'{case.name}' ({case.digest()}); the theory uses '{case.name}'")
    res = wf.theory.result
    from ..outdir import out_file
    csv, js = res.to_csv(out_file(args.out))
    s = res.summary
    print(f"kinetic theory, case {case.name}: nu_A, nu_B = {s['nu_species'][0]:.4f}, {s['nu_species'][1]:.4f}")
    for key, label, unit in _SUMMARY_ROWS:
        v = s[key]
        print(f"  {label:44s} {v:.5g} {unit}" if isinstance(v, float) else f"  {label:44s} {v} {unit}")
    print("  options: " + ", ".join(f"{k}={v}" for k, v in s["options"].items()))
    print(f"wrote {csv} ({len(res.profiles)} rows) and {js}")
    return 0
