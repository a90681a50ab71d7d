"""Scene economy: window length (number of common rod periods) against noise and bias of the profiles,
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
    ap.add_argument("--replicas", type=int, default=1,
                    help="independent replicas per run (>= 2: ensembles compared in units of replica errors; the "
                         "result files get the suffix _x<N>)")
    ap.add_argument("--track", default=None, metavar="RUN_DIR",
                    help="compare this finished full-track run with the periodic window instead")
    args = ap.parse_args()
    if args.side_walls:
        return side_walls(args)
    if args.track:
        return window_vs_track(args)
    if args.t_from is None:
        args.t_from = 20.0
    from granseg.bench.calibrate import write_csv
    from granseg.bench.scene import window_length
    from granseg.cases import load_case
    case = load_case(args.case)
    periods = [int(p) for p in args.periods.split(",")]
    rows = window_length(case, periods, args.duration, args.t_from, args.work, n_slices=args.slices,
                         progress=lambda m: print(m, flush=True), replicas=args.replicas)
    RESULTS.mkdir(exist_ok=True)
    sfx = f"_x{args.replicas}" if args.replicas > 1 else ""
    write_csv(RESULTS / f"scene_window_length{sfx}.csv", rows)
    (RESULTS / f"scene_window_length{sfx}.json").write_text(json.dumps(
        dict(benchmark="window length vs noise and bias (reference DEM)", case=case.name, t_dagger=args.duration,
             replicas=args.replicas, errors="between replicas" if args.replicas > 1 else "block (time)",
             t_from=args.t_from, date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), rows=rows), indent=1))
    for r in rows:
        print(f"{r['n_periods']:3d} periods N={r['n_spheres']:5d} wall={r['wall_s']:.3g} s se(u/U)={r['se_u']:.3g} "
              f"se(phi)={r['se_phi']:.3g} rms z vs {max(periods)} periods={r['rmsz_vs_longest']:.3g} "
              f"se_u*sqrt(cost)={r['se_u_x_sqrt_cost']:.3g}")


def side_walls(args):
    """Side walls on/off, DEM runs and theory (granseg.bench.scene.side_walls)."""
    from granseg.bench.calibrate import write_csv
    from granseg.bench.scene import side_walls as measure
    from granseg.cases import load_case
    case = load_case(args.case)
    n = int(args.periods.split(",")[0])
    runs, rows = measure(case, n, args.duration, args.t_from, args.work, n_slices=args.slices, seed=args.seed,
                         seed2=args.seed2, progress=lambda m: print(m, flush=True), replicas=args.replicas)
    RESULTS.mkdir(exist_ok=True)
    tag = args.tag + (f"_x{args.replicas}" if args.replicas > 1 else "")
    write_csv(RESULTS / f"scene_side_walls{tag}.csv", rows)
    (RESULTS / f"scene_side_walls{tag}.json").write_text(json.dumps(
        dict(benchmark="side walls on/off (reference DEM window, kinetic theory)", case=case.name, n_periods=n,
             replicas=args.replicas, errors="between replicas" if args.replicas > 1 else "block (time)",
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
