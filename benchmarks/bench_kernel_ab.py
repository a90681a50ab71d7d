"""A/B speed of the reference DEM kernel: this checkout's reference_dem against the one of an earlier commit, in the
same process, runs interleaved (A B A B ...) so that the shared machine's load hits both alike; medians.

    .venv/bin/python benchmarks/bench_kernel_ab.py --base a4cf86e          # Test II window, t+ = 3, 5 pairs
    .venv/bin/python benchmarks/bench_kernel_ab.py --base 83df451 --scene track --warm 10 --tdagger 0.5 --pairs 2
Writes benchmarks/results/kernel_ab.json (or --out): per-run CPU seconds and particle-steps per CPU second of
both, the median ratio new/base, whether the two runs took the same steps (same trajectory), and the overlaps.
--warm T starts both from the state after T t-dagger of the BASE kernel from the case's initial state (developing
flow rather than a cold start; cached under $TMPDIR, keyed by case, scene, seed and T).
"""
import argparse
import importlib
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def base_package(rev):
    """Import reference_dem as of git revision `rev` under the name reference_dem_base (from a temp folder)."""
    d = Path(tempfile.mkdtemp(prefix="refbase_"))
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "reference_dem"], check=True,
                         capture_output=True).stdout
    tp = d / "a.tar"
    tp.write_bytes(tar)
    with tarfile.open(tp) as t:
        t.extractall(d)
    (d / "reference_dem").rename(d / "reference_dem_base")
    sys.path.insert(0, str(d))
    return importlib.import_module("reference_dem_base")


def _threads():
    try:
        import numba
        return numba.get_num_threads()
    except Exception:      # noqa: BLE001 (reported as unknown)
        return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", required=True, help="git revision of the baseline kernel")
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--tdagger", type=float, default=3.0)
    ap.add_argument("--pairs", type=int, default=5)
    ap.add_argument("--scene", choices=("window", "track"), default="window")
    ap.add_argument("--warm", type=float, default=0.0, help="t-dagger of the base kernel run first (untimed)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "kernel_ab.json"))
    args = ap.parse_args(argv)
    import numpy as np
    import reference_dem as new
    from granseg.cases import load_case
    from granseg.engines.reference import sphere_arrays, window_geometry
    from granseg.geometry import track_scene, window_scene
    from granseg.initial import make_initial_state
    base = base_package(args.base)
    case = load_case(args.case)
    scene = track_scene(case) if args.scene == "track" else window_scene(case)
    a = sphere_arrays(case, make_initial_state(case, scene, seed=args.seed))

    def geometry(pkg):
        if scene.kind == "track":
            return pkg.Track(straight=scene.L, Y=scene.Y, Z=scene.Z, d=scene.d, U=scene.U, Rc=scene.Rc,
                             chain_pitch=scene.chain_pitch, n_chain=scene.n_chain, stationary_xy=scene.stationary_xy,
                             stationary_s=scene.stationary_s)
        return pkg.Window(**window_geometry(scene))

    t0 = 0.0
    if args.warm > 0:
        cache = Path(tempfile.gettempdir()) / f"kernel_ab_{case.name}_{args.scene}_s{args.seed}_w{args.warm:g}_{args.base}.npz"
        if cache.exists():
            z = np.load(cache)
            a["x"], a["v"], a["omega"], t0 = z["x"], z["v"], z["omega"], float(z["t"])
        else:
            pre = base.simulate(a["x"], a["v"], a["omega"], a["radius"], a["mass"], a["species"], geometry(base),
                                a["pair_impact"], a["wall_impact"], t_end=args.warm * case.time_scale)
            assert pre.ok, pre.message
            a["x"], a["v"], a["omega"], t0 = pre.x, pre.v, pre.omega, pre.t
            np.savez(cache, x=pre.x, v=pre.v, omega=pre.omega, t=pre.t)
    t_end = t0 + args.tdagger * case.time_scale

    def once(pkg, span=None):
        g = geometry(pkg)
        c0, w0 = time.process_time(), time.perf_counter()
        res = pkg.simulate(a["x"], a["v"], a["omega"], a["radius"], a["mass"], a["species"], g, a["pair_impact"],
                           a["wall_impact"], t0=t0, t_end=t_end if span is None else t0 + span)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        assert res.ok, res.message
        n = len(a["x"])
        return dict(cpu_s=cpu, wall_s=wall, steps=res.stats["steps"], collisions=res.stats["collisions"],
                    p_steps_per_cpu_s=res.stats["steps"] * n / cpu, dt_mean_s=res.stats["dt_mean"],
                    mean_overlap=res.stats["mean_overlap"], max_overlap=res.stats["max_overlap"],
                    list_rebuilds=res.stats["list_rebuilds"],
                    cpu_per_sphere_per_tdagger=cpu / (n * (res.t - t0) / case.time_scale))

    once(base, 1e-7), once(new, 1e-7)     # warm-up: numba compile / cache load
    runs = {"base": [], "new": []}
    for k in range(args.pairs):
        for name, pkg in (("base", base), ("new", new)) if k % 2 == 0 else (("new", new), ("base", base)):
            runs[name].append(once(pkg))
            print(name, runs[name][-1], flush=True)
    med = {n: statistics.median(r["cpu_s"] for r in rs) for n, rs in runs.items()}
    ratios = [n["cpu_s"] / b["cpu_s"] for n, b in zip(runs["new"], runs["base"])]
    out = dict(command=" ".join([os.path.basename(sys.executable), *sys.argv]), base=args.base, case=case.name,
               scene=args.scene, warm_tdagger=args.warm, t_dagger=args.tdagger, n_spheres=len(a["x"]), threads=_threads(), started=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               load_average=os.getloadavg(), runs=runs, median_cpu_s=med,
               median_ratio_new_over_base=statistics.median(ratios),
               same_steps=runs["new"][0]["steps"] == runs["base"][0]["steps"])
    print(f"median CPU s: base {med['base']:.3f}, new {med['new']:.3f}; median pairwise ratio new/base "
          f"{out['median_ratio_new_over_base']:.4f}; same steps: {out['same_steps']}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
