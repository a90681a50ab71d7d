"""How fast the initial-state generator reaches the target solid fractions (granseg.initial).

For each built-in case: the periodic window (default length, and 16 periods for the scaling studies) at the
fully developed fractions (Fig 6) and the full race track at the cell means (Table 2). Prints a table and writes
benchmarks/results/initial_state.json. Times are wall-clock seconds on this machine (numba kernels compiled and
cached by a warm-up call first); `load` is the 1-minute load average, since the machine is shared.

    .venv/bin/python benchmarks/initial_state.py
"""
import json
import os
import platform
import time
from pathlib import Path

from granseg.cases import load_case
from granseg.geometry import track_scene, window_scene
from granseg.initial import clearances, make_initial_state

OUT = Path(__file__).resolve().parent / "results" / "initial_state.json"


def main():
    rows = []
    warm = load_case("test-II")
    make_initial_state(warm, window_scene(warm, n_periods=1), seed=1)     # compile / load the numba cache
    for name in ("test-I", "test-II"):
        case = load_case(name)
        for label, scene in (("window", window_scene(case)), ("window x16", window_scene(case, n_periods=16)),
                             ("track", track_scene(case))):
            t0 = time.perf_counter()
            st = make_initial_state(case, scene, seed=12345)
            dt = time.perf_counter() - t0
            cl = clearances(st, scene)
            m = st.meta
            row = {"case": name, "scene": label, "n_spheres": st.n, "seconds": round(dt, 3), "sweeps": m["sweeps"],
                   "nu_target": m["nu_target"], "nu_achieved": m["nu_achieved"], "nu_total": m["nu_total"],
                   "nu_free_volume": m["nu_free_volume"], "min_clearance_m": min(cl.values()),
                   "load_1min": os.getloadavg()[0]}
            rows.append(row)
            print(f"{name:8s} {label:11s} N = {st.n:6d}  {dt:7.2f} s  {m['sweeps']:5d} sweeps  "
                  f"nu = {m['nu_achieved'][0]:.4f} + {m['nu_achieved'][1]:.4f} = {m['nu_total']:.4f} "
                  f"(target {sum(m['nu_target']):.4f}; free-volume basis {sum(m['nu_free_volume']):.4f})  "
                  f"min clearance {min(cl.values()) * 1e6:.1f} um  load {row['load_1min']:.1f}")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                               "rows": rows}, indent=1))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
