"""The moving chain of the full race track in LIGGGHTS, design by design, on the real case
(`benchmarks/bench_track_chain.py` is the front end).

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
"""
from __future__ import annotations

import math
import os
import platform
import re
import resource
import shutil
import time
from pathlib import Path

import numpy as np

from ..engines import liggghts_track as lt
from ..engines.liggghts_io import read_dump, run_liggghts
from ..geometry.chain import chain_loop, sphere_column_ridge

__all__ = ["run_design", "info_spacing", "chain_designs"]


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


def chain_designs(case, designs, spacings, pitches=2, np_ranks=1, work="/tmp/granseg_bench_track", nu=None,
                  steps_per_contact=None, previous=None, progress=None):
    """run_design for every design (spheres: every spacing [rod diameters]) on the track bed of `case` (seed
    10007; nu: (nu_A, nu_B), default the case's cell means); previous: an earlier result of this function whose
    runs are kept (repeats: ratios use the mean static cost). Returns the JSON-able result (loop geometry, runs
    with cost ratios to the static chain). Raises GransegError when `previous` is of another case or rank count."""
    from ..engines.hooke import hooke_parameters
    from ..engines.liggghts_io import liggghts_version
    from ..errors import GransegError
    from ..geometry import track_scene
    from ..initial import make_initial_state
    if previous is not None and (previous.get("case") != case.name or previous.get("np") != np_ranks):
        raise GransegError("the earlier result holds runs of another case or rank count; drop --append")
    scene = track_scene(case)
    state = make_initial_state(case, scene, seed=10007, nu=nu)
    params = hooke_parameters(case, {"steps_per_contact": steps_per_contact} if steps_per_contact else None)
    loop = chain_loop(case, scene)
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    runs = []
    for design in designs:
        for sp in (spacings if design == "spheres" else [0.25]):
            if progress:
                progress(f"running {design} (spacing {sp:g} d) for {pitches} pitches ...")
            r = run_design(case, scene, state, params, design, sp, pitches, np_ranks, work)
            runs.append(r)
            if progress:
                progress(f"  {r['cpu_per_step_ms']:.3f} ms CPU/step, {r['loop_wall_per_step_ms']:.3f} ms wall/step, "
                         f"overhead {r['overhead_wall_per_pitch_s']:.2f} s/pitch, lost {r['grains_lost']}")
    if previous is not None:
        runs = previous["runs"] + runs
    base = [r for r in runs if r["design"] == "static"]
    if base:
        b_cpu = float(np.mean([r["cpu_per_step_ms"] for r in base]))
        b_wall = float(np.mean([r["loop_wall_per_step_ms"] for r in base]))
        b_over = float(np.mean([r["overhead_wall_per_pitch_s"] for r in base]))
        for r in runs:
            r["cost_ratio_cpu"] = r["cpu_per_step_ms"] / b_cpu
            r["cost_ratio_loop_wall"] = r["loop_wall_per_step_ms"] / b_wall
            r["extra_overhead_per_pitch_s"] = r["overhead_wall_per_pitch_s"] - b_over
    return {
        "benchmark": "track chain designs (benchmarks/bench_track_chain.py)",
        "case": case.name, "np": np_ranks, "liggghts": liggghts_version(), "machine": platform.node(),
        "cpu_count": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "loop": {"n_rods": loop.n_rods, "pitch_m": loop.pitch, "Rc_m": loop.Rc, "R_nominal_m": scene.R_inner,
                 "Rc_change_um": 1e6 * (loop.Rc - scene.R_inner), "tau_s": loop.tau,
                 "junction_bound_um": 1e6 * (0.5 * loop.pitch) ** 2 / (2 * loop.Rc)},
        "dt_contact_s": params.dt, "nu": list(nu) if nu else None, "runs": runs,
    }
