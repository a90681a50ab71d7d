"""The reference kernel on 1 and 2 numba threads (simulate(parallel=...)): Test II track and window, from a warmed
state, runs interleaved in one process (serial, parallel on 1 thread, parallel on 2 threads, in rotating order) so
that the shared machine's load hits all alike; medians of CPU-s per sphere per t-dagger and wall-s per t-dagger.

    .venv/bin/python benchmarks/bench_threads.py --warm 3 --pairs 3
--warm T: the state after T t-dagger of this kernel from make_initial_state (seed 1), cached under $TMPDIR
(or --state-track / --state-window NPZ with x, v, omega, t). Writes benchmarks/results/threads.json. The runs must
take the same steps and end in the same state bit for bit (checked: the parallel passes leave the impacts serial).
"""
import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = (("serial", False, 1), ("parallel_1", True, 1), ("parallel_2", True, 2))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--warm", type=float, default=3.0)
    ap.add_argument("--pairs", type=int, default=3, help="rounds of the three configurations per scene")
    ap.add_argument("--track-tdagger", type=float, default=0.5)
    ap.add_argument("--window-tdagger", type=float, default=5.0)
    ap.add_argument("--state-track")
    ap.add_argument("--state-window")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "threads.json"))
    args = ap.parse_args(argv)
    import numba
    import numpy as np
    import reference_dem as rd
    from granseg.cases import load_case
    from granseg.engines.reference import sphere_arrays, window_geometry
    from granseg.geometry import track_scene, window_scene
    from granseg.initial import make_initial_state
    case = load_case(args.case)
    out = dict(command=" ".join([os.path.basename(sys.executable), *sys.argv]), case=case.name,
               warm_tdagger=args.warm, started=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               cores=os.cpu_count(), numba=numba.__version__, threading_layer=None, load_average_start=os.getloadavg(),
               scenes={})
    for kind, span in (("track", args.track_tdagger), ("window", args.window_tdagger)):
        scene = track_scene(case) if kind == "track" else window_scene(case)
        a = sphere_arrays(case, make_initial_state(case, scene, seed=1))
        if kind == "track":
            geo = rd.Track(straight=scene.L, Y=scene.Y, Z=scene.Z, d=scene.d, U=scene.U, Rc=scene.Rc,
                           chain_pitch=scene.chain_pitch, n_chain=scene.n_chain, stationary_xy=scene.stationary_xy,
                           stationary_s=scene.stationary_s)
        else:
            geo = rd.Window(**window_geometry(scene))
        given = getattr(args, f"state_{kind}")
        cache = Path(given) if given else \
            Path(tempfile.gettempdir()) / f"bench_threads_{case.name}_{kind}_s1_w{args.warm:g}.npz"
        if not cache.exists():
            pre = rd.simulate(a["x"], a["v"], a["omega"], a["radius"], a["mass"], a["species"], geo,
                              a["pair_impact"], a["wall_impact"], t_end=args.warm * case.time_scale)
            assert pre.ok, pre.message
            np.savez(cache, x=pre.x, v=pre.v, omega=pre.omega, t=pre.t)
        z = np.load(cache)
        x, v, w, t0 = z["x"], z["v"], z["omega"], float(z["t"])
        n = len(x)

        def once(par, nt, t_span):
            numba.set_num_threads(nt)
            c0, w0 = time.process_time(), time.perf_counter()
            res = rd.simulate(x, v, w, a["radius"], a["mass"], a["species"], geo, a["pair_impact"], a["wall_impact"],
                              t0=t0, t_end=t0 + t_span * case.time_scale, parallel=par)
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            assert res.ok, res.message
            td = (res.t - t0) / case.time_scale
            return res, dict(cpu_s=cpu, wall_s=wall, steps=res.stats["steps"],
                             cpu_per_sphere_per_tdagger=cpu / (n * td), wall_s_per_tdagger=wall / td,
                             load_average=os.getloadavg()[0])

        for _, par, nt in CONFIGS:   # compile / cache load
            once(par, nt, 1e-7 / case.time_scale)
        runs = {c[0]: [] for c in CONFIGS}
        ends = {}
        for k in range(args.pairs):
            order = CONFIGS[k % 3:] + CONFIGS[:k % 3]
            for name, par, nt in order:
                res, row = once(par, nt, span)
                runs[name].append(row)
                ends[name] = res
                print(kind, name, row, flush=True)
        ref = ends["serial"]
        identical = all(np.array_equal(r.x, ref.x) and np.array_equal(r.v, ref.v) and
                        np.array_equal(r.omega, ref.omega) and np.array_equal(r.tally, ref.tally)
                        for r in ends.values())
        med = {name: {q: statistics.median(r[q] for r in rs) for q in
                      ("cpu_s", "wall_s", "cpu_per_sphere_per_tdagger", "wall_s_per_tdagger")}
               for name, rs in runs.items()}
        wall_ratio = [p["wall_s"] / s["wall_s"] for p, s in zip(runs["parallel_2"], runs["serial"])]
        cpu_ratio = [p["cpu_s"] / s["cpu_s"] for p, s in zip(runs["parallel_2"], runs["serial"])]
        out["scenes"][kind] = dict(n_spheres=n, t_dagger=span, runs=runs, median=med, bit_identical=identical,
                                   median_wall_ratio_2threads_over_serial=statistics.median(wall_ratio),
                                   median_cpu_ratio_2threads_over_serial=statistics.median(cpu_ratio),
                                   projected_wall_min_tdagger250={name: 250 * m["wall_s_per_tdagger"] / 60
                                                                  for name, m in med.items()})
        print(kind, "median", med, "wall ratio 2 threads / serial", statistics.median(wall_ratio),
              "identical", identical, flush=True)
    try:
        out["threading_layer"] = numba.threading_layer()
    except ValueError:
        pass
    out["load_average_end"] = os.getloadavg()
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
