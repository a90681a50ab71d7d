"""Cost against number of spheres (issue 9): the periodic window 2..32 common rod periods per engine, exponent
of cost ~ N^a fitted (wrapper.bench.scale).

    .venv/bin/python benchmarks/bench_scale.py [--engine reference,liggghts,yade] [--periods 2,4,8,16,32] [--np N]

Writes benchmarks/results/scale.json, scale.csv and scale.png.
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
    args = ap.parse_args()
    from wrapper.bench.calibrate import write_csv
    from wrapper.bench.scale import scale_sweep
    from wrapper.cases import load_case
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


if __name__ == "__main__":
    main()
