"""`granseg settling RUN [RUN...]`: when the profiles of existing runs reach their steady state (settling time),
and `--compare-to RUN...`: their steady profiles against another set's (the jitter sensitivity)."""
from __future__ import annotations

from ..errors import GransegError


def register(sub):
    from ..analysis.settling import DEFAULT_TOLERANCES, NORMS
    p = sub.add_parser(
        "settling", help="settling time of the profiles of one or several runs (replicas) -> settling.csv, .json, "
                         ".png; --compare-to: steady profiles of two sets of runs in units of their errors")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR",
                   help="run directories of `granseg run` (replicas of one case and scene; an ensemble directory "
                        "stands for its replicas)")
    p.add_argument("--block", type=float, default=1.0, metavar="TDAGGER",
                   help="width of the time blocks in t-dagger = t U / Y (default 1)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--late-from", type=float, default=None, metavar="TDAGGER",
                   help="start of the late-time (steady) part in t-dagger (default: the last --late-fraction of "
                        "the shortest run), rounded up to a block boundary")
    g.add_argument("--late-fraction", type=float, default=1.0 / 3.0, metavar="F",
                   help="fraction of the run taken as its late-time part (default 1/3)")
    tols = ", ".join(f"{k}={v:g}" for k, v in DEFAULT_TOLERANCES.items())
    p.add_argument("--tol", action="append", default=None, metavar="QUANTITY=VALUE",
                   help=f"tolerance of a quantity in its own units (defaults: {tols}; phi per species, the others "
                        "of the mixture); repeat for several")
    p.add_argument("--check", default=None, metavar="Q1,Q2",
                   help=f"check only these quantities (default all: {','.join(DEFAULT_TOLERANCES)})")
    p.add_argument("--norm", choices=NORMS, default="rms",
                   help="deviation over the slices: rms (default) or max")
    p.add_argument("--subtract-noise", action="store_true",
                   help="subtract one block's noise (from the late blocks) from every deviation in quadrature, so "
                        "the criterion tests the noise-free deviation (rms norm only)")
    p.add_argument("--slices", type=int, default=10, help="slices across the gap (default 10)")
    p.add_argument("--bootstrap", type=int, default=100, metavar="N",
                   help="bootstrap samples for the error of a single run (default 100)")
    p.add_argument("--compare-to", nargs="+", default=None, metavar="RUN_DIR",
                   help="compare the steady (late-time) profiles of RUN_DIR... with these runs' (e.g. with and "
                        "without jitter) in units of their errors, instead of the settling time")
    p.add_argument("--out-dir", default=None,
                   help="where to write the outputs (default: the run directory when one is given; required for "
                        "several)")
    p.set_defaults(func=_settling)


def tolerances_from(tol_items, check):
    """The tolerance dict from --tol Q=V items and --check Q1,Q2 (checked; GransegError naming the option)."""
    from ..analysis.settling import DEFAULT_TOLERANCES
    tol = dict(DEFAULT_TOLERANCES)
    known = ", ".join(DEFAULT_TOLERANCES)
    for item in tol_items or []:
        if "=" not in item:
            raise GransegError(f"--tol {item!r}: expected QUANTITY=VALUE -- fix: e.g. --tol phi=0.05")
        k, v = (s.strip() for s in item.split("=", 1))
        if k not in DEFAULT_TOLERANCES:
            raise GransegError(f"--tol {item}: unknown quantity {k!r} -- fix: use one of {known}")
        try:
            tol[k] = float(v)
        except ValueError:
            raise GransegError(f"--tol {item}: {v!r} is not a number -- fix: e.g. --tol {k}="
                               f"{DEFAULT_TOLERANCES[k]}") from None
        if not tol[k] > 0:
            raise GransegError(f"--tol {item}: the tolerance must be positive -- fix: e.g. --tol {k}="
                               f"{DEFAULT_TOLERANCES[k]}")
    if check:
        names = [c.strip() for c in check.split(",") if c.strip()]
        bad = [c for c in names if c not in DEFAULT_TOLERANCES]
        if bad or not names:
            raise GransegError(f"--check {check}: unknown quantity {', '.join(bad) or '(none)'} -- fix: use some "
                               f"of {known}, comma-separated")
        tol = {k: tol[k] for k in names}
    return tol


def _out_dir(args):
    from pathlib import Path

    from ..outdir import claim
    if args.out_dir:
        return claim(args.out_dir, "analysis", option="--out-dir")
    return Path(args.run_dirs[0])


def _settling(args):
    tol = tolerances_from(args.tol, args.check)
    if len(args.run_dirs) > 1 and not args.out_dir:
        raise GransegError(f"{len(args.run_dirs)} run directories given but no --out-dir: the results belong to "
                           "no single run -- fix: pass --out-dir DIR")
    if args.slices < 1:
        raise GransegError(f"--slices {args.slices} must be >= 1 -- fix: e.g. --slices 10")
    if args.bootstrap < 2:
        raise GransegError(f"--bootstrap {args.bootstrap} must be >= 2 -- fix: e.g. --bootstrap 100")
    if args.compare_to:
        return _compare(args, tol)
    return analyse(args.run_dirs, _out_dir(args), tol, block=args.block, late_from=args.late_from,
                   late_fraction=args.late_fraction, n_slices=args.slices, norm=args.norm, n_boot=args.bootstrap,
                   subtract_noise=args.subtract_noise)


def analyse(run_dirs, out, tol, **opts):
    """Settling analysis of run_dirs (granseg.analysis.settling) written to out (settling.csv, _profiles.csv,
    .json, the phi heat map and the settling curve) and printed; opts as settling_analysis. Returns 0."""
    import math

    from ..analysis.settling import settling_analysis
    from ..figures_settling import plot_settling_curve, plot_settling_heatmap
    res = settling_analysis(run_dirs, tolerances=tol, **opts)
    paths = _write(res, out)
    paths.append(plot_settling_heatmap(res.profiles, res.meta, out / "settling_phi.png"))
    paths.append(plot_settling_curve(res.curve, res.meta, out / "settling_curve.png"))
    m = res.meta
    crit = ", ".join(f"{q} <= {v:g} ({'/'.join(m['criterion']['rows'][q])})" for q, v in tol.items())
    print(f"{m['n_replicas']} run(s) of {m['case']} ({m['engine']} {m['scene']}), t-dagger 0-{m['t_end_dagger']:.4g} "
          f"in {m['n_blocks']} blocks of {m['block_dagger']:g}; late part from t-dagger {m['late_from_dagger']:.4g}")
    sub = ", noise subtracted" if m["criterion"]["subtract_noise"] else ""
    print(f"criterion ({m['criterion']['norm']} over {m['n_slices']} slices{sub}, per run then averaged): {crit}")
    per = ", ".join(f"{t:.4g}" for t in m["per_replica_t_dagger"])
    if math.isfinite(m["t_settle_dagger"]):
        print(f"settling t-dagger = {m['t_settle_dagger']:.4g} +- {m['t_settle_dagger_se']:.2g} ({m['error']} error; "
              f"per run: {per}); t = t-dagger Y/U = {m['t_settle_s']:.4g} +- {m['t_settle_s_se']:.2g} s")
    else:
        print(f"not settled (per run: {per})")
    for n in res.notes:
        print(f"note: {n}")
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0




def _write(res, out):
    import json

    from ..outdir import note_written
    out.mkdir(parents=True, exist_ok=True)
    files = [(out / "settling.csv", res.curve), (out / "settling_profiles.csv", res.profiles)]
    for path, table in files:
        table.to_csv(path, index=False, float_format="%.8g")
        note_written(path)
    js = out / "settling.json"
    js.write_text(json.dumps(res.meta, indent=1, default=lambda o: o.item() if hasattr(o, "item") else str(o)))
    note_written(js)
    return [p for p, _ in files] + [js]


def _compare(args, tol):
    import json

    from ..analysis.settling import compare_steady
    from ..outdir import note_written
    cmp, summary, meta = compare_steady(args.run_dirs, args.compare_to, block=args.block, late_from=args.late_from,
                                        late_fraction=args.late_fraction, n_slices=args.slices, tolerances=tol)
    out = _out_dir(args)
    out.mkdir(parents=True, exist_ok=True)
    csv, js = out / "settling_compare.csv", out / "settling_compare.json"
    cmp.to_csv(csv, index=False, float_format="%.8g")
    meta["summary"] = summary.to_dict(orient="records")
    js.write_text(json.dumps(meta, indent=1, default=lambda o: o.item() if hasattr(o, "item") else str(o)))
    note_written(csv)
    note_written(js)
    a, b = meta["a"], meta["b"]
    print(f"steady profiles, {len(a['runs'])} run(s) (gravity: {'; '.join(a['gravity'])}; errors: {a['error']}) "
          f"against {len(b['runs'])} run(s) (gravity: {'; '.join(b['gravity'])}; errors: {b['error']}):")
    for r in summary.itertuples():
        print(f"  {r.quantity}[{r.species}]: rms diff {r.rms_diff:.3g} (tolerance {r.tolerance:g}), rms z = "
              f"{r.rms_z:.2f}, max |z| = {r.max_abs_z:.2f} -> {'agree' if r.agree else 'DIFFER'}"
              + (", above the tolerance" if r.exceeds_tolerance else ""))
    print("verdict: " + ("the two sets differ beyond their errors" if meta["distinguishable"]
                         else "the two sets agree within their errors")
          + ("; some differences exceed the settling tolerances" if meta["material"] else ""))
    for n in meta["notes"]:
        print(f"note: {n}")
    print(f"wrote {csv}, {js}")
    return 0
