"""The main job on built-in defaults: case -> runs -> profiles -> theory -> figures -> report.

1. the Test II periodic window with the reference DEM, long enough for converged profiles;
2. its center-averaged profiles and the kinetic theory at the window's measured volume fractions (Fig 6 overlay);
3. the engines cross-check: reference DEM, LIGGGHTS (and YADE where installed) from one initial state;
4. off-screen renders of the last frames; 5. one HTML page with figures, numbers, each engine's speed and the case.

Finished runs are reused when their inputs are identical (granseg.runner.run_key), so a second `granseg demo` only
redoes what changed.

The demo degrades, it does not die: a step that fails (an engine, the profiles, the theory, a render; a user error or
a bug) is recorded with its message and log, the steps that do not need it go on, and the report shows what
succeeded and what failed (DemoResult.failures). Bad input is refused before anything is written; Ctrl-C stops.
"""
from __future__ import annotations

import math
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .errors import GransegError
from .report import Failure

#: (reference t-dagger, cross-check t-dagger) for the full and the quick demo
DURATIONS = {"full": (250.0, 20.0), "quick": (40.0, 4.0)}


@dataclass
class DemoResult:
    out_dir: Path
    report: Path
    overlay: Path | None        # None when the overlay could not be made
    render: Path | None
    timings: dict
    failures: list = field(default_factory=list)   # report.Failure of every step that failed, in order

    def summary(self):
        """One line: what the report holds and which steps failed."""
        if not self.failures:
            return f"demo complete: {self.report}"
        what = "; ".join(f.what for f in self.failures)
        return (f"demo partly failed ({len(self.failures)} step{'s' * (len(self.failures) > 1)}: {what}); "
                f"the report shows what succeeded and each failure: {self.report}")


def _say(step, n, text):
    print(f"[demo {step}/{n}] {text}", flush=True)


def _engines(engines):
    """Cross-check engines, checked before anything is written. Default: reference and each installed external
    engine (liggghts, yade); returns (engines, notes on the engines left out)."""
    from .engines import get_engine
    from .errors import EngineNotFound
    if engines is not None:
        engines = [e for e in engines if e]
        if len(engines) < 2:
            raise GransegError("--engines needs at least two engines to compare; give e.g. "
                               "--engines reference,liggghts")
        for e in engines:
            a = get_engine(e)
            a.check_scene("window")
            a.check_available()
        return engines, []
    out, notes = ["reference"], []
    for e in ("liggghts", "yade"):
        try:
            get_engine(e).check_available()
            out.append(e)
        except EngineNotFound as exc:
            notes.append(f"{e} left out of the cross-check: {exc}")
    return out, notes


def demo(case_name="test-II", out_dir="granseg-demo", quick=False, engines=None, reuse=True, durations=None,
         knobs=None):
    """Run the demo and write out_dir/report.html. engines: cross-check engines (default reference and each
    installed external engine); durations: (reference t-dagger, cross-check t-dagger), default DURATIONS;
    knobs: {engine: {setting: value}} for every run of that engine.

    Returns a DemoResult; its `failures` lists the steps that failed (the report shows them and everything else).
    Raises GransegError, before anything is written, for bad input."""
    from .analysis.run import write_result
    from .cases import BODY_KEYS, load_case
    from .crosscheck import crosscheck
    from .engines import get_engine
    from .figures import plot_profiles
    from .report import Report

    t_ref, t_cross = durations or DURATIONS["quick" if quick else "full"]
    for flag, t in (("--duration (reference run)", t_ref), ("--crosscheck-duration", t_cross)):
        if isinstance(t, bool) or not (isinstance(t, (int, float)) and math.isfinite(t) and t > 0):
            raise GransegError(f"demo {flag} must be a finite t-dagger > 0, got {t!r}; give e.g. 2")
    case = load_case(case_name)
    engines, engine_notes = _engines(engines)
    knobs = {e: dict(k) for e, k in (knobs or {}).items()}
    for e, k in knobs.items():
        get_engine(e).resolve_knobs(k)   # an unknown engine or setting is refused before anything is written
        if e not in engines and e != "reference":   # the reference DEM always runs (step 1)
            raise GransegError(f"--set {e}.{next(iter(k), 'KEY')}=...: engine '{e}' does not run in this demo "
                               f"(engines {','.join(engines)}); fix: add it to --engines or remove the setting")
    from .outdir import claim
    # a new folder, or a demo folder granseg wrote (its finished runs are reused); never a folder of the user's
    out = claim(out_dir, "demo")
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    timings, failures = {}, []
    n = 6

    @contextmanager
    def step(what, run_dir=None):
        """Run the block; on any exception but Ctrl-C record a Failure and go on."""
        try:
            yield
        except Exception as exc:
            Failure.reraise_interrupt(exc)
            f = Failure.of(what, exc, run_dir)
            failures.append(f)
            print(f"[demo] FAILED: {f.line()}", file=sys.stderr, flush=True)

    ref = prof = prof_fig = th = overlay = rms = cc = None
    from .workflow import RunSpec, run_workflow
    stages = {"run": (1, f"reference DEM, {case.name} periodic window, t-dagger = {t_ref:g}", "reference DEM run"),
              "profiles": (2, "center-averaged profiles (section 3) of the reference run",
                           "profiles of the reference run"),
              "theory": (3, "kinetic theory at the window's measured volume fractions, and the Fig 6 overlay",
                         "kinetic theory"),
              "comparison": (None, None, "Fig 6 overlay"), "figure": (None, None, "Fig 6 overlay")}

    def stage(name, label):
        k, say, what = stages[name]
        if say:
            _say(k, n, say)
        return step(what, out / "reference-window" if name in ("run", "profiles") else None)

    # runs -> profiles -> theory at the measured fractions -> comparison -> Fig 6 overlay (granseg.workflow)
    wf = run_workflow({"reference": RunSpec(case, "reference", "window", t_ref, out / "reference-window",
                                            knobs=knobs.get("reference"), reuse=reuse, progress=True)},
                      t_from_dagger=0.2 * t_ref, n_slices=20, theory=True, figure=fig_dir / "overlay_fig6.png",
                      step=stage)
    timings["reference run"] = wf.timings.get(("run", "reference"), 0.0)
    ref, prof = wf.runs.get("reference"), wf.profiles.get("reference")
    if prof is not None:
        with step("profiles of the reference run", ref.path):
            write_result(prof, ref.path, "profiles")
        with step("profiles figure"):
            prof_fig = plot_profiles(prof.table, prof.meta, fig_dir / "profiles_reference.png")
    t0 = time.perf_counter()
    if wf.theory is not None:
        with step("kinetic theory"):
            wf.theory.result.to_csv(out / "theory.csv")
            th = wf.theory.result
    timings["theory"] = wf.timings.get(("theory", None), 0.0) + time.perf_counter() - t0
    nu_th = wf.theory.nu if wf.theory is not None else (case.species[0].nu_window, case.species[1].nu_window)
    nu = nu_th if wf.theory is not None and wf.theory.source == "measured" else None
    if th is not None and wf.figure is not None and "reference" in wf.vs_theory:
        with step("Fig 6 overlay"):
            overlay, rms = wf.figure, wf.vs_theory["reference"]
            rms.to_csv(out / "overlay_rms.csv", index=False, float_format="%.5g")

    _say(4, n, f"engines cross-check ({', '.join(engines)}), t-dagger = {t_cross:g} from one initial state")
    t0 = time.perf_counter()
    with step("engines cross-check", None):
        cc = crosscheck(case, engines, t_cross, out / "crosscheck", knobs=knobs, reuse=reuse)
    if cc is not None:
        failures.extend(cc.failures.values())   # each engine that failed is a failed step of the demo
    timings["cross-check"] = time.perf_counter() - t0

    _say(5, n, "off-screen renders of the last frames")
    renders = {}
    to_render = ([("reference", ref)] if ref is not None else []) + \
        [(e, rd) for e, rd in (cc.runs.items() if cc else []) if e != "reference"]
    for e, rd in to_render:
        with step(f"render of the {e} run", rd.path):
            from .render import render_frame
            renders[e] = render_frame(rd, -1, out=fig_dir / f"render_{e}.png")

    _say(6, n, "report")
    mode = "quick" if quick else "full"
    mode = mode if (t_ref, t_cross) == DURATIONS[mode] else "custom durations"
    rep = Report(f"granseg demo: {case.name} ({mode})", out)
    rep.text(f"{case.description}. Periodic observation window (fully developed flow), zero gravity. "
             f"Reference DEM run for t-dagger = {t_ref:g} (t = {t_ref * case.time_scale:.2f} s); engines "
             f"cross-check for t-dagger = {t_cross:g}.")
    failures_at = len(rep.parts)   # the failure section goes here, once the report's own sections have run

    def section(what):
        return step(f"report section: {what}")

    with section("resolved case"):
        rep.heading("Resolved case")
        rows = [{"quantity": k, "value": v, "unit": u} for k, (v, u) in case.derived().items()]
        rep.table(pd.DataFrame(rows), "Derived numbers (granseg case show)", float_format="{:.5g}")
        imp = [{"pair": f"{a}-{b}", "materials": f"{case.material_of(a)}/{case.material_of(b)}",
                "e": case.impact(a, b).e, "mu_f": case.impact(a, b).mu_f, "beta0": case.impact(a, b).beta0}
               for i, a in enumerate("AB") for b in BODY_KEYS[i:]]
        rep.table(pd.DataFrame(imp), "Impact properties used (Table 1)")
    with section("reference profiles"):
        rep.heading("Reference DEM profiles")
        if prof is None:
            rep.text("no profiles: " + ("the reference run failed (see above)" if ref is None
                                        else "their analysis failed (see above)"), "fail")
        else:
            for note in prof.notes:
                rep.text(note, "note")
            if prof_fig is not None:
                rep.figure(prof_fig, "Center-averaged transverse profiles of the reference DEM window run")
    with section("theory overlay"):
        rep.heading("Kinetic theory overlay (Fig 6 style)")
        if th is None:
            rep.text("no theory: the solver failed (see above)", "fail")
        else:
            src = "the run's volume fractions" if nu else "the paper's volume fractions (no reference profiles)"
            rep.text(f"Theory at {src} nu_A = {nu_th[0]:.4f}, nu_B = {nu_th[1]:.4f} "
                     f"(paper, Fig 6: {case.species[0].nu_window:.3f}, {case.species[1].nu_window:.3f}).")
            if overlay is not None:
                rep.figure(overlay, "Simulation (symbols with standard errors) against kinetic theory (lines)")
                rep.table(rms, "RMS difference over the gap, run - theory (rms_z in units of the run's standard "
                               "error)")
            else:
                rep.text("no overlay: it needs the reference profiles (see above)", "fail")
            summ = {k: v for k, v in th.summary.items() if isinstance(v, (int, float, str, bool))}
            rep.table(pd.DataFrame([{"quantity": k, "value": v} for k, v in summ.items()]), "Theory summary",
                      float_format="{:.5g}")
    with section("cross-check"):
        rep.heading("Engines cross-check")
        for note in engine_notes:
            rep.text(note, "note")
        if cc is None:
            rep.text("no cross-check: it failed before any engine ran (see above)", "fail")
        else:
            for line in cc.verdict:
                rep.text(line, "pass" if "agrees" in line else ("note" if line.startswith("caution") else "fail"))
            if cc.figure is not None:
                rep.figure(cc.figure, "Profiles of every engine that finished, from the same initial state")
            if len(cc.summary):
                rep.table(cc.summary, "Per quantity: rms difference and rms z (difference / combined standard "
                                      "error)")
    with section("engine speeds"):
        from .bench.metrics import engine_speed
        speeds = [engine_speed(rd) for rd in ([ref] if ref is not None else []) + list(cc.runs.values() if cc else [])]
        if speeds:
            rep.heading("Speed of each engine")
            rep.table(pd.DataFrame(speeds), "Wall time on this machine (single run each; see benchmarks/ for "
                                            "medians)")
    if renders:
        rep.heading("Rendered frames (pyvista, off-screen)")
        for e, p in renders.items():
            rep.figure(p, f"{e}: last frame, spheres coloured by species")
    rep.heading("Timings of this demo")
    rep.table(pd.DataFrame([{"step": k, "wall_s": v} for k, v in timings.items()]))
    if failures:   # at the top, so a partial report cannot be mistaken for a complete one
        head = Report("", out)
        head.heading(f"What failed ({len(failures)} step{'s' * (len(failures) > 1)}; everything else is below)")
        for f in failures:
            head.failure(f)
        rep.parts[failures_at:failures_at] = head.parts
    path = rep.write()
    from .outdir import adopt_watched
    adopt_watched()      # every file this demo wrote is listed in its folder's manifest (API callers too)
    print(f"[demo] wrote {path}")
    return DemoResult(out, path, Path(overlay) if overlay is not None else None, renders.get("reference"),
                      timings, failures)
