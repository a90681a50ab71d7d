"""The main job on built-in defaults: case -> runs -> profiles -> theory -> figures -> report.

1. the Test II periodic window with the reference DEM, long enough for converged profiles;
2. its center-averaged profiles and the kinetic theory at the window's measured volume fractions (Fig 6 overlay);
3. the engines cross-check: reference DEM, LIGGGHTS (and YADE where installed) from one initial state;
4. off-screen renders of the last frames; 5. one HTML page with figures, numbers, each engine's speed and the case.

Finished runs are reused when their inputs are identical (wrapper.runner.run_key), so a second `granseg demo` only
redoes what changed.
"""
from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .errors import GransegError

#: (reference t-dagger, cross-check t-dagger) for the full and the quick demo
DURATIONS = {"full": (250.0, 20.0), "quick": (40.0, 4.0)}


@dataclass
class DemoResult:
    out_dir: Path
    report: Path
    overlay: Path
    render: Path | None
    timings: dict


def _say(step, n, text):
    print(f"[demo {step}/{n}] {text}", flush=True)


def engine_speed(rd):
    """Speed figures of a finished run, computed the same way for every engine from its step count: dict of
    engine, spheres, t_dagger, wall_s, wall_s_per_tdagger, steps, mean dt [s], particle-steps per wall second."""
    rec = rd.record
    st = rec.get("stats", {})
    n = rd.frame(0).n if rd.n_frames else 0
    wall = float(st.get("wall_time_s", float("nan")))
    td = float(rec.get("t_dagger") or float("nan"))
    steps = next((float(st[k]) for k in ("steps", f"{rec['engine']}_steps") if k in st), float("nan"))
    return {"engine": rec["engine"], "spheres": n, "t_dagger": td, "wall_s": wall, "wall_s_per_tdagger": wall / td,
            "steps": steps, "dt_mean_s": float(rec.get("duration_s") or float("nan")) / steps,
            "particle_steps_per_s": steps * n / wall}


def demo(case_name="test-II", out_dir="granseg-demo", quick=False, engines=None, reuse=True, durations=None):
    """Run the demo and write out_dir/report.html. engines: cross-check engines (default reference, liggghts, and
    yade if its binary is present); durations: (reference t-dagger, cross-check t-dagger), default DURATIONS."""
    from .analysis.compare import rms_vs_theory
    from .analysis.run import run_profiles, write_result
    from .cases import load_case
    from .crosscheck import crosscheck
    from .figures import plot_compare, plot_profiles
    from .report import Report
    from .runner import run
    from .theory import solve_window

    t_ref, t_cross = durations or DURATIONS["quick" if quick else "full"]
    case = load_case(case_name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig_dir = out / "figures"
    fig_dir.mkdir(exist_ok=True)
    if engines is None:
        engines = ["reference", "liggghts"] + (["yade"] if shutil.which("yade") else [])
    timings = {}
    n = 6

    _say(1, n, f"reference DEM, {case.name} periodic window, t-dagger = {t_ref:g}")
    t0 = time.perf_counter()
    ref = run(case, "reference", "window", t_dagger=t_ref, out=out / "reference-window", reuse=reuse)
    timings["reference run"] = time.perf_counter() - t0

    _say(2, n, "center-averaged profiles (section 3) of the reference run")
    prof = run_profiles(ref.path, t_from_dagger=0.2 * t_ref, n_slices=20)
    write_result(prof, ref.path, "profiles")
    prof_fig = plot_profiles(prof.table, prof.meta, fig_dir / "profiles_reference.png")

    _say(3, n, "kinetic theory at the window's measured volume fractions, and the Fig 6 overlay")
    t0 = time.perf_counter()
    nu = (prof.meta["nubar_A"], prof.meta["nubar_B"])
    th = solve_window(case, nu=nu)
    th.to_csv(out / "theory.csv")
    timings["theory"] = time.perf_counter() - t0
    overlay = plot_compare([(prof.table, prof.meta)], fig_dir / "overlay_fig6.png", theory=th.profiles)
    rms = rms_vs_theory(prof.table, th.profiles)
    rms.to_csv(out / "overlay_rms.csv", index=False, float_format="%.5g")

    _say(4, n, f"engines cross-check ({', '.join(engines)}), t-dagger = {t_cross:g} from one initial state")
    t0 = time.perf_counter()
    cc = crosscheck(case, engines, t_cross, out / "crosscheck", reuse=reuse)
    timings["cross-check"] = time.perf_counter() - t0

    _say(5, n, "off-screen renders of the last frames")
    renders = {}
    try:
        from .render import render_frame
        renders["reference"] = render_frame(ref, -1, out=fig_dir / "render_reference.png")
        for e, rd in cc.runs.items():
            if e != "reference":
                renders[e] = render_frame(rd, -1, out=fig_dir / f"render_{e}.png")
    except GransegError as exc:   # rendering is a view, not a result: report and go on
        print(f"[demo] rendering skipped: {exc}")

    _say(6, n, "report")
    rep = Report(f"granseg demo: {case.name} ({'quick' if quick else 'full'})", out)
    rep.text(f"{case.description}. Periodic observation window (fully developed flow), zero gravity. "
             f"Reference DEM run for t-dagger = {t_ref:g} (t = {t_ref * case.time_scale:.2f} s); engines "
             f"cross-check for t-dagger = {t_cross:g}.")
    rep.heading("Resolved case")
    rows = [{"quantity": k, "value": v, "unit": u} for k, (v, u) in case.derived().items()]
    rep.table(pd.DataFrame(rows), "Derived numbers (granseg case show)", float_format="{:.5g}")
    imp = [{"pair": f"{a}-{b}", "materials": f"{case.material_of(a)}/{case.material_of(b)}",
            "e": case.impact(a, b).e, "mu_f": case.impact(a, b).mu_f, "beta0": case.impact(a, b).beta0}
           for i, a in enumerate("AB") for b in ["A", "B", "bumps", "chain", "camera_side", "far_side"][i:]]
    rep.table(pd.DataFrame(imp), "Impact properties used (Table 1)")
    rep.heading("Reference DEM profiles")
    for note in prof.notes:
        rep.text(note, "note")
    rep.figure(prof_fig, "Center-averaged transverse profiles of the reference DEM window run")
    rep.heading("Kinetic theory overlay (Fig 6 style)")
    rep.text(f"Theory at the run's volume fractions nu_A = {nu[0]:.4f}, nu_B = {nu[1]:.4f} "
             f"(paper, Fig 6: {case.species[0].nu_window:.3f}, {case.species[1].nu_window:.3f}).")
    rep.figure(overlay, "Simulation (symbols with standard errors) against kinetic theory (lines)")
    rep.table(rms, "RMS difference over the gap, run - theory (rms_z in units of the run's standard error)")
    summ = {k: v for k, v in th.summary.items() if isinstance(v, (int, float, str, bool))}
    rep.table(pd.DataFrame([{"quantity": k, "value": v} for k, v in summ.items()]), "Theory summary",
              float_format="{:.5g}")
    rep.heading("Engines cross-check")
    for line in cc.verdict:
        rep.text(line, "pass" if "agrees" in line else ("note" if line.startswith("caution") else "fail"))
    rep.figure(cc.figure, "Profiles of every engine from the same initial state")
    rep.table(cc.summary, "Per quantity: rms difference and rms z (difference / combined standard error)")
    rep.heading("Speed of each engine")
    speeds = [engine_speed(ref)] + [engine_speed(rd) for rd in cc.runs.values()]
    rep.table(pd.DataFrame(speeds), "Wall time on this machine (single run each; see benchmarks/ for medians)")
    if renders:
        rep.heading("Rendered frames (pyvista, off-screen)")
        for e, p in renders.items():
            rep.figure(p, f"{e}: last frame, spheres coloured by species")
    rep.heading("Timings of this demo")
    rep.table(pd.DataFrame([{"step": k, "wall_s": v} for k, v in timings.items()]))
    path = rep.write()
    print(f"[demo] wrote {path}")
    return DemoResult(out, path, Path(overlay), renders.get("reference"), timings)
