"""Runs -> profiles -> kinetic theory at the measured fractions -> comparison -> figure: the one workflow behind
the demo, the engines cross-check, `granseg compare`, `granseg theory` and the scene benchmarks.

`run_workflow` takes its runs as things to run (`RunSpec`, made or reused through granseg.runner.run), finished
run directories (RunDir or path) or profiles already computed (AnalysisResult); averages every run over the same
window and slices; solves the theory of the window at the runs' measured mean fractions; compares each run with
the theory and/or with other runs; and draws the Fig 6-style overlay. What differs between its callers are its
arguments. A caller that must go on when a stage fails (the demo, the cross-check) passes `step`: each stage runs
inside `step(stage, label)`, and a stage whose block did not finish leaves out what depends on it.
"""
from __future__ import annotations

import time
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from .errors import GransegError

__all__ = ["RunSpec", "Theory", "WorkflowResult", "run_workflow", "STAGES"]

#: the stages, in order, as `step` sees them (label: the run's label, or None for stages of all runs)
STAGES = ("run", "profiles", "theory", "comparison", "figure")


@dataclass(frozen=True)
class RunSpec:
    """A run to make, or to reuse when a finished one with the same inputs is in `out`: the arguments of
    granseg.runner.run (t_dagger: t U / Y [-]; the initial state is made from `seed`, so runs of one case, scene
    and seed start from the same state in every engine).

    replicas > 1 makes an ensemble of that many independent replicas instead (granseg.ensemble.run_ensemble: seeds
    derived from `seed`, so every engine gets the same replica seeds; run on Dask with `execution`, a
    granseg.execution.Execution, default the local cluster); its profiles then carry between-replica errors."""
    case: Any
    engine: str
    scene_kind: str = "window"
    t_dagger: float | None = None
    out: Any = None
    knobs: dict | None = None
    seed: int = 12345
    n_periods: int | None = None
    reuse: bool = True
    progress: bool = False
    replicas: int = 1
    execution: Any = None

    def preflight(self, progress=False):
        """Every check of this run that needs no output folder (granseg.runner.preflight); raises GransegError.
        progress=True prints the size estimate of a very large run (the run itself prints it again)."""
        from .runner import preflight
        return preflight(self.case, self.engine, self.scene_kind, self.t_dagger, self.knobs, self.seed,
                         self.n_periods, progress=progress)

    def run(self):
        """Make (or reuse) the run; returns its RunDir (an Ensemble for replicas > 1; a replica that failed is
        reported as a GransegError naming the ensemble's state, after the others finished)."""
        if int(self.replicas) > 1:
            from .ensemble import run_ensemble
            from .errors import RunDirError
            def go(overwrite):
                return run_ensemble(self.case, self.engine, int(self.replicas), self.scene_kind, self.t_dagger,
                                    self.out, self.knobs, self.seed, self.n_periods, overwrite=overwrite,
                                    execution=self.execution, progress=self.progress)
            try:
                ens = go(overwrite=not self.reuse)
            except RunDirError:
                if not self.reuse:
                    raise
                # another ensemble (or a single run) of granseg's in `out`: replaced, as a single run's would be
                ens = go(overwrite=True)
            if not ens.is_complete:
                raise RunDirError(f"{ens.path}: ensemble {ens.describe_status()} -- fix: see each replica's log "
                                  "(`granseg status`), then run the same command again to resume it")
            return ens
        from .runner import run
        return run(self.case, self.engine, self.scene_kind, t_dagger=self.t_dagger, out=self.out, knobs=self.knobs,
                   seed=self.seed, n_periods=self.n_periods, reuse=self.reuse, progress=self.progress)


@dataclass
class Theory:
    """The kinetic theory of the window the runs were compared with: result (granseg.theory.TheoryResult: its
    .profiles, .summary, .to_csv), the species volume fractions nu = (nu_A, nu_B) it was solved at [-] and where
    they came from (source: "measured", the mean over the profiled runs; "given"; "case", the case's window
    fractions nu_window)."""
    result: Any
    nu: tuple
    source: str

    @property
    def profiles(self):
        return self.result.profiles


@dataclass
class WorkflowResult:
    """runs: label -> RunDir of the runs made or opened; profiles: label -> AnalysisResult
    (granseg.analysis.run) of the runs whose profiles were computed (or given), in the order given; theory: Theory
    or None; vs_theory: label -> rms_vs_theory table (run - theory); vs_run: (a, b) -> compare_profiles table
    (a - b, per slice, in units of the combined standard error); figure: the overlay written, or None;
    timings: (stage, label) -> wall s."""
    runs: dict = field(default_factory=dict)
    profiles: dict = field(default_factory=dict)
    theory: Theory | None = None
    vs_theory: dict = field(default_factory=dict)
    vs_run: dict = field(default_factory=dict)
    figure: Path | None = None
    timings: dict = field(default_factory=dict)

    def rms_table(self):
        """One table of every comparison, run against theory (rms_vs_theory) and run against run
        (summarize_comparison): columns run (its directory), label (its legend), reference ("theory" or the other
        run's directory), then quantity, species, rms_diff, rms_z, ... Empty when nothing was compared."""
        from .analysis.compare import summarize_comparison
        from .figures import run_label
        rows = [(a, "theory", d.copy()) for a, d in self.vs_theory.items()]
        rows += [(a, self.profiles[b].meta["run"], summarize_comparison(d)) for (a, b), d in self.vs_run.items()]
        for a, ref, d in rows:
            d.insert(0, "reference", ref)
            d.insert(0, "run", self.profiles[a].meta["run"])
            d.insert(1, "label", run_label(self.profiles[a].meta, short=True))
        return pd.concat([d for *_, d in rows], ignore_index=True) if rows else pd.DataFrame()


def _no_step(stage, label):
    return nullcontext()


def run_workflow(runs, *, t_from_dagger=None, t_to_dagger=None, n_slices=20, n_blocks=10, theory=None, case=None,
                 nu=None, compare=None, quantities=None, figure=None, theory_label="kinetic theory", step=None):
    """Runs -> profiles -> theory at the measured fractions -> comparison -> figure.

    runs: {label: RunSpec | RunDir | Ensemble | run or ensemble directory path | AnalysisResult}, in order (an
      ensemble's profiles have between-replica errors, granseg.analysis.ensemble).
    t_from_dagger, t_to_dagger [t U / Y], n_slices, n_blocks: the averaging of every run
      (granseg.analysis.run.run_profiles; default the second half of each run).
    theory: None (no theory), True (default options) or a granseg.theory.TheoryOptions: solve the window of `case`
      (default the first run's case) at `nu`: (nu_A, nu_B) given, or None for the mean of the runs' measured
      fractions (the case's window fractions when no run has profiles). Every profiled run is compared with it.
    compare: None; "first": every run against the first one with profiles; or a list of (a, b) label pairs.
      quantities: the compare_profiles quantities (default all).
    figure: path of the Fig 6-style overlay (granseg.figures.plot_compare) of every profiled run (symbols) and the
      theory (lines, `theory_label`); drawn when a run has profiles and the theory asked for was solved.
    step: context-manager factory step(stage, label) wrapping each stage (STAGES); a block it ends early (a
      failure it recorded) leaves out what needs that stage. Default: exceptions propagate.
    Returns a WorkflowResult.
    """
    from .analysis.run import AnalysisResult, run_profiles
    from .ensemble import Ensemble, is_ensemble
    from .rundir import RunDir
    step = step or _no_step
    out = WorkflowResult()

    @contextmanager
    def timed(stage, label):
        t0 = time.perf_counter()
        try:
            with step(stage, label):
                yield
        finally:
            out.timings[stage, label] = out.timings.get((stage, label), 0.0) + time.perf_counter() - t0

    for label, item in dict(runs).items():
        if isinstance(item, AnalysisResult):
            out.profiles[label] = item
            continue
        with timed("run", label):
            out.runs[label] = item.run() if isinstance(item, RunSpec) else \
                (item if isinstance(item, (RunDir, Ensemble)) else
                 Ensemble.open(item) if is_ensemble(item) else RunDir.open(item))
        if label not in out.runs:
            continue
        with timed("profiles", label):
            out.profiles[label] = run_profiles(out.runs[label].path, t_from_dagger=t_from_dagger, n_slices=n_slices,
                                               n_blocks=n_blocks, t_to_dagger=t_to_dagger)
    if theory is not None:
        with timed("theory", None):
            out.theory = _solve(theory, case or _case_of(runs, out), nu, list(out.profiles.values()))
        if out.theory is not None:
            from .analysis.compare import rms_vs_theory
            for label, res in out.profiles.items():
                with timed("comparison", label):
                    out.vs_theory[label] = rms_vs_theory(res.table, out.theory.profiles)
    if compare is not None:
        from .analysis.compare import compare_profiles
        done = list(out.profiles)
        pairs = [(a, done[0]) for a in done[1:]] if compare == "first" else list(compare)
        for a, b in pairs:
            if a in out.profiles and b in out.profiles:
                with timed("comparison", a):
                    out.vs_run[a, b] = compare_profiles(out.profiles[a].table, out.profiles[b].table,
                                                        quantities=quantities)
    if figure is not None and out.profiles and (theory is None or out.theory is not None):
        from .figures import plot_compare
        with timed("figure", None):
            out.figure = Path(plot_compare([(r.table, r.meta) for r in out.profiles.values()], figure,
                                           theory=out.theory.profiles if out.theory is not None else None,
                                           theory_label=theory_label))
    return out


def _case_of(runs, out):
    """The case of the first run (for the theory when none is given)."""
    for label, rd in out.runs.items():
        return rd.case
    for item in dict(runs).values():
        if isinstance(item, RunSpec):
            return item.case
    raise GransegError("the kinetic theory needs a case: pass case=... to run_workflow (the runs given are profiles "
                       "only)")


def _solve(options, case, nu, profiles):
    """Theory of the window of `case` at nu (given) or the profiles' mean measured fractions."""
    from .theory import TheoryOptions, solve_window
    options = TheoryOptions() if options is True else options
    if nu is not None:
        nu, source = (float(nu[0]), float(nu[1])), "given"
    elif profiles:
        nus = [r.nubar for r in profiles]
        nu, source = (sum(n[0] for n in nus) / len(nus), sum(n[1] for n in nus) / len(nus)), "measured"
    else:
        nu, source = (case.species[0].nu_window, case.species[1].nu_window), "case"
    return Theory(solve_window(case, nu=nu, options=options), nu, source)
