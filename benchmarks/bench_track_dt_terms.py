"""Which term sets the reference DEM's time step on the whole track: the pair term max |v_i - v_j| over the Verlet
pairs against the wall terms of track.track_bound (chain side on the straights, chain side in the curves and near
the joins with and without its turn term (U / Rc) span, outer side, side walls), at one state.

    .venv/bin/python benchmarks/bench_track_dt_terms.py --warm 3        # Test II, after 3 t-dagger from seed 1
The state is make_initial_state (seed) run --warm t-dagger by this checkout's kernel (reuses the cache of
bench_kernel_ab.py --warm when given its file with --state). dt = overlap_tolerance r_small / (largest term).
Writes benchmarks/results/track_dt_terms_<case>.json.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--warm", type=float, default=3.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--state", default=None, help="npz with x, v, omega, t (e.g. bench_kernel_ab.py's cache)")
    args = ap.parse_args(argv)
    import reference_dem as rd
    from reference_dem.grid import build_pairs
    from reference_dem.track import track_bound
    from granseg.cases import load_case
    from granseg.engines.reference import sphere_arrays
    from granseg.geometry import track_scene
    from granseg.initial import make_initial_state
    case = load_case(args.case)
    scene = track_scene(case)
    a = sphere_arrays(case, make_initial_state(case, scene, seed=args.seed))
    g = rd.Track(straight=scene.L, Y=scene.Y, Z=scene.Z, d=scene.d, U=scene.U, Rc=scene.Rc,
                 chain_pitch=scene.chain_pitch, n_chain=scene.n_chain, stationary_xy=scene.stationary_xy,
                 stationary_s=scene.stationary_s)
    if args.state:
        z = np.load(args.state)
        x, v, t = z["x"], z["v"], float(z["t"])
    else:
        res = rd.simulate(a["x"], a["v"], a["omega"], a["radius"], a["mass"], a["species"], g, a["pair_impact"],
                          a["wall_impact"], t_end=args.warm * case.time_scale)
        assert res.ok, res.message
        x, v, t = res.x, res.v, res.t
    r = a["radius"]
    skin = float(r.min())          # the default skin, 1.0 r_small
    pairs, n = build_pairs(x, r, g.lo, g.L, g.periodic, skin, np.empty((8 * len(x), 2), np.int32))
    p = pairs[:n]
    gp = np.sqrt(((v[p[:, 0]] - v[p[:, 1]]) ** 2).sum(1))
    Ls, Rc, Ro, rod, U = scene.L, g.Rc, g.Ro, 0.5 * scene.d, scene.U
    dx = x[:, 0] - np.clip(x[:, 0], 0, Ls)
    rho = np.hypot(dx, x[:, 1])
    ex, ey = dx / rho, x[:, 1] / rho
    reach = r + rod + skin
    chain = rho - Rc < reach
    q = np.hypot(v[:, 0] + U * ey, v[:, 1] - U * ex)
    span = 2 * (rod + r) + skin
    turn = (x[:, 0] < span) | (x[:, 0] > Ls - span)
    outer = Ro - rho < reach
    side = 0.5 * scene.Z - np.abs(x[:, 2]) < r + skin
    out = dict(case=case.name, state=f"t-dagger {t / case.time_scale:.3g} from make_initial_state seed {args.seed}",
               n_spheres=len(x), n_pairs=int(n), U=U, started=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               pair_max=float(gp.max()), pair_q999=float(np.quantile(gp, 0.999)), pair_median=float(np.median(gp)),
               chain_straight_max=float(q[chain & ~turn].max()),
               chain_curve_max_without_turn_term=float(q[chain & turn].max()),
               turn_term_max=float((U / Rc * span).max()), outer_max=float(np.hypot(v[outer, 0], v[outer, 1]).max()),
               side_max=float(np.abs(v[side, 2]).max()), track_bound=float(track_bound(x, v, r, g.kernel_arrays(
                   float(r.max()))[0], skin)), vmax=float(np.sqrt((v ** 2).sum(1)).max()))
    for k, val in out.items():
        print(f"{k:36s} {val}")
    path = Path(__file__).parent / "results" / f"track_dt_terms_{case.name}.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
