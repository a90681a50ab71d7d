"""The main job: the paper's workflow from one reference-DEM track run (Test II by default).

1. the whole race track with the reference DEM (Hopkins & Louge hard spheres), t-dagger T_track;
2. Fig 3: the development of the solid fraction along the cell (granseg.analysis.run.run_development);
3. Figs 4 and 5: the virtual camera at the observation window (run_camera) on the track run's observed series (the
   region's spheres at the camera rate 1/F; full frames of the whole bed at 1/F would be gigabytes);
4. the observation region's species fractions, with block errors, against the Fig 6 caption (observed_fractions);
5. the periodic window seeded with the track's sample of that region (granseg.geometry.seed, as
   `granseg run --scene window --from-track`), its center-averaged profiles and the kinetic theory at its measured
   fractions (Fig 6, granseg.workflow);
6. the engines cross-check on the window from one initial state (granseg.crosscheck), the soft engines side by side
   on the two cores; 7. off-screen renders; 8. one HTML page with every figure and the command that made it.

Finished runs are reused when their inputs are identical (granseg.runner.run_key), so a second `granseg demo` (or
one after a kill) only redoes what changed or did not finish.

The demo degrades, it does not die: a step that fails (an engine, an analysis, the theory, a render; a user error or
a bug) is recorded with its message and log, the steps that do not need it go on, and the report shows what
succeeded and what failed (DemoResult.failures). Bad input is refused before anything is written; Ctrl-C stops.
"""
from __future__ import annotations

import math
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from .errors import GransegError
from .report import Failure

#: simulated t-dagger (t U / Y) of each run of the full and the quick demo:
#:   track      the reference DEM on the whole track (27,341 spheres for Test II);
#:   window     the periodic window seeded from the track (708-800 spheres);
#:   crosscheck every engine of the cross-check on the window, from one initial state.
#: Measured on the 2-core machine shared with other jobs, one thread: the Test II track (27,341 spheres) ran at
#: 8.5 s wall per t-dagger at load 2, 12.9 s at load 5-8 and 25 s at load 9-12 (cold start), plus ~50 s once to
#: compile its kernels and 5.5 s to pack its bed; its observed series for the camera adds 0.58 MB per t-dagger; the
#: window costs 0.25 s per t-dagger; LIGGGHTS ~15 s and YADE ~30 s per t-dagger of the window when quiet (71 s and
#: 96 s side by side at load 5-8). Quick: 5.3 min wall at load 5-8 (cross-check 197 s of it); full, projected at
#: the quiet rates: ~9 min track, ~4 min cross-check (YADE sets it), ~2 min the rest. The track develops over
#: t-dagger 125-250 (docs/track.md): raise `track` as the reference kernel gets faster.
DURATIONS = {"full": {"track": 64.0, "window": 250.0, "crosscheck": 8.0},
             "quick": {"track": 3.2, "window": 40.0, "crosscheck": 2.0}}
#: what each duration is, for messages (the CLI option that sets it)
DURATION_OPTIONS = {"track": "--track-duration", "window": "--duration",
                    "crosscheck": "--crosscheck-duration"}


def resolve_durations(quick=False, durations=None):
    """{track, window, crosscheck: t-dagger} of the mode, with `durations` ({key: t-dagger}) replacing
    any of them. GransegError naming the option for a value that is not a finite t-dagger > 0."""
    out = dict(DURATIONS["quick" if quick else "full"])
    for k, t in (durations or {}).items():
        if k not in out:
            raise GransegError(f"demo duration '{k}' is unknown; fix: use one of {', '.join(out)}")
        if t is None:
            continue
        if isinstance(t, bool) or not (isinstance(t, (int, float)) and math.isfinite(t) and t > 0):
            raise GransegError(f"demo {DURATION_OPTIONS[k]} must be a finite t-dagger > 0, got {t!r}; give e.g. 2")
        out[k] = float(t)
    return out


@dataclass
class DemoResult:
    out_dir: Path
    report: Path
    overlay: Path | None        # None when the overlay could not be made
    render: Path | None
    timings: dict
    failures: list = field(default_factory=list)   # report.Failure of every step that failed, in order
    figures: dict = field(default_factory=dict)    # "fig3", "fig4", "fig5", "fig6", ... -> PNG written
    observed: object = None     # granseg.analysis.observed.ObservedFractions of the track run, or None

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


def _side_by_side(case, engines, t_cross, cc_dir, knobs, reuse):
    """Run the cross-check's engines into the folders `granseg.crosscheck` uses, with the same inputs, the external
    engines at once (one per core), so that the cross-check then reuses them (reuse=True even under --no-reuse:
    they were just made). The first external engine and then the reference run in this thread (Ctrl-C interrupts
    them as usual), the other external engines in daemon threads (their engines get the terminal's Ctrl-C, and die
    with the process). A failed run is left to the cross-check, which runs it again and records its failure.
    Returns {engine: wall s}."""
    from .workflow import RunSpec
    ext = [e for e in engines if e != "reference"]
    walls, errors = {}, {}

    def go(e):
        t0 = time.perf_counter()
        try:
            RunSpec(case, e, "window", t_cross, cc_dir / e, knobs.get(e), reuse=reuse, progress=False).run()
        except Exception as exc:     # recorded by the cross-check's own run of it; Ctrl-C still stops
            Failure.reraise_interrupt(exc)
            errors[e] = exc
        walls[e] = time.perf_counter() - t0
        print(f"[demo] cross-check {e} run {'failed' if e in errors else 'done'} in {walls[e]:.0f} s", flush=True)

    threads = [threading.Thread(target=go, args=(e,), daemon=True, name=f"demo-{e}") for e in ext[1:]]
    for th in threads:
        th.start()
    for e in ext[:1] + [e for e in engines if e == "reference"]:   # the reference window is cheap: after
        go(e)
    for th in threads:
        th.join()
    return walls


def demo(case_name="test-II", out_dir="granseg-demo", quick=False, engines=None, reuse=True, durations=None,
         knobs=None):
    """Run the demo and write out_dir/report.html. case_name: a built-in case, a case file or a Case;
    engines: cross-check engines (default reference and each installed external engine); durations:
    {track, window, crosscheck: t-dagger} replacing those of DURATIONS; knobs: {engine: {setting: value}} for
    every run of that engine (the reference's: the track, the window and its cross-check run).

    Returns a DemoResult; its `failures` lists the steps that failed (the report shows them and everything else).
    Raises GransegError, before anything is written, for bad input."""
    import pandas as pd

    from .analysis.run import run_camera, run_development, run_profiles, write_result
    from .cases import BODY_KEYS, load_case
    from .crosscheck import crosscheck
    from .engines import get_engine
    from .figures import plot_camera_fluctuations, plot_camera_phi, plot_development, plot_profiles
    from .geometry import window_scene
    from .report import Report
    from .runner import preflight, run as run_engine
    from .workflow import RunSpec, run_workflow

    dur = resolve_durations(quick, durations)
    case = case_name if hasattr(case_name, "species") else load_case(case_name)
    engines, engine_notes = _engines(engines)
    knobs = {e: dict(k) for e, k in (knobs or {}).items()}
    for e, k in knobs.items():
        get_engine(e).resolve_knobs(k)   # an unknown engine or setting is refused before anything is written
        if e not in engines and e != "reference":   # the reference DEM always runs (steps 1-5)
            raise GransegError(f"--set {e}.{next(iter(k), 'KEY')}=...: engine '{e}' does not run in this demo "
                               f"(engines {','.join(engines)}); fix: add it to --engines or remove the setting")
    ref_knobs = knobs.get("reference") or {}
    # the sizes, settings and durations of the big runs before anything is written
    preflight(case, "reference", "track", dur["track"], ref_knobs, progress=False)
    preflight(case, "reference", "window", dur["window"], ref_knobs, progress=False)
    from .outdir import claim
    # a new folder, or a demo folder granseg wrote (its finished runs are reused); never a folder of the user's
    out = claim(out_dir, "demo")
    from .outdir import note_written
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    note_written(fig_dir, "dir")   # listed now: a demo killed before its end must still be resumable in `out`
    timings, failures, figs, commands = {}, [], {}, {}
    n = 8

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

    @contextmanager
    def timed(name):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0

    cname = case_name if isinstance(case_name, (str, Path)) else case.name   # as the user gave it, for commands
    trk = dev = cam_res = obs = sample = win = None
    ref = prof = prof_fig = th = overlay = rms = cc = None

    # 1. the whole track
    _say(1, n, f"reference DEM, {case.name} whole track, t-dagger = {dur['track']:.4g}")
    trk_dir = out / "reference-track"
    with timed("track run"), step("reference track run", trk_dir):
        # a track run that was interrupted or killed continues from its last frame (granseg.runner.extend)
        trk = run_engine(case, "reference", "track", t_dagger=dur["track"], out=trk_dir, knobs=ref_knobs or None,
                         reuse=reuse, resume=reuse, progress=True)
    commands["track"] = (f"granseg run {cname} --engine reference --scene track --duration {dur['track']:.6g} "
                         f"--out {trk_dir.name}")

    # 2. Fig 3
    _say(2, n, "Fig 3: development of the solid fraction along the cell")
    if trk is not None:
        with timed("development (Fig 3)"), step("development (Fig 3)", trk.path):
            dev = run_development(trk.path)
            write_result(dev, trk.path, "development")
            figs["fig3"] = plot_development(dev.table, dev.meta, fig_dir / "fig3_development.png")
    commands["fig3"] = f"granseg development {trk_dir.name}"

    # 3. Figs 4 and 5: the camera on the track run's observed series (its second half, as Fig 3 and the fractions)
    _say(3, n, f"Figs 4 and 5: virtual camera at F = {case.F:g} Hz on the track's observation region")
    if trk is not None:
        with timed("camera (Figs 4, 5)"), step("virtual camera (Figs 4, 5)", trk.path):
            cam_res = run_camera(trk.path)
            write_result(cam_res, trk.path, "camera")
            interior = run_profiles(trk.path).table
            figs["fig4"] = plot_camera_fluctuations(cam_res.table, cam_res.meta,
                                                    fig_dir / "fig4_camera_fluctuations.png", interior=interior)
            figs["fig5"] = plot_camera_phi(cam_res.table, cam_res.meta, fig_dir / "fig5_camera_phi.png",
                                           interior=interior)
    commands["fig45"] = f"granseg camera {trk_dir.name}"

    # 4. the observation region's fractions against the Fig 6 caption
    _say(4, n, "observation region's species fractions against the Fig 6 caption")
    if trk is not None:
        with timed("observed fractions"), step("observed fractions", trk.path):
            from .analysis.observed import observed_fractions
            obs = observed_fractions(trk.path)
    commands["observed"] = f"granseg observed {trk_dir.name}"

    # 5. the window seeded from the track, its profiles, the theory at its fractions, Fig 6
    _say(5, n, f"periodic window seeded from the track's observation region, t-dagger = {dur['window']:g}; "
               "profiles and the kinetic theory at its fractions (Fig 6)")
    win_dir = out / "reference-window"
    if trk is not None:
        with timed("window run"), step("window run (seeded from the track)", win_dir):
            from .geometry.seed import describe, seed_window_from_track
            sample = seed_window_from_track(trk, window_scene(case))
            print(describe(sample.info), flush=True)
            win = run_engine(case, "reference", "window", t_dagger=dur["window"], out=win_dir,
                             knobs=ref_knobs or None, state=sample.state, scene=sample.scene, reuse=reuse,
                             progress=True, record_extra={"from_track": sample.info})
    commands["window"] = (f"granseg run {cname} --scene window --from-track {trk_dir.name} --duration "
                          f"{dur['window']:g} --out {win_dir.name}")
    commands["fig6"] = f"granseg compare {win_dir.name} --theory --from {0.2 * dur['window']:g} --out fig6.png"
    stages = {"profiles": "profiles of the window run", "theory": "kinetic theory", "comparison": "Fig 6 overlay",
              "figure": "Fig 6 overlay", "run": "window run"}

    def stage(name, label):
        return step(stages[name], win_dir if name == "profiles" else None)

    # profiles -> theory at the window's measured fractions (the paper's when there is no window) -> Fig 6
    t0 = time.perf_counter()
    wf = run_workflow({"reference": win} if win is not None else {}, t_from_dagger=0.2 * dur["window"],
                      n_slices=20, theory=True, case=case, figure=fig_dir / "fig6_overlay.png", step=stage)
    ref, prof = wf.runs.get("reference"), wf.profiles.get("reference")
    if prof is not None:
        with step("profiles of the window run", ref.path):
            write_result(prof, ref.path, "profiles")
        with step("profiles figure"):
            prof_fig = plot_profiles(prof.table, prof.meta, fig_dir / "profiles_window.png")
    if wf.theory is not None:
        with step("kinetic theory"):
            wf.theory.result.to_csv(out / "theory.csv")
            th = wf.theory.result
    nu_th = wf.theory.nu if wf.theory is not None else (case.species[0].nu_window, case.species[1].nu_window)
    nu = nu_th if wf.theory is not None and wf.theory.source == "measured" else None
    if th is not None and wf.figure is not None and "reference" in wf.vs_theory:
        with step("Fig 6 overlay"):
            overlay, rms = wf.figure, wf.vs_theory["reference"]
            figs["fig6"] = overlay
            rms.to_csv(out / "overlay_rms.csv", index=False, float_format="%.5g")
            note_written(out / "overlay_rms.csv")
    timings["window profiles, theory, Fig 6"] = time.perf_counter() - t0

    # 6. the engines cross-check: the soft engines side by side, then the comparison (which reuses their runs)
    _say(6, n, f"engines cross-check ({', '.join(engines)}), t-dagger = {dur['crosscheck']:g} from one initial "
               "state, the soft engines side by side")
    cc_dir = out / "crosscheck"
    side = {}
    with timed("cross-check"):
        with step("engines cross-check", None):
            for e in engines:    # every engine's settings and binary before the first one starts
                RunSpec(case, e, "window", dur["crosscheck"], None, knobs.get(e)).preflight()
            claim(cc_dir, "crosscheck")
            side = _side_by_side(case, engines, dur["crosscheck"], cc_dir, knobs, reuse)
            cc = crosscheck(case, engines, dur["crosscheck"], cc_dir, knobs=knobs, reuse=True)
    if cc is not None:
        failures.extend(cc.failures.values())   # each engine that failed is a failed step of the demo
    commands["crosscheck"] = (f"granseg crosscheck {cname} --engines {','.join(engines)} --duration "
                              f"{dur['crosscheck']:g} --out {cc_dir.name}")

    _say(7, n, "off-screen renders of the last frames")
    renders = {}
    to_render = ([("reference window", ref)] if ref is not None else []) + \
        [(e, rd) for e, rd in (cc.runs.items() if cc else []) if e != "reference"]
    with timed("renders"):
        for e, rd in to_render:
            with step(f"render of the {e} run", rd.path):
                from .render import render_frame
                renders[e] = render_frame(rd, -1, out=fig_dir / f"render_{e.replace(' ', '_')}.png")

    _say(8, n, "report")
    mode = "quick" if quick else "full"
    mode = mode if dur == DURATIONS[mode] else "custom durations"
    rep = Report(f"granseg demo: {case.name} ({mode})", out)
    ts = case.time_scale
    rep.text(f"{case.description}. The paper's workflow from one run of the whole race track with the reference DEM "
             f"(hard spheres, Hopkins & Louge stepping), zero gravity: track t-dagger = {dur['track']:.4g} "
             f"(t = {dur['track'] * ts:.2f} s) with the camera's images at F = {case.F:g} Hz, the "
             f"periodic window seeded from the track for t-dagger {dur['window']:g}, the engines cross-check for "
             f"t-dagger {dur['crosscheck']:g}. Each figure names the command that makes it (run from this folder).")
    failures_at = len(rep.parts)   # the failure section goes here, once the report's own sections have run

    def section(what):
        return step(f"report section: {what}")

    def command(key):
        rep.code(commands[key])

    with section("resolved case"):
        rep.heading("Resolved case")
        rows = [{"quantity": k, "value": v, "unit": u} for k, (v, u) in case.derived().items()]
        rep.table(pd.DataFrame(rows), "Derived numbers (granseg case show)", float_format="{:.5g}")
        imp = [{"pair": f"{a}-{b}", "materials": f"{case.material_of(a)}/{case.material_of(b)}",
                "e": case.impact(a, b).e, "mu_f": case.impact(a, b).mu_f, "beta0": case.impact(a, b).beta0}
               for i, a in enumerate("AB") for b in BODY_KEYS[i:]]
        rep.table(pd.DataFrame(imp), "Impact properties used (Table 1)")
    with section("track run"):
        rep.heading("The whole track (reference DEM)")
        command("track")
        if trk is None:
            rep.text("no track run: it failed (see above); Figs 3-5 and the seeded window need it", "fail")
        else:
            st = trk.record.get("stats", {})
            rep.text(f"{trk.n_frames} frames, {len(trk.frame(-1).x):,} spheres, t-dagger 0..{trk.times[-1] / ts:.4g}"
                     + (f", wall time {st['wall_time_s']:.0f} s" if "wall_time_s" in st else "")
                     + (" (reused: inputs identical to a finished run)" if getattr(trk, "reused", False) else ""))
    with section("Fig 3"):
        rep.heading("Fig 3: development of the solid fraction along the cell")
        command("fig3")
        if "fig3" in figs:
            for note in dev.notes:
                rep.text(note, "note")
            t = dev.table
            w = t[(t.section == "lower straight") & (t.s >= dev.meta["x1"]) & (t.s <= dev.meta["x2"])]
            rep.figure(figs["fig3"], f"Cross-sectional solid fraction along the channel mid-line, averaged over "
                                     f"t-dagger {dev.meta.get('t_from_dagger', float('nan')):.4g}.."
                                     f"{dev.meta.get('t_to_dagger', float('nan')):.4g}: {t.nu.min():.3f}-"
                                     f"{t.nu.max():.3f} along the loop"
                                     + (f", {w.nu.mean():.3f} in the observation window" if len(w) else ""))
        else:
            rep.text("no Fig 3: it needs the track run (see above)", "fail")
    with section("Figs 4 and 5"):
        rep.heading("Figs 4 and 5: the virtual camera at the observation window")
        rep.text(f"The camera's images of the observation region, every 1/F = {1e3 / case.F:.4g} ms, written by the "
                 "track run itself (its observed series), over the second half of the run:", "note")
        command("fig45")
        if "fig4" in figs:
            m = cam_res.meta
            rep.text(f"{m['n_images']} camera images at F = {m['F']:g} Hz, {m['tracked']} displacements tracked, "
                     f"{m['lost']} lost; errors are block errors.", "note")
            rep.figure(figs["fig4"], "Fig 4 style: fluctuation velocities per strip (camera) and the interior "
                                     "center-averaged profiles")
            rep.figure(figs["fig5"], "Fig 5 style: relative number fraction per strip (camera) and the interior")
        else:
            rep.text("no Figs 4 and 5: they need the track run (see above)", "fail")
    with section("observed fractions"):
        rep.heading("The observation region's species fractions against the Fig 6 caption")
        command("observed")
        if obs is None:
            rep.text("no fractions: they need the track run (see above)", "fail")
        else:
            rep.table(pd.DataFrame([{"species": k, "nu (box)": obs.nu[i], "se": obs.se[i],
                                     "nu (free volume)": obs.nu_free[i], "Fig 6 caption": obs.caption[i],
                                     "(nu - caption)/se": obs.z[i], "drift/se": obs.drift[i]}
                                    for i, k in enumerate("AB")]),
                      f"Box-basis fractions of x {obs.x_range[0] * 1e3:.4g}..{obs.x_range[1] * 1e3:.4g} mm of the "
                      f"lower straight, t-dagger {obs.t_from_dagger:.4g}..{obs.t_to_dagger:.4g} ({obs.n_frames} "
                      f"frames), block-jackknife errors ({obs.n_blocks} blocks of one run); the rods take "
                      f"{obs.rod_share * 100:.2f} % of the box (docs/track.md)", float_format="{:.4g}")
            for note in obs.notes:
                rep.text(note, "note")
            if dur["track"] < 125:
                rep.text(f"The track ran t-dagger {dur['track']:.4g} from its packing: the flow is still developing "
                         "(the paper's sample is of t-dagger 125-250), so these fractions are not yet the "
                         "caption's comparison.", "note")
    with section("window profiles"):
        rep.heading("The periodic window seeded from the track")
        command("window")
        if sample is not None:
            i = sample.info
            rep.text(f"Sample of x_track {i['x0_m'] * 1e3:.5g}..{(i['x0_m'] + i['Lx_m']) * 1e3:.5g} mm at track "
                     f"t-dagger {i['t_track_dagger']:.4g}: {i['n'][0]} + {i['n'][1]} spheres, nu_A = "
                     f"{i['nu_window'][0]:.4f}, nu_B = {i['nu_window'][1]:.4f} (box basis); "
                     f"{i['relaxation']['moved']} spheres moved by the overlap relaxation (largest "
                     f"{i['relaxation']['largest_move_m'] * 1e3:.3g} mm).", "note")
        if prof is None:
            rep.text("no profiles: " + ("the window run failed or had no track to seed it (see above)"
                                        if ref is None else "their analysis failed (see above)"), "fail")
        else:
            for note in prof.notes:
                rep.text(note, "note")
            if prof_fig is not None:
                rep.figure(prof_fig, "Center-averaged transverse profiles of the window seeded from the track")
    with section("theory overlay"):
        rep.heading("Fig 6: the window against the kinetic theory at its fractions")
        command("fig6")
        if th is None:
            rep.text("no theory: the solver failed (see above)", "fail")
        else:
            src = "the window's measured volume fractions" if nu else \
                "the paper's volume fractions (no window profiles)"
            rep.text(f"Theory at {src} nu_A = {nu_th[0]:.4f}, nu_B = {nu_th[1]:.4f} "
                     f"(paper, Fig 6: {case.species[0].nu_window:.3f}, {case.species[1].nu_window:.3f}).")
            if overlay is not None:
                rep.figure(overlay, "Simulation (symbols with standard errors) against kinetic theory (lines)")
                rep.table(rms, "RMS difference over the gap, run - theory (rms_z in units of the run's standard "
                               "error)")
            else:
                rep.text("no overlay: it needs the window's profiles (see above)", "fail")
            summ = {k: v for k, v in th.summary.items() if isinstance(v, (int, float, str, bool))}
            rep.table(pd.DataFrame([{"quantity": k, "value": v} for k, v in summ.items()]), "Theory summary",
                      float_format="{:.5g}")
    with section("cross-check"):
        rep.heading("Engines cross-check")
        command("crosscheck")
        rep.text(f"Every engine runs the periodic window for t-dagger {dur['crosscheck']:g} from one initial state "
                 "(packed from the case and seed, not the track's sample), the soft engines side by side on the "
                 "two cores. A span this short tests that the engines agree on the start-up of the same bed "
                 "(mean velocity and fluctuations within their errors); it cannot test the developed segregation "
                 "(phi relaxes over tens of t-dagger), nor the track.", "note")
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
            if side:
                rep.text("Side by side: " + ", ".join(f"{e} {w:.0f} s" for e, w in side.items()) + " wall.",
                         "note")
    with section("engine speeds"):
        from .bench.metrics import engine_speed
        runs = [r for r in (trk, ref) if r is not None] + list(cc.runs.values() if cc else [])
        # each row names its run folder (two of them are the reference DEM's: track, window)
        speeds = [{"run": str(Path(rd.path).relative_to(out)) if Path(rd.path).is_relative_to(out) else str(rd.path),
                   **engine_speed(rd)} for rd in runs]
        if speeds:
            rep.heading("Speed of each engine")
            rep.table(pd.DataFrame(speeds), "Wall time on this machine (single run each; the cross-check's soft "
                                            "engines ran side by side; see benchmarks/ for medians)")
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
    note_written(path)
    from .outdir import adopt_watched
    adopt_watched()      # every file this demo wrote is listed in its folder's manifest (API callers too)
    print(f"[demo] wrote {path}")
    return DemoResult(out, path, Path(overlay) if overlay is not None else None, renders.get("reference window"),
                      timings, failures, {k: Path(v) for k, v in figs.items()}, obs)
