"""Speed of every engine on the same periodic window, measured in one run: same case, same initial state,
interleaved repeats, medians and ratios to the reference DEM.

    python benchmarks/bench_engines.py [--case test-II] [--repeats 3] [--engines reference,liggghts,yade]

Each engine runs for its own t-dagger (short for the soft-sphere engines, whose cost per t-dagger is ~100x higher);
figures are normalised per unit t-dagger and per particle-step. Start-up (JIT cache load, deck parsing, YADE
import) is included in wall s per t-dagger and reported separately from the engines' own loop rate.
Writes benchmarks/results/engines.json.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from granseg.cases import load_case
from granseg.demo import engine_speed
from granseg.initial import make_initial_state
from granseg.runner import build_scene, run

DURATIONS = {"reference": 10.0, "liggghts": 1.0, "yade": 0.5}   # t-dagger per repeat
LOOP_RATE_KEYS = ("particle_steps_per_s", "yade_particle_steps_per_s")  # each engine's own loop-only rate


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--engines", default="reference,liggghts,yade")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "engines.json"))
    args = ap.parse_args(argv)
    case = load_case(args.case)
    engines = [e for e in args.engines.split(",") if e]
    state = make_initial_state(case, build_scene(case, "window"), seed=12345)
    samples = {e: [] for e in engines}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for e in engines:   # interleaved, so load drifts hit every engine alike
                rd = run(case, e, "window", t_dagger=DURATIONS[e], out=Path(tmp) / f"{e}-{rep}", state=state,
                         progress=False)
                sp = engine_speed(rd)
                st = rd.record["stats"]
                sp["loop_particle_steps_per_s"] = next((st[k] for k in LOOP_RATE_KEYS if k in st), float("nan"))
                samples[e].append(sp)
                print(f"repeat {rep + 1}/{args.repeats} {e:9s} t+ {DURATIONS[e]:5.2f}: wall {sp['wall_s']:7.2f} s, "
                      f"{sp['wall_s_per_tdagger']:8.3f} s per t+, dt {sp['dt_mean_s']:.3g} s", flush=True)
    med = {}
    for e, rows in samples.items():
        med[e] = {k: statistics.median(r[k] for r in rows)
                  for k in ("wall_s_per_tdagger", "particle_steps_per_s", "loop_particle_steps_per_s", "dt_mean_s")}
        med[e]["spheres"] = rows[0]["spheres"]
    ref = med.get("reference")
    result = {"command": "python benchmarks/bench_engines.py " + " ".join(argv or sys.argv[1:]), "case": case.name,
              "repeats": args.repeats, "durations_tdagger": {e: DURATIONS[e] for e in engines},
              "load_average_start": os.getloadavg(), "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
              "median": med, "samples": samples}
    if ref:
        result["ratio_to_reference"] = {
            e: {"wall_s_per_tdagger": m["wall_s_per_tdagger"] / ref["wall_s_per_tdagger"],
                "reference_particle_steps_per_s_over_engine": ref["particle_steps_per_s"] / m["particle_steps_per_s"],
                "dt_ratio_reference_over_engine": ref["dt_mean_s"] / m["dt_mean_s"]}
            for e, m in med.items() if e != "reference"}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1, default=float))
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
