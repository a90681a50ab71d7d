"""Engines cross-check on the periodic window: the same case, the same initial state, the same duration, the same
averaging window in every engine; profiles compared slice by slice in units of the combined standard error.

This is what the reference DEM exists for: where a soft-sphere engine departs from the hard-sphere reference beyond
noise, the report names the quantity, species and slices.

One engine failing does not stop the others: the engines that finished are compared (the first of them is the
reference of the comparison), and each failure is kept with its message and log (CrosscheckResult.failures).
"""
from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import GransegError
from .report import Failure

Z_LIMIT = 3.0   # |difference| / combined standard error beyond which a slice counts as a disagreement


@dataclass
class CrosscheckResult:
    runs: dict                  # engine -> RunDir (Ensemble with replicas), engines whose run finished
    profiles: dict              # engine -> AnalysisResult (granseg.analysis.run), engines compared
    detail: pd.DataFrame        # per engine pair, slice, species, quantity: diff, se, z (empty: nothing compared)
    summary: pd.DataFrame       # per engine pair, species, quantity: rms_diff, rms_z, max_abs_z, agree
    figure: Path | None         # None when no engine finished
    verdict: list = field(default_factory=list)   # one line per compared engine, failure and caution
    failures: dict = field(default_factory=dict)  # engine -> report.Failure (its run or its profiles failed)

    @property
    def agree(self):
        return not self.failures and bool(len(self.summary)) and bool(self.summary.agree.all())


def disagreements(detail, z_limit=Z_LIMIT):
    """Rows of a compare table whose |z| exceeds z_limit, as short 'quantity species @ y/Y=..' strings."""
    bad = detail[np.abs(detail.z) > z_limit]
    out = []
    for (q, sp), d in bad.groupby(["quantity", "species"], sort=False):
        ys = ", ".join(f"{y:.2f}" for y in d.y_over_Y.values[:6])
        more = f" (+{len(d) - 6} more)" if len(d) > 6 else ""
        out.append(f"{q} [{sp}] at y/Y = {ys}{more} (max |z| = {np.abs(d.z).max():.1f})")
    return out


def crosscheck(case, engines, t_dagger, out_dir, knobs=None, seed=12345, t_from_dagger=None, n_slices=12,
               n_blocks=8, n_periods=None, reuse=True, progress=True, replicas=1, execution=None):
    """Run the window in each engine of `engines` (the first is the reference of the comparison) from one initial
    state and compare their profiles.

    replicas > 1: each engine runs an ensemble of that many replicas from the same replica seeds (derived from
    `seed`; out_dir/<engine>-x<N>/, on Dask with `execution`), compared with between-replica errors.

    knobs: {engine: {setting: value}}; t_dagger: simulated t U / Y for every engine; t_from_dagger: start of the
    averaging window (default: second half). Writes out_dir/<engine>/ run directories, crosscheck_detail.csv,
    crosscheck_summary.csv and crosscheck.png. All engines are checked for availability before anything runs.
    """
    from contextlib import contextmanager

    from .analysis.compare import summarize_comparison
    from .workflow import RunSpec, run_workflow

    engines = list(engines)
    if len(engines) < 2:
        raise GransegError("--engines needs at least two engines to compare; give e.g. --engines reference,liggghts")
    knobs = knobs or {}
    # the same initial state in every engine: the runner makes it from (case, scene, seed), identical for all
    replicas = int(replicas)
    if replicas < 1:
        raise GransegError(f"--replicas = {replicas} must be >= 1; fix: use e.g. --replicas 4")
    specs = {e: RunSpec(case, e, "window", t_dagger, None, knobs.get(e), seed, n_periods, reuse, progress,
                        replicas, execution)
             for e in engines}
    for sp in specs.values():     # every engine's settings, sizes and binary before anything is written
        sp.preflight()
    from .outdir import claim
    out_dir = claim(out_dir, "crosscheck")   # new, or a cross-check folder granseg wrote (finished runs reused)
    specs = {e: dataclasses.replace(sp, out=out_dir / (e if replicas == 1 else f"{e}-x{replicas}"))
             for e, sp in specs.items()}
    failures = {}

    @contextmanager
    def per_engine(stage, e):
        """Any exception of one engine's run or profiles (user error or bug) is kept and the others go on;
        Ctrl-C still stops all."""
        if stage not in ("run", "profiles"):
            yield
            return
        try:
            yield
        except Exception as exc:
            Failure.reraise_interrupt(exc)
            failures[e] = Failure.of(f"cross-check: {e} {stage}", exc, specs[e].out)
            if progress:
                print(f"[crosscheck] FAILED: {failures[e].line()}", file=sys.stderr, flush=True)

    out_dir.mkdir(parents=True, exist_ok=True)
    wf = run_workflow(specs, t_from_dagger=t_from_dagger, n_slices=n_slices, n_blocks=n_blocks, compare="first",
                      figure=out_dir / "crosscheck.png", step=per_engine)
    runs, profiles = wf.runs, wf.profiles
    done = [e for e in engines if e in profiles]
    details, summaries, verdict = [], [], []
    for e, f in failures.items():
        verdict.append(f"{e} failed ({f.what.split()[-1]}), not compared: {f.message.strip().splitlines()[0]}")
    if len(done) < 2:
        verdict.append(f"nothing compared: fewer than two engines finished ({', '.join(done) or 'none'} of "
                       f"{', '.join(engines)})")
    elif done[0] != engines[0]:
        verdict.append(f"{engines[0]} failed, so {done[0]} is the reference of the comparison")
    for (e, ref), det in wf.vs_run.items():
        det.insert(0, "engine", e)
        det.insert(1, "reference", ref)
        summ = summarize_comparison(det)
        summ.insert(0, "engine", e)
        summ.insert(1, "reference", ref)
        details.append(det)
        summaries.append(summ)
        bad = disagreements(det)
        n_q = len(summ)
        n_ok = int(summ.agree.sum())
        if not bad and n_ok == n_q:
            verdict.append(f"{e} agrees with {ref} within noise: every quantity has rms z < 2 and no slice has "
                           f"|z| > {Z_LIMIT:g}")
        else:
            verdict.append(f"{e} vs {ref}: {n_ok}/{n_q} quantities agree (rms z < 2); beyond {Z_LIMIT:g} standard "
                           f"errors: " + ("; ".join(bad) if bad else "none"))
    if len(done) >= 2:
        from .analysis.ensemble import error_label
        verdict.append("z-scores use " + "; ".join(dict.fromkeys(error_label(profiles[e].meta) for e in done)))
    for e in done:
        for note in profiles[e].notes:   # e.g. too few frames for the error blocks: z-scores are then inflated
            verdict.append(f"caution ({e}): {note}")
        st = profiles[e].steadiness
        drifting = st[~st.steady] if len(st) else st
        if len(drifting):   # drift between halves: correlation outlasts the blocks, so standard errors are too small
            items = ", ".join(f"{q} [{sp}]" for q, sp in zip(drifting.quantity, drifting.species))
            verdict.append(f"caution ({e}): still drifting over the averaging window ({items}); their standard "
                           "errors are underestimated and their z-scores overstate disagreement -- run longer "
                           "(--duration) to settle them")
    detail = pd.concat(details, ignore_index=True) if details else pd.DataFrame()
    summary = pd.concat(summaries, ignore_index=True) if summaries else pd.DataFrame(columns=["agree"])
    outputs = {"crosscheck_detail.csv": detail if details else None,
               "crosscheck_summary.csv": summary if summaries else None}
    for name, df in outputs.items():
        if df is None:   # a previous cross-check's table here would now be read as this one's
            (out_dir / name).unlink(missing_ok=True)
        else:
            df.to_csv(out_dir / name, index=False, float_format="%.6g")
    fig = wf.figure
    if fig is None:
        (out_dir / "crosscheck.png").unlink(missing_ok=True)
    (out_dir / "crosscheck_verdict.txt").write_text("\n".join(verdict) + "\n")
    from .outdir import adopt_watched
    adopt_watched()      # the tables and figure written here are listed in the folder's manifest
    return CrosscheckResult(runs, profiles, detail, summary, fig, verdict, failures)
