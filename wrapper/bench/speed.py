"""Speed of every engine on the same periodic window, measured in one invocation: same case, same initial state,
interleaved repeats, medians and ratios to the reference DEM (`benchmarks/bench_engines.py` is the front end).

Each engine runs for its own t-dagger (short for the soft-sphere engines, whose cost per t-dagger is ~100x higher);
figures are normalised per unit t-dagger and per particle-step (granseg.bench.metrics.engine_speed). Start-up
(JIT cache load, deck parsing, YADE import) is included in wall s per t-dagger and reported separately from the
engines' own loop rate.
"""
from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

__all__ = ["DURATIONS", "LOOP_RATE_KEYS", "engine_speeds"]

DURATIONS = {"reference": 10.0, "liggghts": 1.0, "yade": 0.5}   # t-dagger per repeat
LOOP_RATE_KEYS = ("particle_steps_per_s", "yade_particle_steps_per_s")  # each engine's own loop-only rate


def engine_speeds(case, engines, repeats=3, progress=None):
    """Interleaved repeats of a window run per engine (from one initial state, seed 12345), in a temporary folder.

    Returns dict: case, repeats, durations_tdagger, load_average_start, time, median {engine: wall_s_per_tdagger,
    particle_steps_per_s, loop_particle_steps_per_s, dt_mean_s, spheres}, samples {engine: [engine_speed dicts]}
    and, with the reference among the engines, ratio_to_reference."""
    from ..runner import run
    from .metrics import engine_speed
    samples = {e: [] for e in engines}
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(repeats):
            for e in engines:   # interleaved, so load drifts hit every engine alike
                # the same seed in every engine: the runner makes the same initial state for all
                rd = run(case, e, "window", t_dagger=DURATIONS[e], out=Path(tmp) / f"{e}-{rep}", progress=False)
                sp = engine_speed(rd)
                st = rd.record["stats"]
                sp["loop_particle_steps_per_s"] = next((st[k] for k in LOOP_RATE_KEYS if k in st), float("nan"))
                samples[e].append(sp)
                if progress:
                    progress(f"repeat {rep + 1}/{repeats} {e:9s} t+ {DURATIONS[e]:5.2f}: wall {sp['wall_s']:7.2f} s, "
                             f"{sp['wall_s_per_tdagger']:8.3f} s per t+, dt {sp['dt_mean_s']:.3g} s")
    med = {}
    for e, rows in samples.items():
        med[e] = {k: statistics.median(r[k] for r in rows)
                  for k in ("wall_s_per_tdagger", "particle_steps_per_s", "loop_particle_steps_per_s", "dt_mean_s")}
        med[e]["spheres"] = rows[0]["spheres"]
    ref = med.get("reference")
    result = {"case": case.name, "repeats": repeats, "durations_tdagger": {e: DURATIONS[e] for e in engines},
              "load_average_start": load, "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
              "median": med, "samples": samples}
    if ref:
        result["ratio_to_reference"] = {
            e: {"wall_s_per_tdagger": m["wall_s_per_tdagger"] / ref["wall_s_per_tdagger"],
                "reference_particle_steps_per_s_over_engine": ref["particle_steps_per_s"] / m["particle_steps_per_s"],
                "dt_ratio_reference_over_engine": ref["dt_mean_s"] / m["dt_mean_s"]}
            for e, m in med.items() if e != "reference"}
    return result
