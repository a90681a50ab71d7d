"""Speed of every engine on the same periodic window, measured in one run: same case, same initial state,
interleaved repeats, medians and ratios to the reference DEM (granseg.bench.speed).

    python benchmarks/bench_engines.py [--case test-II] [--repeats 3] [--engines reference,liggghts,yade]

Each engine runs for its own t-dagger (short for the soft-sphere engines, whose cost per t-dagger is ~100x higher);
figures are normalised per unit t-dagger and per particle-step. Start-up (JIT cache load, deck parsing, YADE
import) is included in wall s per t-dagger and reported separately from the engines' own loop rate.
Writes benchmarks/results/engines.json.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from granseg.bench.speed import engine_speeds
from granseg.cases import load_case


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--engines", default="reference,liggghts,yade")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "engines.json"))
    args = ap.parse_args(argv)
    case = load_case(args.case)
    res = engine_speeds(case, [e for e in args.engines.split(",") if e], args.repeats,
                        progress=lambda m: print(m, flush=True))
    result = {"command": "python benchmarks/bench_engines.py " + " ".join(argv or sys.argv[1:]), **res}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1, default=float))
    med = res["median"]
    print(f"\nmedians over {args.repeats} interleaved repeats ({case.name} window, {next(iter(med.values()))['spheres']}"
          " spheres):")
    for e, m in med.items():
        r = result.get("ratio_to_reference", {}).get(e)
        extra = (f"  {r['wall_s_per_tdagger']:.0f}x the reference's cost per t+, its dt "
                 f"{r['dt_ratio_reference_over_engine']:.0f}x smaller") if r else ""
        print(f"  {e:9s} {m['wall_s_per_tdagger']:8.3f} s per t+  {m['particle_steps_per_s']:.3g} particle-steps/s "
              f"(loop {m['loop_particle_steps_per_s']:.3g}){extra}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
