"""Cost against number of spheres (issue 9): the periodic window 2..32 common rod periods per engine, exponent
of cost ~ N^a fitted (granseg.bench.scale).

    .venv/bin/python benchmarks/bench_scale.py [--engine reference,liggghts,yade] [--periods 2,4,8,16,32] [--np N]

Writes benchmarks/results/scale.json, scale.csv and scale.png.

    .venv/bin/python benchmarks/bench_scale.py --track-ranks 1,2 [--repeats 2] [--steps 500] [--warmup 50]

Full track instead (LIGGGHTS, Test II bed of make_initial_state): short runs on each rank count, interleaved
(1, 2, 1, 2, ...) in one invocation so both see the same machine load (granseg.bench.scale.track_rank_point);
writes benchmarks/results/scale_track_liggghts.json/.csv. Nothing is fitted.
"""
import argparse
import json
import os
import platform
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def plot(rows, fits, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for eng in dict.fromkeys(r["engine"] for r in rows):
        er = [r for r in rows if r["engine"] == eng]
        ax.loglog([r["n_spheres"] for r in er], [r["wall_per_tdagger"] for r in er], "o-",
                  label=f"{eng} (wall, a = {fits[eng]['exponent_wall']:.2f}; loop a = {fits[eng]['exponent_loop']:.2f})")
    ax.set_xlabel("number of spheres N (window 2..32 rod periods)")
    ax.set_ylabel("wall seconds per unit t-dagger")
    ax.legend(fontsize=7)
    ax.set_title("Test II window: cost vs N (2-core shared VM)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--engine", default="reference,liggghts,yade")
    ap.add_argument("--periods", default="2,4,8,16,32")
    ap.add_argument("--np", type=int, default=None, help="MPI ranks / threads for every run")
    ap.add_argument("--work", default="/tmp/granseg_bench_scale")
    ap.add_argument("--tag", default="", help="suffix of the result files (e.g. _np2)")
    ap.add_argument("--track-ranks", default=None, help="e.g. 1,2: LIGGGHTS full track on these MPI rank counts")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--seed", type=int, default=10007)
    args = ap.parse_args()
    if args.track_ranks:
        return track_ranks(args)
    from granseg.bench.calibrate import write_csv
    from granseg.bench.scale import scale_sweep
    from granseg.cases import load_case
    case = load_case(args.case)
    t0 = time.time()
    rows, fits = scale_sweep(case, args.engine.split(","), args.work, [int(p) for p in args.periods.split(",")],
                             progress=lambda m: print(m, flush=True), np_ranks=args.np)
    RESULTS.mkdir(exist_ok=True)
    write_csv(RESULTS / f"scale{args.tag}.csv", rows)
    (RESULTS / f"scale{args.tag}.json").write_text(json.dumps(
        dict(benchmark="cost vs N", case=case.name, host=platform.node(), cpus=os.cpu_count(), np=args.np,
             total_wall_s=time.time() - t0, date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
             fits=fits, rows=rows), indent=1))
    plot(rows, fits, RESULTS / f"scale{args.tag}.png")
    for r in rows:
        print(f"{r['engine']:9s} {r['n_periods']:3d} periods N={r['n_spheres']:5d} wall/t+={r['wall_per_tdagger']:.4g} s "
              f"loop/t+={r['loop_per_tdagger']:.4g} s")
    print("exponents:", json.dumps(fits))


def track_ranks(args):
    """LIGGGHTS full track on 1..n ranks, interleaved repeats; medians per rank count and the speed-up."""
    import statistics
    from granseg.bench.calibrate import write_csv
    from granseg.bench.scale import track_rank_point
    from granseg.cases import load_case
    from granseg.engines.hooke import hooke_parameters
    from granseg.engines.liggghts_io import liggghts_version
    from granseg.geometry import track_scene
    from granseg.initial import make_initial_state
    case = load_case(args.case)
    scene = track_scene(case)
    state = make_initial_state(case, scene, seed=args.seed)
    params = hooke_parameters(case, None)
    ranks = [int(r) for r in args.track_ranks.split(",")]
    rows = []
    t0 = time.time()
    for rep in range(args.repeats):
        for n in ranks:
            print(f"LIGGGHTS track, {n} rank(s), repeat {rep + 1}: {args.warmup} + {args.steps} steps", flush=True)
            r = track_rank_point(case, scene, state, params, n, Path(args.work) / f"track_np{n}_r{rep}",
                                 warmup_steps=args.warmup, steps=args.steps)
            r.update(repeat=rep + 1, load_avg_1min=os.getloadavg()[0])
            rows.append(r)
            print(f"  {r['ms_per_step']:.3f} ms/step, {r['grain_steps_per_s']:.4g} grain-steps/s, "
                  f"process {r['process_wall_s']:.1f} s, load {r['load_avg_1min']:.2f}", flush=True)
    med = {n: statistics.median(r["grain_steps_per_s"] for r in rows if r["np"] == n) for n in ranks}
    summary = dict(median_grain_steps_per_s={str(n): v for n, v in med.items()},
                   speedup_vs_1={str(n): med[n] / med[ranks[0]] for n in ranks})
    RESULTS.mkdir(exist_ok=True)
    write_csv(RESULTS / "scale_track_liggghts.csv", rows)
    (RESULTS / "scale_track_liggghts.json").write_text(json.dumps(
        dict(benchmark="LIGGGHTS full track, MPI ranks", case=case.name, host=platform.node(), cpus=os.cpu_count(),
             liggghts=liggghts_version(), seed=args.seed, total_wall_s=time.time() - t0,
             date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), summary=summary, rows=rows), indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
