"""Cost against number of spheres: the periodic window 2..32 common rod periods (1x..16x the shortest the reference DEM accepts), per engine, exponent fitted.

Each point is a real `granseg.runner.run` of the window with n_periods common rod periods (Lx = n x lcm of the
two rod pitches; the default window is 4 periods), all frames/VTK output kept minimal, for a fixed t-dagger per
engine. Cost = wall seconds per unit t-dagger, from the runner's wall time (start-up included) and, where the
engine reports it, from its time-stepping loop alone (LIGGGHTS `Loop time`, the reference DEM's kernel time).
The exponent a of cost ~ N^a is a least-squares fit in log-log over the points (a = 1: O(N), as a cell/Verlet
list promises; start-up costs pull a below 1 for small N).

`track_rank_point` measures the LIGGGHTS full track instead, one short run per MPI rank count (the parallel
speed-up of the scene the experiments need).
"""
from __future__ import annotations

import math
import re
import time

import numpy as np

from ..errors import GransegError

__all__ = ["DEFAULT_PERIODS", "DEFAULT_TDAGGER", "scale_point", "fit_exponent", "scale_sweep", "plot_scale",
           "parse_loop_times", "track_rank_point", "track_ranks"]

DEFAULT_PERIODS = (2, 4, 8, 16, 32)
#: simulated t-dagger per engine: enough steps that the loop dominates, short enough for the 16x window
DEFAULT_TDAGGER = {"reference": 1.0, "liggghts": 0.05, "yade": 0.02}


def scale_point(case, engine, n_periods, t_dagger, out, seed=12345, np_ranks=None):
    """One window run; returns dict(engine, n_periods, Lx, n_spheres, t_dagger, wall_s, loop_s, wall_per_tdagger,
    loop_per_tdagger, particle_steps_per_s, ranks)."""
    from ..runner import run
    from .metrics import output_knobs, run_stats
    knobs = output_knobs(engine, case, t_dagger, 1)
    if np_ranks:
        knobs["np"] = int(np_ranks)
    t0 = time.perf_counter()
    rd = run(case, engine, "window", t_dagger, out, knobs=knobs, seed=seed, n_periods=n_periods, overwrite=True,
             progress=False)
    wall = float(rd.record.get("stats", {}).get("wall_time_s") or time.perf_counter() - t0)
    st = rd.record.get("stats", {})
    stats = run_stats(rd)
    loop = stats.engine_wall_s
    n = int(stats.n_spheres or rd.frame(0).x.shape[0])
    return dict(engine=engine, n_periods=n_periods, Lx=float(rd.scene.Lx), n_spheres=n, t_dagger=t_dagger,
                wall_s=wall, loop_s=float(loop) if loop else float("nan"), wall_per_tdagger=wall / t_dagger,
                loop_per_tdagger=float(loop) / t_dagger if loop else float("nan"),
                particle_steps_per_s=st.get("particle_steps_per_s"), ranks=int(np_ranks or 1))


def fit_exponent(n, cost):
    """Least-squares a, c of log cost = a log n + log c over finite positive points; (nan, nan) if < 2."""
    n, cost = np.asarray(n, float), np.asarray(cost, float)
    ok = np.isfinite(n) & np.isfinite(cost) & (n > 0) & (cost > 0)
    if ok.sum() < 2:
        return float("nan"), float("nan")
    a, b = np.polyfit(np.log(n[ok]), np.log(cost[ok]), 1)
    return float(a), float(math.exp(b))


def scale_sweep(case, engines, out_dir, periods=DEFAULT_PERIODS, t_dagger=None, progress=None, np_ranks=None):
    """scale_point for every engine x n_periods; returns (rows, fits) with fits[engine] = dict(exponent_wall,
    exponent_loop)."""
    from pathlib import Path
    rows, fits = [], {}
    for eng in engines:
        td = (t_dagger or {}).get(eng, DEFAULT_TDAGGER.get(eng))
        if td is None:
            raise GransegError(f"bench scale: no default t-dagger for engine '{eng}'")
        er = []
        for n in periods:
            if progress:
                progress(f"{eng}: {n} periods, t+ = {td}")
            er.append(scale_point(case, eng, n, td, Path(out_dir) / f"{eng}_{n}", np_ranks=np_ranks))
        rows += er
        fits[eng] = dict(exponent_wall=fit_exponent([r["n_spheres"] for r in er], [r["wall_s"] for r in er])[0],
                         exponent_loop=fit_exponent([r["n_spheres"] for r in er], [r["loop_s"] for r in er])[0])
    return rows, fits


def plot_scale(rows, fits, path):
    """Log-log chart of wall seconds per unit t-dagger against N, one line per engine with its fitted exponents
    (PNG at `path`)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for eng in dict.fromkeys(r["engine"] for r in rows):
        er = [r for r in rows if r["engine"] == eng]
        ax.loglog([r["n_spheres"] for r in er], [r["wall_per_tdagger"] for r in er], "o-",
                  label=f"{eng} (wall, a = {fits[eng]['exponent_wall']:.2f}; loop a = {fits[eng]['exponent_loop']:.2f})")
    ax.set_xlabel("number of spheres N (window 2..32 rod periods)")
    ax.set_ylabel("wall seconds per unit t-dagger")
    ax.legend(fontsize=7)
    ax.set_title("Test II window: cost vs N (2-core shared VM)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


_LOOP_RE = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")


def parse_loop_times(screen_text):
    """[(loop wall s, procs, steps, atoms)] of every `Loop time of X on P procs for S steps with N atoms` line."""
    return [(float(a), int(b), int(c), int(d)) for a, b, c, d in _LOOP_RE.findall(screen_text)]


def track_rank_point(case, scene, state, params, np_ranks, out, warmup_steps=50, steps=500):
    """One short LIGGGHTS full-track run on np_ranks MPI ranks; returns a dict of measured cost figures.

    The production deck (`render_track_deck`, the processors grid the adapter picks for --np, default chain of
    frozen sphere columns) is rendered for one pitch cycle; its single `run <steps_per_pitch>` is replaced by
    `run warmup_steps` (set-up, first neighbour lists, load balance) and `run steps`, which is timed. Both stay
    inside the first pitch, where the chain's moves are exactly those of a full run. Figures: LIGGGHTS' own loop
    wall time of the timed run [s], ms per step, grain-steps per wall second (grains only, the frozen chain atoms
    excluded; `atoms` counts both), and the process wall time [s] (start-up and set-up included).
    """
    from pathlib import Path
    from ..engines import liggghts_track as lt
    from ..engines.liggghts_io import processors_grid, run_liggghts
    from ..geometry.chain import chain_loop
    out = Path(out)
    loop = chain_loop(case, scene)
    knobs = {"duration_s": loop.tau, "vtk": False, "output_interval": loop.tau, "chain_dump_interval": loop.tau,
             "dump_dir": str(out / "dump")}
    if np_ranks > 1:
        knobs["processors"] = list(processors_grid(np_ranks, (2 * case.cell.L, case.cell.L, case.cell.Z),
                                                   prefer=(0, 1, 2)))
    deck = Path(lt.render_track_deck(case, scene, state, params, knobs, out / "input"))
    info = lt.track_deck_info(out / "input")
    text = deck.read_text()
    line = f"run {info['steps_per_pitch']} post no"
    if text.count(line) != 1 or not 0 < warmup_steps + steps <= info["steps_per_pitch"]:
        raise GransegError(f"bench track ranks: deck has {text.count(line)} '{line}' lines (expected 1) or "
                           f"warmup+steps > {info['steps_per_pitch']} steps per pitch; fix: fewer steps")
    bench = deck.with_name("bench_" + deck.name)
    bench.write_text(text.replace(line, f"run {int(warmup_steps)} post no\nrun {int(steps)} post no"))
    t0 = time.perf_counter()
    run_liggghts(bench, out / "input", out / "screen.txt", out / "log.lammps", np_ranks=np_ranks)
    wall = time.perf_counter() - t0
    loops = parse_loop_times((out / "screen.txt").read_text())
    if len(loops) < 2 or loops[-1][2] != steps:
        raise GransegError(f"bench track ranks: expected two 'Loop time' lines, the last for {steps} steps, in "
                           f"{out / 'screen.txt'}; found {loops}")
    t_loop, procs, n_steps, atoms = loops[-1]
    n = int(info["n_grains"])
    return dict(np=int(np_ranks), procs=procs, processors=knobs.get("processors"), n_grains=n, atoms=atoms,
                dt=float(info["dt"]), warmup_steps=int(warmup_steps), steps=n_steps, loop_s=t_loop,
                ms_per_step=1e3 * t_loop / n_steps, grain_steps_per_s=n * n_steps / t_loop, process_wall_s=wall,
                warmup_loop_s=loops[-2][0])


def track_ranks(case, ranks, work_dir, repeats=2, warmup_steps=50, steps=500, seed=10007, progress=None):
    """LIGGGHTS full track (bed of make_initial_state with `seed`, default contacts) on each rank count in
    `ranks`, interleaved repeats (1, 2, 1, 2, ...) so every count sees the same machine load; returns
    (rows: track_rank_point dicts with repeat and load_avg_1min, summary: median grain-steps/s per rank count and
    the speed-up against the first)."""
    import os
    import statistics
    from pathlib import Path
    from ..engines.hooke import hooke_parameters
    from ..geometry import track_scene
    from ..initial import make_initial_state
    scene = track_scene(case)
    state = make_initial_state(case, scene, seed=seed)
    params = hooke_parameters(case, None)
    rows = []
    for rep in range(repeats):
        for n in ranks:
            if progress:
                progress(f"LIGGGHTS track, {n} rank(s), repeat {rep + 1}: {warmup_steps} + {steps} steps")
            r = track_rank_point(case, scene, state, params, n, Path(work_dir) / f"track_np{n}_r{rep}",
                                 warmup_steps=warmup_steps, steps=steps)
            r.update(repeat=rep + 1, load_avg_1min=os.getloadavg()[0])
            rows.append(r)
            if progress:
                progress(f"  {r['ms_per_step']:.3f} ms/step, {r['grain_steps_per_s']:.4g} grain-steps/s, "
                         f"process {r['process_wall_s']:.1f} s, load {r['load_avg_1min']:.2f}")
    med = {n: statistics.median(r["grain_steps_per_s"] for r in rows if r["np"] == n) for n in ranks}
    summary = dict(median_grain_steps_per_s={str(n): v for n, v in med.items()},
                   speedup_vs_1={str(n): med[n] / med[ranks[0]] for n in ranks})
    return rows, summary
