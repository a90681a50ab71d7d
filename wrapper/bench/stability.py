"""Stability map: push each method past its limits on the periodic window and record how it fails.

A probe is one short `granseg.runner.run` with chosen knobs and case changes. For each probe the map records
whether the run finished, which error the runner raised (class, message, knob named), and engine-independent
measurements on the frames it wrote (`granseg.bench.metrics`): kinetic-energy growth, mean/max overlap,
multi-contact fraction. A probe that "completes" while its frames show an energy blow-up or overlaps of several %
is a *missed detection*: the map flags it (`undetected`), naming the threshold crossed.

Failure modes probed: soft-sphere dt too large for the contact time (steps_per_contact -> 1-2: energy
blow-up), contacts too soft (overlap_fraction large: enduring multi-contacts, overlaps of several %), hard-sphere
stepping with a coarse overlap tolerance, at high solid fraction and low restitution (overlap growth, inelastic
collapse), and very dense starts.
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import GransegError, InstabilityError
from .metrics import kinetic_energy_series, run_contact_stats

__all__ = ["Probe", "DEFAULT_PROBES", "case_variant", "run_probe", "stability_map", "merge_rows"]

#: thresholds above which a completed run is flagged as a missed failure
ENERGY_GROWTH_LIMIT = 10.0     # max KE over the run / initial KE (the sheared bed starts near its steady energy)
OVERLAP_LIMIT = 0.05           # max sphere-sphere overlap / smaller radius


@dataclass
class Probe:
    """One stability probe: engine, case name, knobs, case changes, duration (t-dagger), and why it is probed.

    changes: {"nu_scale": s} multiplies both species' window volume fractions; {"e": e} sets every pair's normal
    restitution (spheres and walls) to e.
    """
    name: str
    engine: str
    case: str = "test-II"
    knobs: dict = field(default_factory=dict)
    changes: dict = field(default_factory=dict)
    t_dagger: float = 0.3
    expect: str = ""          # the failure mode probed, or "stable" for a baseline


def case_variant(case, changes):
    """A copy of `case` with the probe's changes applied (see Probe). Returns a Case."""
    from ..cases import Case
    if not changes:
        return case
    d = copy.deepcopy(case.to_dict())
    unknown = set(changes) - {"nu_scale", "e"}
    if unknown:
        raise GransegError(f"stability probe: unknown case change(s) {sorted(unknown)}; use nu_scale or e")
    if "nu_scale" in changes:
        s = float(changes["nu_scale"])
        for sp in d["species"].values():
            sp["nu"] = sp["nu"] * s
            if sp.get("nu_window") is not None:
                sp["nu_window"] = sp["nu_window"] * s
    if "e" in changes:
        for p in d["pairs"].values():
            p["e"] = float(changes["e"])
    d["name"] = case.name + "-" + "-".join(f"{k}{v:g}" for k, v in sorted(changes.items()))
    return Case.from_dict(d)


DEFAULT_PROBES = (
    # soft-sphere engines: time step against contact time
    Probe("liggghts-base", "liggghts", expect="stable"),
    Probe("liggghts-dt-5", "liggghts", knobs={"steps_per_contact": 5}, expect="stable?"),
    Probe("liggghts-dt-2", "liggghts", knobs={"steps_per_contact": 2}, t_dagger=1.0, expect="energy blow-up"),
    Probe("liggghts-dt-1", "liggghts", knobs={"steps_per_contact": 1}, t_dagger=1.0, expect="energy blow-up"),
    Probe("liggghts-dt-0.5", "liggghts", knobs={"steps_per_contact": 0.5}, t_dagger=1.0, expect="energy blow-up"),
    Probe("liggghts-soft", "liggghts", knobs={"overlap_fraction": 0.15}, t_dagger=1.0,
          expect="overlaps of several %, multi-contacts"),
    Probe("liggghts-dense", "liggghts", changes={"nu_scale": 1.6}, expect="dense start (nu 0.47)"),
    Probe("liggghts-dense-e0.3", "liggghts", changes={"nu_scale": 1.6, "e": 0.3}, expect="clustering, low e"),
    Probe("yade-base", "yade", expect="stable"),
    Probe("yade-dt-2", "yade", knobs={"steps_per_contact": 2}, t_dagger=1.0, expect="energy blow-up"),
    Probe("yade-dt-1", "yade", knobs={"steps_per_contact": 1}, t_dagger=1.0, expect="energy blow-up"),
    Probe("yade-dt-0.5", "yade", knobs={"steps_per_contact": 0.5}, t_dagger=1.0, expect="energy blow-up"),
    # yade with overlap_fraction = 0.15 trips the script's overlap abort, but the YADE process then hangs
    # (sys.exit inside a PyRunner; measured in docs/benchmarks.md) -- left out until the script exits cleanly
    Probe("yade-soft", "yade", knobs={"overlap_fraction": 0.04}, t_dagger=0.3,
          expect="overlaps of several %, multi-contacts"),
    # hard spheres: overlap tolerance, solid fraction, restitution
    Probe("reference-base", "reference", t_dagger=2.0, expect="stable"),
    Probe("reference-tol-0.2", "reference", knobs={"overlap_tolerance": 0.2}, t_dagger=2.0,
          expect="overlap growth"),
    Probe("reference-tol-0.45", "reference", knobs={"overlap_tolerance": 0.45}, t_dagger=2.0,
          expect="overlap growth / escape"),
    Probe("reference-testI", "reference", case="test-I", t_dagger=2.0, expect="stable (denser case)"),
    Probe("reference-testI-e0.2", "reference", case="test-I", changes={"e": 0.2}, t_dagger=2.0,
          expect="clustering at low restitution"),
    Probe("reference-dense", "reference", changes={"nu_scale": 1.6}, t_dagger=2.0, expect="stable? (nu 0.47)"),
    Probe("reference-dense-e0.3", "reference", changes={"nu_scale": 1.6, "e": 0.3}, t_dagger=2.0,
          expect="overlap growth / inelastic collapse"),
    Probe("reference-dense-e0.3-tol0.1", "reference", knobs={"overlap_tolerance": 0.1},
          changes={"nu_scale": 1.6, "e": 0.3}, t_dagger=2.0, expect="collapse with a coarse tolerance"),
    Probe("any-start-nu0.56", "reference", changes={"nu_scale": 1.9}, t_dagger=2.0,
          expect="very dense start (nu 0.56)"),
)


def run_probe(probe, out_dir, seed=12345, progress=False):
    """Run one probe into out_dir/<probe.name>; never raises for a failure of the run itself.

    Returns a flat dict: probe fields, status (complete / failed / setup-error), error (class name), knob (for
    InstabilityError), message, wall_s, t_dagger_reached, n_frames, energy_growth (max/first frame KE),
    mean_overlap, max_overlap, multi_contact_fraction, contact_fraction, undetected (a completed run whose
    frames cross ENERGY_GROWTH_LIMIT or OVERLAP_LIMIT), detected_by.
    """
    from ..cases import load_case
    from ..rundir import RunDir
    from ..runner import run
    case = case_variant(load_case(probe.case), probe.changes)
    out = Path(out_dir) / probe.name
    row = dict(name=probe.name, engine=probe.engine, case=case.name, knobs=dict(probe.knobs),
               changes=dict(probe.changes), t_dagger=probe.t_dagger, expect=probe.expect)
    t0 = time.perf_counter()
    from .metrics import output_knobs
    knobs = output_knobs(probe.engine, case, probe.t_dagger, 10)
    knobs.update(probe.knobs)
    err = None
    try:
        run(case, probe.engine, "window", probe.t_dagger, out, knobs=knobs, seed=seed, overwrite=True,
            progress=progress)
        status = "complete"
    except InstabilityError as exc:
        status, err = "failed", exc
    except GransegError as exc:
        status, err = ("failed" if (out / "record.json").exists() else "setup-error"), exc
    row.update(status=status, error=type(err).__name__ if err else "", knob=getattr(err, "knob", "") or "",
               message=str(err) if err else "", wall_s=time.perf_counter() - t0)
    row.update(t_dagger_reached=float("nan"), n_frames=0, energy_growth=float("nan"), mean_overlap=float("nan"),
               max_overlap=float("nan"), multi_contact_fraction=float("nan"), contact_fraction=float("nan"))
    if (out / "record.json").exists():
        try:
            rd = RunDir.open(out)
            n = rd.n_frames
            row["n_frames"] = n
            if n:
                row["t_dagger_reached"] = float(rd.frame(-1).t / case.time_scale)
                _, E = kinetic_energy_series(rd, [s.density for s in case.species])
                finite = np.isfinite(E)
                row["energy_growth"] = float(np.max(E[finite]) / E[0]) if finite.all() and E[0] > 0 else math.inf
                row.update({k: v for k, v in run_contact_stats(rd, max_frames=5).items() if k != "frames_used"})
        except GransegError as exc:
            row["message"] += f" (frames unreadable: {exc})"
    crossed = []
    if row["energy_growth"] > ENERGY_GROWTH_LIMIT:
        crossed.append(f"kinetic energy x{row['energy_growth']:.3g}")
    if row["max_overlap"] > OVERLAP_LIMIT:
        crossed.append(f"overlap {100 * row['max_overlap']:.3g} % of r")
    row["undetected"] = "; ".join(crossed) if status == "complete" and crossed else ""
    row["detected_by"] = (f"{row['error']}({row['knob']})" if row["error"] == "InstabilityError"
                          else row["error"])
    return row


def stability_map(probes=DEFAULT_PROBES, out_dir="stability", seed=12345, progress=None, names=None):
    """Run every probe (or those in `names`) one after another; returns the list of rows of `run_probe`."""
    rows = []
    for p in probes:
        if names and p.name not in names:
            continue
        if progress:
            progress(f"probe {p.name} ({p.engine}, {p.knobs or ''} {p.changes or ''}, t+ = {p.t_dagger})")
        rows.append(run_probe(p, out_dir, seed=seed))
    return rows


def merge_rows(old, rows):
    """Rows of a stability map rerun for some probes merged into an earlier map `old` (its JSON record): each
    rerun probe's row replaces its old row in place, new probes go last; old rows keep their own "date"."""
    new = {r["name"]: r for r in rows}
    kept = [{**r, "date": r.get("date", old.get("date"))} for r in old["rows"]]
    return [new.pop(r["name"], r) for r in kept] + list(new.values())
