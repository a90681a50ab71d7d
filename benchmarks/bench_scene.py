"""Scene economy (issue 9): window length (number of common rod periods) against noise and bias of the profiles,
with the reference DEM (cheap enough for long runs).

For n_periods in --periods: one window run of t-dagger --duration (profiles averaged from --from), cost (wall s),
the mean standard error of u/U, sqrt(T)/U and phi over the slices (noise), and the deviation (rms z) from the
longest window (bias: a short periodic window constrains the flow). The noise x sqrt(cost) product says whether
a longer window or a longer run buys precision more cheaply.

    .venv/bin/python benchmarks/bench_scene.py [--periods 2,4,8,16] [--duration 60] [--from 20]

Writes benchmarks/results/scene_window_length.json/.csv. Not measured here (see docs/benchmarks.md): window vs
full track, and side walls on/off (no engine has a switch for the side walls).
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
    ap.add_argument("--from", dest="t_from", type=float, default=20.0)
    ap.add_argument("--slices", type=int, default=12)
    ap.add_argument("--work", default="/tmp/granseg_bench_scene")
    args = ap.parse_args()
    from wrapper.analysis.compare import compare_profiles
    from wrapper.analysis.run import run_profiles
    from wrapper.bench.calibrate import write_csv
    from wrapper.bench.metrics import output_knobs, run_contact_stats
    from wrapper.cases import load_case
    from wrapper.runner import run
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


if __name__ == "__main__":
    main()
