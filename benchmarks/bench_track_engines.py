"""The whole track in the reference DEM and in LIGGGHTS from ONE initial state, for a short span, in one run:
cost per unit t-dagger (CPU-s per sphere per t-dagger, both engines) and the agreement of the development curve
(Fig 3) and of the observation region's profiles (x1..x2 of the lower straight) within their block errors
(granseg.crosscheck.crosscheck_track). LIGGGHTS at its default contacts.

The initial state is the case's packing at the Table 2 cell means (`make_initial_state`, seed --seed), so this is a
COLD START: over a short span the flow is still leaving its initial state, and the two engines start from the same
spheres, so it tests the early development (the same geometry, the chain carrying the bed the same way, no leaks)
and the cost, not the developed flow of t-dagger 250. CPU time: this process plus its children over each engine's
run call (LIGGGHTS: mpirun and its ranks), frames included, packing excluded; the reference DEM's numba kernels are
loaded by a tiny warm-up run first (not counted).

    .venv/bin/python benchmarks/bench_track_engines.py                  # Test II, t-dagger 0.3, LIGGGHTS serial
    .venv/bin/python benchmarks/bench_track_engines.py --case test-I --tdagger 0.2

LIGGGHTS serial by default: on a loaded machine two MPI ranks spin while waiting for each other, so their CPU time
overstates the work (measured: one pitch of Test II on 2 ranks at load ~11 took 803 s wall and ~240 CPU-s, 5x the
serial CPU per step of docs/track.md). A LIGGGHTS track run ends on a whole pitch (Test II: 0.1103 t-dagger), so it
runs a little past the duration; the comparison uses the frames both runs have.
Writes benchmarks/results/track_engines[_<case>].json and the runs under --work.
"""
import argparse
import json
import os
import platform
import resource
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--tdagger", type=float, default=0.3, help="span of both runs in t-dagger (default 0.3)")
    ap.add_argument("--frame-dtdagger", type=float, default=0.02, help="frame interval in t-dagger (default 0.02)")
    ap.add_argument("--np", type=int, default=1, help="LIGGGHTS ranks (default 1)")
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--blocks", type=int, default=4, help="error blocks over the averaging window (default 4)")
    ap.add_argument("--slices", type=int, default=8, help="slices across the gap (default 8)")
    ap.add_argument("--bin-width", type=float, default=0.02, help="development bins along the loop [m] (0.02)")
    ap.add_argument("--work", default="/tmp/granseg_bench_track_engines")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    from granseg.cases import load_case
    from granseg.crosscheck import crosscheck_track
    from granseg.runner import run
    case = load_case(a.case)
    # numba kernels loaded (compiled or read from cache) by a tiny track run, so the timed run counts the kernel
    tiny = load_case(a.case, {"cell": {"L": 0.1, "Z": 0.012, "x1": 0.06, "x2": 0.088, "image_width": 0.02},
                              "species": {"A": {"nu": 0.02}, "B": {"nu": 0.005}}})
    run(tiny, "reference", "track", t_dagger=0.05, out=Path(a.work) / "warmup", knobs={"vtk": False},
        overwrite=True, progress=False)
    knobs = {"reference": {"output_dtdagger": a.frame_dtdagger, "vtk": False},
             "liggghts": {"output_dtdagger": a.frame_dtdagger, "vtk": False, "np": a.np}}
    load0, w0 = os.getloadavg(), time.perf_counter()
    res = crosscheck_track(case, ["reference", "liggghts"], a.tdagger, Path(a.work) / a.case, knobs=knobs,
                           seed=a.seed, n_slices=a.slices, n_blocks=a.blocks, bin_width=a.bin_width, reuse=True,
                           progress=True)
    wall = time.perf_counter() - w0
    cost = res.cost.to_dict(orient="records")
    ref = next((c for c in cost if c["engine"] == "reference"), None)
    lig = next((c for c in cost if c["engine"] == "liggghts"), None)
    ratio = lig["cpu_per_sphere_per_tdagger"] / ref["cpu_per_sphere_per_tdagger"] if ref and lig else None
    out = {
        "what": "reference DEM vs LIGGGHTS on the whole track from one initial state (cold start), short span",
        "case": case.name, "t_dagger": a.tdagger, "frame_dtdagger": a.frame_dtdagger, "seed": a.seed,
        "liggghts_np": a.np, "reference_threads": 1, "blocks": a.blocks, "slices": a.slices,
        "bin_width_m": a.bin_width, "knobs": knobs,
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                    "load_1min_before": load0[0], "load_1min_after": os.getloadavg()[0],
                    "note": "shared with other jobs: CPU times are less affected than wall times"},
        "wall_s_total": wall, "peak_rss_mb_self": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "peak_rss_mb_children": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0,
        "cost": cost, "cost_ratio_liggghts_over_reference": ratio,
        "development_summary": res.dev_summary.to_dict(orient="records"),
        "profiles_summary": res.summary.to_dict(orient="records"),
        "development_signal_rms_z": res.signal,
        "stats": {e: rd.record.get("stats", {}) for e, rd in res.runs.items()},
        "verdict": res.verdict, "failures": {e: f.line() for e, f in res.failures.items()},
        "agree": res.agree,
    }
    path = Path(a.out) if a.out else RESULTS / ("track_engines.json" if a.case == "test-II"
                                                else f"track_engines_{a.case}.json")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=lambda o: o.item() if hasattr(o, "item") else str(o)))
    for c in cost:
        print(f"{c['engine']:10s} {c['n_spheres']:6d} spheres  {c['t_dagger']:.3g} t-dagger  {c['cores']} core(s)  "
              f"CPU {c['cpu_s']:.1f} s  wall {c['wall_s']:.1f} s  "
              f"{c['cpu_per_sphere_per_tdagger']:.3g} CPU-s/sphere/t-dagger")
    if ratio:
        print(f"cost ratio LIGGGHTS / reference: {ratio:.1f}")
    print("\n".join(res.verdict))
    print(f"wrote {path}")
    return 0 if not res.failures else 1


if __name__ == "__main__":
    raise SystemExit(main())
