"""Throughput of an ensemble on the local Dask cluster: N single-threaded replicas of one window run on a
W-worker LocalCluster against the same N runs one after another (`benchmarks/bench_throughput.py` is the front
end).

Both sides go through the same path (granseg.ensemble.plan_ensemble -> granseg.execution.run_tasks), so they
pay the same cluster start and numba cache load; "one after another" is a 1-worker local cluster. Wall time is
end to end (cluster start to the last run finished). The compilation cache is warmed first by one short run in
each configuration, and the repeats are interleaved so a drift in the machine's load hits both alike. The load
average before and after is recorded: on a shared machine the figure is only as good as the machine was idle.
"""
from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

__all__ = ["throughput"]


def _timed(case, n_runs, t_dagger, workers, out, n_periods=None, seed=12345, knobs=None):
    """Run one ensemble of `n_runs` replicas into the new folder `out` on a `workers`-worker local cluster;
    returns dict wall_s (end to end), run_wall_s (each run's own wall time), statuses."""
    from ..ensemble import plan_ensemble
    from ..execution import Execution, run_tasks
    # by default the output (frames and VTK) of a user's run: writing it is part of a run's cost. The reference
    # DEM writes it in a second thread, so a run is single-threaded only with vtk=false (knobs)
    _, tasks = plan_ensemble(case, "reference", n_runs, "window", t_dagger=t_dagger, out=out, seed=seed,
                             n_periods=n_periods, knobs=knobs, command=["granseg-bench-throughput"])
    t0 = time.perf_counter()
    outcomes = run_tasks(tasks, Execution(workers=workers), progress=False)
    wall = time.perf_counter() - t0
    statuses = [o.status for o in outcomes]
    if any(s != "complete" for s in statuses):
        bad = next(o for o in outcomes if o.status != "complete")
        raise RuntimeError(f"throughput run {bad.path} {bad.status}: {bad.message}")
    return {"wall_s": wall, "run_wall_s": [o.wall_s for o in outcomes], "statuses": statuses}


def throughput(case, t_dagger, n_runs=4, workers=2, repeats=3, n_periods=None, warm_t_dagger=2.0, progress=None,
               knobs=None):
    """Median end-to-end wall time of `n_runs` replicas (t-dagger `t_dagger` each, the reference DEM on the
    window, engine settings `knobs`) on `workers` local worker processes and on one, over `repeats` interleaved
    repeats; ratio = sequential / parallel (ideal: min(workers, n_runs)).

    Returns dict: case, n_runs, workers, t_dagger, repeats, cpu_count, load_average_start/_end (1, 5, 15 min),
    time, samples {sequential: [...], parallel: [...]} (each: wall_s, run_wall_s), median_wall_s {sequential,
    parallel}, median_run_wall_s {sequential, parallel} (a single run's wall time, median over runs and repeats:
    parallel runs slow each other through shared memory bandwidth and any other load), speedup."""
    say = progress or (lambda m: None)
    load0 = os.getloadavg()
    samples = {"sequential": [], "parallel": []}
    with tempfile.TemporaryDirectory(prefix="granseg-throughput-") as tmp:
        tmp = Path(tmp)
        for w in (1, workers):      # warm the compilation cache (on disk) and each configuration once
            _timed(case, w, warm_t_dagger, w, tmp / f"warm-{w}", n_periods, knobs=knobs)
        say(f"cache warm; {repeats} repeats of {n_runs} runs of t-dagger {t_dagger:g}")
        for rep in range(repeats):
            for kind, w in (("sequential", 1), ("parallel", workers)):
                r = _timed(case, n_runs, t_dagger, w, tmp / f"{kind}-{rep}", n_periods, knobs=knobs)
                samples[kind].append(r)
                say(f"repeat {rep + 1}/{repeats} {kind:10s} ({w} worker{'s' if w > 1 else ''}): "
                    f"{r['wall_s']:7.1f} s for {n_runs} runs (one run: "
                    f"{statistics.median(r['run_wall_s']):.1f} s), load {os.getloadavg()[0]:.2f}")
    med = {k: statistics.median(s["wall_s"] for s in v) for k, v in samples.items()}
    med_run = {k: statistics.median(x for s in v for x in s["run_wall_s"]) for k, v in samples.items()}
    return {"case": case.name, "engine": "reference", "scene": "window", "knobs": dict(knobs or {}),
            "n_runs": n_runs, "workers": workers,
            "t_dagger": t_dagger, "n_periods": n_periods, "repeats": repeats, "cpu_count": os.cpu_count(),
            "load_average_start": load0, "load_average_end": os.getloadavg(),
            "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "samples": samples,
            "median_wall_s": med, "median_run_wall_s": med_run,
            "speedup": med["sequential"] / med["parallel"]}
