"""Benchmark: the moving chain of the full race track in LIGGGHTS, design by design, on the real case
(granseg.bench.track_chain: a static STL chain as the cost baseline, frozen-sphere columns at several spacings,
STL section meshes re-placed every pitch; cost per step and per pitch, and the chain's geometric error).

Usage:  python benchmarks/bench_track_chain.py [--case test-II] [--pitches 2] [--designs static,spheres,sections]
                                               [--spacings 0.25,0.5] [--np 1]
Writes benchmarks/results/track_chain.json (and prints a table). Takes ~3 min CPU per design and pitch pair on
one core of the 2-core project machine; run it alone.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from granseg.bench.track_chain import chain_designs
from granseg.cases import load_case
from granseg.errors import GransegError

RESULTS = Path(__file__).resolve().parent / "results"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--pitches", type=int, default=2)
    ap.add_argument("--designs", default="static,spheres,sections")
    ap.add_argument("--spacings", default="0.25,0.5", help="sphere spacings to run, in rod diameters")
    ap.add_argument("--np", type=int, default=1)
    ap.add_argument("--nu", default=None, help="volume fractions 'nu_A,nu_B' (default: the case's cell means)")
    ap.add_argument("--steps-per-contact", type=float, default=None, help="contact knob (default 50)")
    ap.add_argument("--work", default="/tmp/granseg_bench_track")
    ap.add_argument("--out", default=str(RESULTS / "track_chain.json"))
    ap.add_argument("--append", action="store_true",
                    help="add these runs to those already in --out (repeats: ratios use the mean static cost)")
    a = ap.parse_args(argv)
    nu = tuple(float(v) for v in a.nu.split(",")) if a.nu else None
    previous = json.loads(Path(a.out).read_text()) if a.append and Path(a.out).exists() else None
    try:
        result = chain_designs(load_case(a.case), a.designs.split(","), [float(v) for v in a.spacings.split(",")],
                               a.pitches, a.np, a.work, nu, a.steps_per_contact, previous,
                               progress=lambda m: print(m, flush=True))
    except GransegError as exc:
        raise SystemExit(f"{a.out}: {exc}")
    runs = result["runs"]
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(result, indent=1))
    print(f"\n{'design':<16}{'CPU ms/step':>12}{'ratio':>8}{'overhead s/pitch':>18}{'max err um':>12}{'ridge um':>10}")
    for r in runs:
        name = r["design"] + (f" d*{r['sphere_spacing_d']:g}" if r["sphere_spacing_d"] else "")
        err = max((g["max_um"] for g in r["geometry"]), default=0.0)
        print(f"{name:<16}{r['cpu_per_step_ms']:>12.3f}{r.get('cost_ratio_cpu', float('nan')):>8.3f}"
              f"{r['overhead_wall_per_pitch_s']:>18.2f}{err:>12.2f}{r.get('ridge_um', 0.0):>10.2f}")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
