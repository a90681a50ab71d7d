"""Benchmark: the moving chain of the full race track in LIGGGHTS, design by design, on the real case.

For each chain design (a static STL chain as the cost baseline, frozen-sphere columns at several spacings, STL
section meshes re-placed every pitch) it renders the production deck for the full Test II (or Test I) bed
(`granseg.initial.make_initial_state`, default contact parameters and time step), runs a few pitch times serially
and records

* cost: CPU seconds and wall seconds per step (LIGGGHTS "Loop time" summed over the pitch runs, plus the whole
  process), the ratio to the static chain, particle-steps per second, and the per-pitch overhead (set-up and
  renewal: process wall time outside the step loops) relative to the static chain;
* geometric error of the chain: dumped rod positions (spheres: the mid-depth sphere of every rod; sections: every
  triangle) against the exact path at quarter-pitch intervals, before and after renewals; the ridges of the sphere
  columns (grain-centre dip and normal tilt, `sphere_column_ridge`).

Usage:  python benchmarks/bench_track_chain.py [--case test-II] [--pitches 2] [--designs static,spheres,sections]
                                               [--spacings 0.25,0.5] [--np 1]
Writes benchmarks/results/track_chain.json (and prints a table). Takes ~3 min CPU per design and pitch pair on
one core of the 2-core project machine; run it alone.
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import re
import resource
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from granseg.cases import load_case
from granseg.engines.hooke import hooke_parameters
from granseg.engines import liggghts_track as lt
from granseg.engines.liggghts_io import liggghts_version, read_dump, run_liggghts
from granseg.geometry.chain import chain_loop, sphere_column_ridge
from granseg.geometry import track_scene
from granseg.initial import make_initial_state

RESULTS = Path(__file__).resolve().parent / "results"


def _cpu_children():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_design(case, scene, state, params, design, spacing, pitches, np_ranks, work):
    """Render and run one design; returns a dict of cost and geometric-error figures."""
    loop = chain_loop(case, scene)
    knobs = {"chain": design, "sphere_spacing": spacing, "duration_s": pitches * loop.tau, "vtk": False,
             "output_interval": loop.tau, "chain_dump_interval": 0.25 * loop.tau}
    if np_ranks > 1:
        knobs["processors"] = "2 1 1" if np_ranks == 2 else None
    out = work / (design if design != "spheres" else f"spheres_{spacing:g}")
    if out.exists():
        shutil.rmtree(out)
    deck = lt.render_track_deck(case, scene, state, params, knobs, out / "input")
    info = lt.track_deck_info(out / "input")
    cpu0, w0 = _cpu_children(), time.perf_counter()
    run_liggghts(deck, out / "input", out / "screen.txt", out / "log.lammps", np_ranks=np_ranks)
    wall, cpu = time.perf_counter() - w0, _cpu_children() - cpu0
    screen = (out / "screen.txt").read_text()
    loops = [float(v) for v in re.findall(r"Loop time of ([0-9.eE+-]+) on", screen)]
    steps = info["steps_per_pitch"] * info["n_cycles"]
    res = {"design": design, "sphere_spacing_d": spacing if design == "spheres" else None,
           "n_grains": info["n_grains"], "n_chain_atoms": info["n_chain_atoms"], "steps": steps,
           "steps_per_pitch": info["steps_per_pitch"], "dt": info["dt"], "pitches": info["n_cycles"],
           "wall_s": wall, "cpu_s": cpu, "loop_wall_s": sum(loops),
           "loop_wall_per_step_ms": 1e3 * sum(loops) / steps, "cpu_per_step_ms": 1e3 * cpu / steps,
           "overhead_wall_per_pitch_s": (wall - sum(loops)) / info["n_cycles"],
           "particle_steps_per_s_cpu": info["n_grains"] * steps / cpu}
    # geometric error against the exact path
    snaps = lt.chain_snapshots(out / "input")
    geo = []
    if design == "spheres":
        for t, xy in snaps:
            e = lt.rod_deviation(loop, xy, t)
            geo.append({"t_over_tau": t / loop.tau, "max_um": 1e6 * float(e.max()), "rms_um": 1e6 * float(
                np.sqrt(np.mean(e ** 2))), "rods_off_1um": int((e > 1e-6).sum()),
                "max_non_junction_um": 1e6 * float(np.sort(e)[-5]) if len(e) > 4 else 0.0})
        h, tilt = sphere_column_ridge(scene.d, info_spacing(info, scene), min(s.radius for s in case.species))
        res.update(ridge_um=1e6 * h, ridge_tilt_rad=tilt, sphere_dz_m=info_spacing(info, scene))
    elif design == "sections":
        per_rod = 2 * 8
        for t, tri in snaps:
            e = lt.mesh_deviation(scene, tri, t)
            geo.append({"t_over_tau": t / loop.tau, "max_um": 1e6 * float(e.max()),
                        "rms_um": 1e6 * float(np.sqrt(np.mean(e ** 2))),
                        "rods_off_1um": int(math.ceil((e > 2e-6).sum() / per_rod)),
                        "max_non_junction_um": 1e6 * float(np.sort(e)[-4 * per_rod - 1])})
    res["geometry"] = geo
    # no grain lost: the last grain dump holds every id
    last = sorted(Path(info["dump_dir"]).glob("grains_*.dump"), key=lambda p: int(re.findall(r"\d+", p.name)[-1]))
    step, cols = read_dump(last[-1])
    res["grains_at_end"] = int(len(cols["id"]))
    res["grains_lost"] = info["n_grains"] - res["grains_at_end"]
    return res


def info_spacing(info, scene):
    """Centre spacing [m] of the spheres of a rod column in a rendered deck."""
    return scene.Z / (info["spheres_per_rod"] - 1)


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
    case = load_case(a.case)
    scene = track_scene(case)
    nu = tuple(float(v) for v in a.nu.split(",")) if a.nu else None
    state = make_initial_state(case, scene, seed=10007, nu=nu)
    params = hooke_parameters(case, {"steps_per_contact": a.steps_per_contact} if a.steps_per_contact else None)
    loop = chain_loop(case, scene)
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    runs = []
    for design in a.designs.split(","):
        for sp in ([float(v) for v in a.spacings.split(",")] if design == "spheres" else [0.25]):
            print(f"running {design} (spacing {sp:g} d) for {a.pitches} pitches ...", flush=True)
            r = run_design(case, scene, state, params, design, sp, a.pitches, a.np, work)
            runs.append(r)
            print(f"  {r['cpu_per_step_ms']:.3f} ms CPU/step, {r['loop_wall_per_step_ms']:.3f} ms wall/step, "
                  f"overhead {r['overhead_wall_per_pitch_s']:.2f} s/pitch, lost {r['grains_lost']}", flush=True)
    if a.append and Path(a.out).exists():
        old = json.loads(Path(a.out).read_text())
        if old.get("case") != case.name or old.get("np") != a.np:
            raise SystemExit(f"{a.out} holds runs of another case or rank count; drop --append")
        runs = old["runs"] + runs
    base = [r for r in runs if r["design"] == "static"]
    if base:
        b_cpu = float(np.mean([r["cpu_per_step_ms"] for r in base]))
        b_wall = float(np.mean([r["loop_wall_per_step_ms"] for r in base]))
        b_over = float(np.mean([r["overhead_wall_per_pitch_s"] for r in base]))
        for r in runs:
            r["cost_ratio_cpu"] = r["cpu_per_step_ms"] / b_cpu
            r["cost_ratio_loop_wall"] = r["loop_wall_per_step_ms"] / b_wall
            r["extra_overhead_per_pitch_s"] = r["overhead_wall_per_pitch_s"] - b_over
    result = {
        "benchmark": "track chain designs (benchmarks/bench_track_chain.py)",
        "case": case.name, "np": a.np, "liggghts": liggghts_version(), "machine": platform.node(),
        "cpu_count": __import__("os").cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "loop": {"n_rods": loop.n_rods, "pitch_m": loop.pitch, "Rc_m": loop.Rc, "R_nominal_m": scene.R_inner,
                 "Rc_change_um": 1e6 * (loop.Rc - scene.R_inner), "tau_s": loop.tau,
                 "junction_bound_um": 1e6 * (0.5 * loop.pitch) ** 2 / (2 * loop.Rc)},
        "dt_contact_s": params.dt, "nu": list(nu) if nu else None, "runs": runs,
    }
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
