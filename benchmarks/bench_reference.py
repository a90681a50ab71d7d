"""Benchmark of the reference DEM on the Test II window: throughput, collisions, wall time, O(N) scaling
(granseg.bench.reference).

Runs reference_dem.simulate directly on the arrays the engine adapter builds (no frame output), for a fixed
simulated time, several repeats each, and reports medians: particle-steps per second (wall clock and per CPU
second of this process; the machine is shared, so the CPU figure is the fairer one), collisions per second,
steps per simulated second, and the projected wall time of the paper's t-dagger = 250. The first call of each
size is a warm-up (numba cache load) and is not counted.

    .venv/bin/python benchmarks/bench_reference.py                # default: window and 4x window, t+ = 10, 3 repeats
    .venv/bin/python benchmarks/bench_reference.py --full         # also one t+ = 250 run of the default window
Writes benchmarks/results/reference.json (or --out).
"""
import argparse
import json
from pathlib import Path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--tdagger", type=float, default=10.0, help="simulated t-dagger per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tol", type=float, default=None, help="overlap_tolerance (default: the adapter's)")
    ap.add_argument("--skin", type=float, default=None, help="Verlet skin / r_small (default: the adapter's)")
    ap.add_argument("--scales", default="1,4", help="window lengths in multiples of the default window")
    ap.add_argument("--full", action="store_true", help="also one run of t-dagger = 250 on the default window")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "reference.json"))
    args = ap.parse_args(argv)
    from granseg.bench.reference import reference_throughput, vs_liggghts
    from granseg.cases import load_case
    from granseg.errors import GransegError
    try:
        out = reference_throughput(load_case(args.case), args.tdagger, args.repeats, args.tol, args.skin,
                                   [int(s) for s in args.scales.split(",")], args.full,
                                   progress=lambda m: print(m, flush=True))
    except GransegError as exc:
        raise SystemExit(str(exc))
    # same window in serial LIGGGHTS (moving chain), if its benchmark has been run on this machine
    lig_path = Path(__file__).parent / "results" / "liggghts_window.json"
    v = vs_liggghts(out, json.loads(lig_path.read_text()).get("rows", [])) if lig_path.exists() else None
    if v:
        out["vs_liggghts"] = v
        print(f"vs serial LIGGGHTS ({lig_path.name}): p-steps/s x{v['particle_steps_ratio_wall']:.2f} (wall), "
              f"dt x{v['dt_ratio']:.0f}, simulated time per wall hour x{v['time_to_solution_ratio']:.0f}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
