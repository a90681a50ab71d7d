"""The flight's start (section 4): the pull-up compacts the bed with the chain at rest, then the motor starts at the
onset of reduced gravity. `settle_runs` makes, per replica, the two runs of that sequence in the periodic window:

1. pull-up: LIGGGHTS (soft spheres: a bed pressed at ~18 m/s^2 is jammed, which hard spheres cannot hold), chain
   at rest (`window_chain = static`), constant g = the parabola's pull (pull_mag along pull_dir), for `pull_tdagger`
   t-dagger (time scale Y/U of the case, although the chain does not move);
2. settle: from the pull-up's last frame, the chain moving at U and the parabola's reduced-gravity part (the history
   from its onset t_on on: `[gravity] start = t_on`), for `t_dagger`, in `engine`: "reference" (the hard-sphere
   DEM; the soft overlaps of the compacted bed are relaxed first, recorded) or "liggghts" (the same soft engine
   throughout, no relaxation).

Replica k uses seed + k for the initial fill and the fluctuations' seed. The settling analysis reads the settle runs
(`granseg settling RUN...`). Lengths in metres, times in seconds unless t-dagger.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .errors import GransegError

#: pull-up duration in t-dagger: the bed falls across the gap Y at ~18 m/s^2 in sqrt(2 Y / g) = 57 ms (Test II,
#: t-dagger 1.8) and comes to rest within a few of these
PULL_TDAGGER = 5.0


def _parabola_spec(case):
    """The case's parabola parameters (defaults when the case has none); a case with another model is refused."""
    spec = dict(case.gravity_spec) if case.gravity_spec else {"model": "parabola"}
    if spec.get("model") != "parabola":
        raise GransegError(f"case {case.name}: [gravity] model is '{spec.get('model')}', the settle needs the "
                           "parabola (pull-up, then reduced gravity); fix: set [gravity] model = \"parabola\" or "
                           "leave [gravity] out (the default parabola)")
    if spec.get("start"):
        raise GransegError(f"case {case.name}: [gravity] start is set; the settle starts the pull-up at 0 and the "
                           "chain at the onset itself; fix: remove [gravity] start")
    return spec


def pull_case(case, seed):
    """The case under the parabola's pull alone: constant g = pull_mag x pull_dir (normalised) [m/s^2]."""
    from .cases.gravity import from_case_dict
    spec = dict(_parabola_spec(case), seed=int(seed))
    p = from_case_dict(spec).params
    d = np.asarray(p["pull_dir"], float)
    g = (p["pull_mag"] * d / np.linalg.norm(d)).tolist()
    return dataclasses.replace(case, gravity_spec={"model": "constant", "g": g}), p


def reduced_case(case, seed):
    """The case from the onset of reduced gravity on: the parabola with fluctuation seed `seed`, start = t_on."""
    from .cases.gravity import check_case_dict, from_case_dict
    spec = dict(_parabola_spec(case), seed=int(seed))
    t_on = from_case_dict(spec).params["t_on"]
    spec = check_case_dict(dict(spec, start=t_on))
    return dataclasses.replace(case, gravity_spec=spec), t_on


def handover(run, scene, relax=True):
    """The state of the pull-up run `run` (RunDir) at its last frame, in the window `scene`, as the settle's
    initial state: positions, velocities, spins, ids as they are; relax=True removes the soft overlaps first
    (granseg.initial.relax_overlaps, for the hard-sphere engine). Returns (State, info dict)."""
    from .initial import DEFAULT_GAP, State, overlaps, relax_overlaps
    fr = run.frame(-1)
    x = np.array(fr.x, float)
    r = np.asarray(fr.radius, float)
    before = overlaps(scene, x, r)
    info = {"pull_run": str(run.path), "t_pull_s": float(fr.t), "overlaps_before": before,
            "speed_max_m_s": float(np.max(np.linalg.norm(fr.v, axis=1))),
            "speed_rms_m_s": float(np.sqrt(np.mean(np.sum(np.asarray(fr.v) ** 2, axis=1))))}
    if relax:
        x0 = x.copy()
        sweeps, worst = relax_overlaps(scene, x, r, gap=DEFAULT_GAP)
        d = x - x0
        d[:, 0] -= scene.Lx * np.round(d[:, 0] / scene.Lx)
        moved = np.linalg.norm(d, axis=1)
        info["relaxation"] = {"sweeps": int(sweeps), "largest_residual_overlap_m": float(worst),
                              "largest_move_m": float(moved.max()), "rms_move_m": float(np.sqrt(np.mean(moved ** 2))),
                              "gap_m": float(DEFAULT_GAP * r.min())}
    state = State(x=x, v=np.array(fr.v, float), omega=np.array(fr.omega, float),
                  species=np.asarray(fr.species, np.int8), radius=r, id=np.asarray(fr.id, np.int64),
                  meta={"scene": "window", "method": "the pull-up's last frame (granseg.settle.handover)",
                        "handover": info})
    return state, info


def settle_runs(case, out, engine="reference", replicas=1, t_dagger=None, pull_tdagger=PULL_TDAGGER, seed=12345,
                knobs=None, pull_knobs=None, progress=True, reuse=True):
    """Per replica k (seed + k): the pull-up in LIGGGHTS, then the settle in `engine` from its last frame (module
    doc). Runs go to out/replicaK/pullup and out/replicaK/settle (finished identical runs are reused).
    t_dagger: settle duration (default the case's Table 2 t-dagger); knobs / pull_knobs: settings of the settle and
    of the pull-up run. Returns a list of dicts (replica, seed, pull run, settle run, handover info, t_on)."""
    from .geometry import window_scene
    from .runner import run
    if engine not in ("reference", "liggghts"):
        raise GransegError(f"--engine {engine}: the settle runs in 'reference' (after a LIGGGHTS pull-up) or "
                           "'liggghts' (throughout); fix: --engine reference or --engine liggghts")
    if int(replicas) < 1:
        raise GransegError(f"--replicas = {replicas}: must be >= 1; fix: e.g. --replicas 4")
    _parabola_spec(case)          # refuse a wrong [gravity] before any run starts
    t_dagger = float(case.t_dagger if t_dagger is None else t_dagger)
    out = Path(out)
    scene = window_scene(case)
    results = []
    for k in range(int(replicas)):
        s = int(seed) + k
        pc, params = pull_case(case, s)
        pk = dict({"window_chain": "static", "vtk": False}, **(pull_knobs or {}))
        rd_pull = run(pc, "liggghts", "window", t_dagger=pull_tdagger, out=out / f"replica{k}" / "pullup", seed=s,
                      knobs=pk, progress=progress, reuse=reuse,
                      record_extra={"settle": {"phase": "pull-up", "replica": k, "gravity_pull_m_s2": pc.gravity_spec["g"]}})
        state, info = handover(rd_pull, scene, relax=engine == "reference")
        rc, t_on = reduced_case(case, s)
        rd = run(rc, engine, "window", t_dagger=t_dagger, out=out / f"replica{k}" / "settle", seed=s, state=state,
                 knobs=dict(knobs or {}), progress=progress, reuse=reuse,
                 record_extra={"settle": {"phase": "settle", "replica": k, "t_on_s": t_on, "handover": info}})
        results.append({"replica": k, "seed": s, "pull_run": rd_pull, "settle_run": rd, "handover": info,
                        "t_on_s": t_on, "pull": params})
    return results
