"""Scene economy (issue 9): window length (number of common rod periods) against noise and bias of the profiles,
with the reference DEM (cheap enough for long runs).

For n_periods in --periods: one window run of t-dagger --duration (profiles averaged from --from), cost (wall s),
the mean standard error of u/U, sqrt(T)/U and phi over the slices (noise), and the deviation (rms z) from the
longest window (bias: a short periodic window constrains the flow). The noise x sqrt(cost) product says whether
a longer window or a longer run buys precision more cheaply.

    .venv/bin/python benchmarks/bench_scene.py [--periods 2,4,8,16] [--duration 60] [--from 20]

Writes benchmarks/results/scene_window_length.json/.csv.

    .venv/bin/python benchmarks/bench_scene.py --side-walls --periods 4 --duration 250 --from 100 [--case test-I --tag _test-I]

Side walls on/off instead: window runs of --periods[0] periods with the flat side walls and without them
(reference knob side_walls=false: z periodic with period Z), each on seeds --seed and --seed2 (the wall effect
twice, and the seed-to-seed noise floor with and without walls), profiles averaged from --from; the difference
in units of the combined standard error per slice (rms z over u/U, sqrt(T)/U, nu and phi of A and B); and the
kinetic theory at each run's measured mean fractions with its side-wall terms (eqs 17-18, side_walls=sliding)
and without them (side_walls=none), compared with both runs (rms_vs_theory). Writes
benchmarks/results/scene_side_walls<tag>.json/.csv.

    .venv/bin/python benchmarks/bench_scene.py --track RUN_DIR [--from 125]

Periodic window against the full track for the developed profiles: RUN_DIR is a finished LIGGGHTS track run
(`granseg run test-II --scene track --np 2 --set overlap_fraction=0.05 --out RUN_DIR`; the default contacts cost
about 14 h here, 5 % overlap about 1.5 h). The bench runs, with the same case and duration, the LIGGGHTS window
(--periods[0] periods) with the track's contact settings (the scene effect alone), and the default reference DEM
window on two seeds (the default theory scene, and the seed-to-seed noise floor); averages everything from --from
(default: the second half); and compares track (lower straight, x1..x2 of section 4) against each window, the
windows against each other, and the track's first against its second averaging half (is the track developed?).
Writes benchmarks/results/scene_window_vs_track<tag>.json/.csv/.png.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--periods", default="2,4,8,16")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--from", dest="t_from", type=float, default=None,
                    help="average from this t-dagger (default 20; with --track the second half)")
    ap.add_argument("--slices", type=int, default=12)
    ap.add_argument("--work", default="/tmp/granseg_bench_scene")
    ap.add_argument("--side-walls", action="store_true", help="measure side walls on/off instead of window length")
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--seed2", type=int, default=777)
    ap.add_argument("--tag", default="", help="suffix of the side-wall / track result files (e.g. _test-I)")
    ap.add_argument("--track", default=None, metavar="RUN_DIR",
                    help="compare this finished full-track run with the periodic window instead")
    args = ap.parse_args()
    if args.side_walls:
        return side_walls(args)
    if args.track:
        return window_vs_track(args)
    if args.t_from is None:
        args.t_from = 20.0
    from granseg.analysis.compare import compare_profiles
    from granseg.analysis.run import run_profiles
    from granseg.bench.calibrate import write_csv
    from granseg.bench.metrics import output_knobs, run_contact_stats
    from granseg.cases import load_case
    from granseg.runner import run
    case = load_case(args.case)
    periods = [int(p) for p in args.periods.split(",")]
    profs, rows = {}, []
    for n in periods:
        print(f"reference window, {n} periods, t+ = {args.duration}", flush=True)
        t0 = time.perf_counter()
        rd = run(case, "reference", "window", args.duration, Path(args.work) / f"p{n}", n_periods=n,
                 knobs=output_knobs("reference", case, args.duration, int(round(args.duration / 0.25))), reuse=True,
                 progress=False)
        wall = rd.record.get("stats", {}).get("wall_time_s") or time.perf_counter() - t0
        tab = run_profiles(rd.path, t_from_dagger=args.t_from, n_slices=args.slices).table
        profs[n] = tab
        mix = tab[tab.species == "mixture"]
        sp = tab[tab.species.isin(["A", "B"])]
        rows.append(dict(n_periods=n, Lx=float(rd.scene["Lx"]), n_spheres=int(rd.frame(0).x.shape[0]),
                         wall_s=float(wall), se_u=float(np.nanmean(mix.u_over_U_se)),
                         se_sqrtT=float(np.nanmean(mix.sqrtT_over_U_se)), se_phi=float(np.nanmean(sp.phi_se)),
                         **{k: v for k, v in run_contact_stats(rd, 5).items() if k == "max_overlap"}))
    longest = max(periods)
    for r in rows:
        cmp = compare_profiles(profs[r["n_periods"]], profs[longest], quantities=("u_over_U", "sqrtT_over_U", "phi"))
        cmp = cmp[((cmp.quantity == "phi") & cmp.species.isin(["A", "B"])) |
                  ((cmp.quantity != "phi") & (cmp.species == "mixture"))]
        z = cmp.z.values[np.isfinite(cmp.z.values)]
        r["rmsz_vs_longest"] = float(np.sqrt(np.mean(z ** 2))) if z.size else float("nan")
        r["se_u_x_sqrt_cost"] = r["se_u"] * np.sqrt(r["wall_s"])
    RESULTS.mkdir(exist_ok=True)
    write_csv(RESULTS / "scene_window_length.csv", rows)
    (RESULTS / "scene_window_length.json").write_text(json.dumps(
        dict(benchmark="window length vs noise and bias (reference DEM)", case=case.name, t_dagger=args.duration,
             t_from=args.t_from, date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), rows=rows), indent=1))
    for r in rows:
        print(f"{r['n_periods']:3d} periods N={r['n_spheres']:5d} wall={r['wall_s']:.3g} s se(u/U)={r['se_u']:.3g} "
              f"se(phi)={r['se_phi']:.3g} rms z vs {longest} periods={r['rmsz_vs_longest']:.3g} "
              f"se_u*sqrt(cost)={r['se_u_x_sqrt_cost']:.3g}")


def side_walls(args):
    """Side walls on/off (issue 9, "model no more than a scene needs"): DEM runs and theory, see the module doc."""
    from granseg.analysis.compare import compare_profiles, rms_vs_theory
    from granseg.analysis.run import run_profiles
    from granseg.bench.calibrate import write_csv
    from granseg.bench.metrics import output_knobs
    from granseg.bench.scene import QUANTITIES, rms_z
    from granseg.cases import load_case
    from granseg.runner import run
    from granseg.theory import TheoryOptions, solve_window
    case = load_case(args.case)
    n = int(args.periods.split(",")[0])
    variants = [("walls", True, args.seed), ("walls_seed2", True, args.seed2), ("no_walls", False, args.seed),
                ("no_walls_seed2", False, args.seed2)]
    profs, meta, runs = {}, {}, []
    for tag, walls, seed in variants:
        print(f"reference window {n} periods, side walls {'on' if walls else 'off'}, seed {seed}, "
              f"t+ = {args.duration}", flush=True)
        knobs = output_knobs("reference", case, args.duration, int(round(args.duration / 0.25)))
        if not walls:
            knobs["side_walls"] = False
        # the with-walls seed-12345 run is the window-length benchmark's p4 run (same knobs): reuse it
        name = f"p{n}" if (walls and seed == 12345) else f"p{n}_{tag}_s{seed}"
        if case.name != "test-II":
            name = f"{case.name}_{name}"
        t0 = time.perf_counter()
        rd = run(case, "reference", "window", args.duration, Path(args.work) / name, n_periods=n, knobs=knobs,
                 seed=seed, reuse=True, progress=False)
        wall = rd.record.get("stats", {}).get("wall_time_s") or time.perf_counter() - t0
        res = run_profiles(rd.path, t_from_dagger=args.t_from, n_slices=args.slices)
        profs[tag], meta[tag] = res.table, res.meta
        runs.append(dict(run=tag, side_walls=walls, seed=seed, n_spheres=int(rd.frame(0).x.shape[0]),
                         wall_s=float(wall), nubar_A=float(res.meta["nubar_A"]), nubar_B=float(res.meta["nubar_B"])))
    rows = []
    # the wall effect on two seeds, and the seed-to-seed noise with and without walls
    for a, b in (("no_walls", "walls"), ("no_walls_seed2", "walls_seed2"), ("walls_seed2", "walls"),
                 ("no_walls_seed2", "no_walls")):
        z, per, zmax = rms_z(compare_profiles(profs[a], profs[b], quantities=QUANTITIES))
        rows.append(dict(comparison=f"DEM {a} vs {b}", rms_z=z, max_abs_z=zmax, **per))
    # theory with and without its side-wall terms, at each run's own mean fractions
    theory = {}
    for tag in ("walls", "no_walls"):
        nu = (meta[tag]["nubar_A"], meta[tag]["nubar_B"])
        for opt in ("sliding", "none"):
            theory[tag, opt] = solve_window(case, nu=nu, options=TheoryOptions(side_walls=opt)).profiles
    cols = ("u_over_U", "sqrtT_over_U", "nu", "phi_A", "phi_B")
    for tag in ("walls", "no_walls"):
        a, b = theory[tag, "sliding"], theory[tag, "none"]
        rows.append(dict(comparison=f"theory sliding vs none (nu of {tag})",
                         **{f"maxdiff_{c}": float(np.max(np.abs(a[c].values - b[c].values))) for c in cols}))
        for opt in ("sliding", "none"):
            r = rms_vs_theory(profs[tag], theory[tag, opt])
            rows.append(dict(comparison=f"DEM {tag} vs theory side_walls={opt}",
                             **{f"rmsdiff_{q}": float(d) for q, d in zip(r.quantity, r.rms_diff)},
                             **{f"rmsz_{q}": float(d) for q, d in zip(r.quantity, r.rms_z)}))
    RESULTS.mkdir(exist_ok=True)
    write_csv(RESULTS / f"scene_side_walls{args.tag}.csv", rows)
    (RESULTS / f"scene_side_walls{args.tag}.json").write_text(json.dumps(
        dict(benchmark="side walls on/off (reference DEM window, kinetic theory)", case=case.name, n_periods=n,
             t_dagger=args.duration, t_from=args.t_from, slices=args.slices,
             date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), runs=runs, rows=rows), indent=1))
    for r in runs:
        print(r)
    for r in rows:
        print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.items()})


def window_vs_track(args):
    """Periodic window vs full track for the developed profiles (granseg.bench.scene.window_vs_track)."""
    from granseg.bench.scene import format_window_vs_track, window_vs_track as compare, write_window_vs_track
    from granseg.errors import GransegError
    try:
        res = compare(args.track, args.work, n_periods=int(args.periods.split(",")[0]), t_from=args.t_from,
                      n_slices=args.slices, seed=args.seed, seed2=args.seed2, progress=lambda m: print(m, flush=True))
    except GransegError as exc:
        raise SystemExit(f"bench_scene --track: {exc}")
    paths = write_window_vs_track(res, RESULTS, args.tag)
    print(format_window_vs_track(res))
    print("wrote", *paths)


if __name__ == "__main__":
    main()
