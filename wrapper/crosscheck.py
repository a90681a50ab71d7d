"""Engines cross-check on the periodic window: the same case, the same initial state, the same duration, the same
averaging window in every engine; profiles compared slice by slice in units of the combined standard error.

This is what the reference DEM exists for: where a soft-sphere engine departs from the hard-sphere reference beyond
noise, the report names the quantity, species and slices.

One engine failing does not stop the others: the engines that finished are compared (the first of them is the
reference of the comparison), and each failure is kept with its message and log (CrosscheckResult.failures).
"""
from __future__ import annotations

import dataclasses
import time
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


# ------------------------------------------------------------------------------------------------ the whole track

DEVELOPMENT_QUANTITIES = ("nu", "nu_A", "nu_B")


def _cpu_s():
    """CPU seconds [s] of this process plus its finished children (an engine run as a subprocess, e.g. mpirun
    and its LIGGGHTS ranks, counts once it has exited)."""
    import resource
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def _se_floor(values):
    """Errors at or below this are round-off of a bin whose content never changed (no error known)."""
    v = np.abs(np.asarray(values, dtype=float))
    return 1e-9 * (float(np.nanmax(v)) if v.size and np.isfinite(v).any() else 0.0)


def compare_development(dev_a, dev_b, quantities=DEVELOPMENT_QUANTITIES):
    """Per bin along the loop and quantity, a - b in units of the combined block error.

    dev_a, dev_b: FlowDevelopment.profile tables of one track (same bins). Returns a tidy DataFrame: bin, s [m],
    section, quantity, a, b, diff, se (sqrt(se_a^2 + se_b^2)), z (NaN where se is 0). Raises GransegError if the
    bins differ. Bins whose error is round-off only (never changed in either run) get z = NaN."""
    if len(dev_a) != len(dev_b) or not np.allclose(dev_a.s.values, dev_b.s.values, rtol=1e-9, atol=0):
        raise GransegError("the two development curves use different bins along the track -- fix: compute both "
                           "on the same track with the same bin width")
    rows = []
    for q in quantities:
        a, b = dev_a[q].values, dev_b[q].values
        se = np.sqrt(dev_a[q + "_se"].values ** 2 + dev_b[q + "_se"].values ** 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where(se > _se_floor(np.r_[a, b]), (a - b) / se, np.nan)
        rows.append(pd.DataFrame({"bin": np.arange(len(a)), "s": dev_a.s.values, "section": dev_a.section.values,
                                  "quantity": q, "a": a, "b": b, "diff": a - b, "se": se, "z": z}))
    return pd.concat(rows, ignore_index=True)


def summarize_development(cmp):
    """Per quantity of a compare_development table: rms_diff, rms_z, max_abs_z, n_points (finite z), agree
    (rms_z < 2, as the profiles' summary)."""
    out = []
    for q, d in cmp.groupby("quantity", sort=False):
        ok = np.isfinite(d.z.values)
        z, diff = d.z.values[ok], d["diff"].values[ok]
        out.append({"quantity": q, "rms_diff": float(np.sqrt(np.mean(diff ** 2))) if z.size else np.nan,
                    "rms_z": float(np.sqrt(np.mean(z ** 2))) if z.size else np.nan,
                    "max_abs_z": float(np.max(np.abs(z))) if z.size else np.nan, "n_points": int(z.size)})
    res = pd.DataFrame(out, columns=["quantity", "rms_diff", "rms_z", "max_abs_z", "n_points"])
    res["agree"] = res.rms_z < 2.0
    return res


def development_signal(dev, initial):
    """How far a run's development curve moved from the shared initial state, in its own block errors: rms over
    bins of (nu - nu_initial) / se per quantity (dict). Below ~2 the span is too short for the curve to leave its
    initial state measurably, and agreement between engines then shows little."""
    out = {}
    for q in DEVELOPMENT_QUANTITIES:
        se = dev[q + "_se"].values
        ok = se > _se_floor(dev[q].values)
        out[q] = float(np.sqrt(np.mean(((dev[q].values[ok] - initial[q].values[ok]) / se[ok]) ** 2))) \
            if ok.any() else float("nan")
    return out


@dataclass
class TrackCrosscheckResult:
    runs: dict                  # engine -> RunDir of the finished track runs
    profiles: dict              # engine -> AnalysisResult of the observation region (x1..x2 of the lower straight)
    development: dict           # engine -> AnalysisResult of the development curve (Fig 3)
    detail: pd.DataFrame        # profiles, per engine pair, slice, species, quantity (as CrosscheckResult)
    summary: pd.DataFrame       # profiles, per engine pair, species, quantity
    dev_detail: pd.DataFrame    # development, per engine pair, bin, quantity
    dev_summary: pd.DataFrame   # development, per engine pair, quantity
    cost: pd.DataFrame          # per engine: spheres, t-dagger, cpu_s, wall_s, cpu_per_sphere_per_tdagger, cores
    signal: dict                # engine -> development_signal (how far the curve left the initial state)
    figures: list = field(default_factory=list)
    verdict: list = field(default_factory=list)
    failures: dict = field(default_factory=dict)

    @property
    def agree(self):
        return (not self.failures and bool(len(self.summary)) and bool(self.summary.agree.all())
                and bool(len(self.dev_summary)) and bool(self.dev_summary.agree.all()))


def _cores(engine, rd):
    """Cores an engine run used, from its record: LIGGGHTS ranks, the reference DEM's threads (1 before it
    had a setting)."""
    st = rd.record.get("stats", {}) or {}
    kn = rd.record.get("knobs", {}) or {}
    for key in ("ranks", "threads"):
        if st.get(key) is not None:
            return int(st[key])
    for key in ("np", "threads"):
        if kn.get(key) is not None:
            return int(kn[key])
    return 1


def crosscheck_track(case, engines, t_dagger, out_dir, knobs=None, seed=12345, t_from_dagger=None, n_slices=8,
                     n_blocks=6, bin_width=0.02, reuse=True, progress=True):
    """Run the whole track in each engine of `engines` (the first is the reference of the comparison) from ONE
    initial state (made once from case, track scene and seed, handed to every engine) for `t_dagger` (t U / Y)
    and compare (a) the development curve along the loop (granseg.analysis.development, bins of `bin_width` [m])
    and (b) the profiles of the observation region x1..x2 (granseg.analysis.run.run_profiles on the track), both
    over t_from_dagger..t_dagger (default the second half) in units of the combined block errors; and (c) each
    engine's cost: CPU-s per sphere per unit t-dagger (this process's CPU plus its children's, over the run call:
    start-up, packing excluded, output included).

    Writes out_dir/<engine>/ runs, crosscheck_detail.csv / _summary.csv (profiles), crosscheck_development.csv /
    _development_summary.csv, crosscheck_cost.csv, crosscheck_verdict.txt, crosscheck.png (profiles) and
    crosscheck_development.png. One engine failing does not stop the other."""
    import json
    from .analysis.compare import compare_profiles, summarize_comparison
    from .analysis.run import run_development, run_profiles
    from .geometry import track_scene
    from .initial import make_initial_state
    from .outdir import adopt_watched, claim, note_written
    from .runner import preflight, run

    engines = list(engines)
    if len(engines) < 2:
        raise GransegError("--engines needs at least two engines to compare; give e.g. --engines reference,liggghts")
    if len(set(engines)) != len(engines):
        raise GransegError(f"--engines {','.join(engines)} names an engine twice; fix: name each engine once")
    knobs = knobs or {}
    pre = {e: preflight(case, e, "track", t_dagger, knobs.get(e), seed, progress=False) for e in engines}
    t_dagger = pre[engines[0]].t_dagger
    if t_from_dagger is not None and not (0 <= t_from_dagger < t_dagger):
        raise GransegError(f"--from = {t_from_dagger!r} must be a t-dagger in [0, --duration = {t_dagger:g}); "
                           "fix: use e.g. --from 0.5, or leave it out (second half of the runs)")
    out_dir = claim(out_dir, "crosscheck")
    scene = track_scene(case)
    state = make_initial_state(case, scene, seed=seed)   # one state, the same object for every engine
    cost_file = out_dir / "crosscheck_cost.json"
    old_cost = json.loads(cost_file.read_text()) if cost_file.is_file() else {}
    runs, failures, cost = {}, {}, {}
    for e in engines:
        c0, w0 = _cpu_s(), time.perf_counter()
        try:
            rd = run(case, e, "track", t_dagger=t_dagger, out=out_dir / e, knobs=knobs.get(e), seed=seed,
                     state=state, reuse=reuse, progress=progress)
        except Exception as exc:
            Failure.reraise_interrupt(exc)
            failures[e] = Failure.of(f"track cross-check: {e} run", exc, out_dir / e)
            if progress:
                print(f"[crosscheck] FAILED: {failures[e].line()}", file=sys.stderr, flush=True)
            continue
        cpu, wall = _cpu_s() - c0, time.perf_counter() - w0
        runs[e] = rd
        key = rd.record.get("run_key")
        if getattr(rd, "reused", False):   # not run now: the cost measured when it ran, if it was this run
            prev = old_cost.get(e, {})
            cpu, wall = (prev.get("cpu_s", np.nan), prev.get("wall_s", np.nan)) if prev.get("run_key") == key \
                else (np.nan, np.nan)
        span = float(rd.times[-1]) / case.time_scale if rd.n_frames else np.nan
        n = int(len(state.x))
        cost[e] = {"engine": e, "run_key": key, "n_spheres": n, "t_dagger": span, "cores": _cores(e, rd),
                   "cpu_s": float(cpu), "wall_s": float(wall),
                   "cpu_per_sphere_per_tdagger": float(cpu) / (n * span) if span > 0 else np.nan,
                   "reused": bool(getattr(rd, "reused", False))}
    cost_file.write_text(json.dumps(cost, indent=1))
    note_written(cost_file)

    # one averaging window for all engines: up to the earliest last frame (LIGGGHTS ends on a whole pitch, past
    # the duration), a quarter frame of slack at both ends for frame times that are off by round-off of dt
    t_from_avg = t_to_avg = None
    if runs:
        ts = case.time_scale
        ends = [float(rd.times[-1]) / ts for rd in runs.values() if rd.n_frames]
        gaps = [float(np.median(np.diff(rd.times))) / ts for rd in runs.values() if rd.n_frames > 1]
        slack = 0.25 * min(gaps) if gaps else 0.0
        t_end = min(ends) if ends else t_dagger
        t_from_avg = max(0.0, (0.5 * t_end if t_from_dagger is None else t_from_dagger) - slack)
        t_to_avg = t_end + slack
    profiles, devs = {}, {}
    for e, rd in runs.items():
        try:
            profiles[e] = run_profiles(rd.path, t_from_dagger=t_from_avg, n_slices=n_slices, n_blocks=n_blocks,
                                       t_to_dagger=t_to_avg)
            devs[e] = run_development(rd.path, t_from_dagger=t_from_avg, bin_width=bin_width,
                                      n_blocks=n_blocks, t_to_dagger=t_to_avg)
        except Exception as exc:
            Failure.reraise_interrupt(exc)
            profiles.pop(e, None)
            devs.pop(e, None)
            failures[e] = Failure.of(f"track cross-check: {e} profiles", exc, rd.path)
            if progress:
                print(f"[crosscheck] FAILED: {failures[e].line()}", file=sys.stderr, flush=True)
    initial = _initial_development(scene, state, bin_width) if devs else None
    done = [e for e in engines if e in profiles and e in devs]
    details, summaries, dev_details, dev_summaries, verdict = [], [], [], [], []
    for e, f in failures.items():
        verdict.append(f"{e} failed ({f.what.split()[-1]}), not compared: {f.message.strip().splitlines()[0]}")
    if len(done) < 2:
        verdict.append(f"nothing compared: fewer than two engines finished ({', '.join(done) or 'none'} of "
                       f"{', '.join(engines)})")
    signal = {e: development_signal(devs[e].table, initial) for e in done} if initial is not None else {}
    for e in done[1:]:
        ref = done[0]
        det = compare_profiles(profiles[e].table, profiles[ref].table)
        summ = summarize_comparison(det)
        ddet = compare_development(devs[e].table, devs[ref].table)
        dsumm = summarize_development(ddet)
        for t in (det, summ, ddet, dsumm):
            t.insert(0, "engine", e)
            t.insert(1, "reference", ref)
        details.append(det)
        summaries.append(summ)
        dev_details.append(ddet)
        dev_summaries.append(dsumm)
        bad = disagreements(det)
        verdict.append(f"observation region x1..x2: {e} vs {ref}: {int(summ.agree.sum())}/{len(summ)} quantities "
                       f"agree (rms z < 2); beyond {Z_LIMIT:g} errors: " + ("; ".join(bad) if bad else "none"))
        dbad = ddet[np.abs(ddet.z) > Z_LIMIT]
        verdict.append(f"development curve: {e} vs {ref}: {int(dsumm.agree.sum())}/{len(dsumm)} quantities agree "
                       f"(rms z " + ", ".join(f"{q} {z:.2f}" for q, z in zip(dsumm.quantity, dsumm.rms_z))
                       + f"); {len(dbad)} of {int(dsumm.n_points.sum())} bins beyond {Z_LIMIT:g} errors")
    for e in done:
        c = cost.get(e, {})
        verdict.append(f"cost ({e}, {c.get('cores')} core(s)): {c.get('cpu_per_sphere_per_tdagger', np.nan):.3g} "
                       f"CPU-s per sphere per t-dagger over {c.get('t_dagger', np.nan):.3g} t-dagger")
    if len(done) >= 2:
        a, b = (cost.get(e, {}).get("cpu_per_sphere_per_tdagger", np.nan) for e in done[:2])
        if np.isfinite(a) and np.isfinite(b) and a > 0:
            verdict.append(f"cost ratio {done[1]} / {done[0]}: {b / a:.3g} per sphere per unit t-dagger")
        weak = [e for e in done if max(signal.get(e, {}).values(), default=np.nan) < 2.0]
        if weak:
            verdict.append(f"caution: the development curve of {', '.join(weak)} moved less than 2 errors (rms) "
                           "from the shared initial state over the averaging window: this span is too short for "
                           "the curve's agreement to test the engines; run longer (--duration)")
        verdict.append("caution: both runs start from the same state, so over a short span their errors are "
                       "correlated and the combined error overstates the noise of the difference (z-scores are "
                       "then conservative)")
        verdict.append("z-scores use block errors over time of one run per engine")
    for e in done:
        for note in profiles[e].notes:
            verdict.append(f"caution ({e}): {note}")
    detail = pd.concat(details, ignore_index=True) if details else pd.DataFrame()
    summary = pd.concat(summaries, ignore_index=True) if summaries else pd.DataFrame(columns=["agree"])
    dev_detail = pd.concat(dev_details, ignore_index=True) if dev_details else pd.DataFrame()
    dev_summary = pd.concat(dev_summaries, ignore_index=True) if dev_summaries else pd.DataFrame(columns=["agree"])
    for name, df in (("crosscheck_detail.csv", detail if details else None),
                     ("crosscheck_summary.csv", summary if summaries else None),
                     ("crosscheck_development.csv", dev_detail if dev_details else None),
                     ("crosscheck_development_summary.csv", dev_summary if dev_summaries else None)):
        if df is None:   # a previous cross-check's table here would now be read as this one's
            (out_dir / name).unlink(missing_ok=True)
        else:
            df.to_csv(out_dir / name, index=False, float_format="%.6g")
    figures = []
    for name in ("crosscheck.png", "crosscheck_development.png"):
        (out_dir / name).unlink(missing_ok=True)
    if profiles:
        from .figures import plot_compare
        figures.append(Path(plot_compare([(profiles[e].table, profiles[e].meta) for e in done or profiles],
                                         out_dir / "crosscheck.png",
                                         scene_title="Track, observation region x1..x2")))
    if devs:
        figures.append(_plot_development_overlay({e: devs[e] for e in done or devs}, initial,
                                                 out_dir / "crosscheck_development.png"))
    cost_df = pd.DataFrame(list(cost.values()))
    (out_dir / "crosscheck_verdict.txt").write_text("\n".join(verdict) + "\n")
    adopt_watched()
    return TrackCrosscheckResult(runs, profiles, devs, detail, summary, dev_detail, dev_summary, cost_df, signal,
                                 figures, verdict, failures)


def _initial_development(scene, state, bin_width):
    """The development curve of the shared initial state (one frame: its errors are zero)."""
    from .analysis.development import FlowDevelopment
    dev = FlowDevelopment(*scene.loop_geometry(), bin_width=bin_width, n_blocks=2)
    for _ in range(2):   # the block errors need two blocks; the same frame twice gives se = 0
        dev.accumulate(state.x, state.species, state.radius)
    return dev.profile


def _plot_development_overlay(devs, initial, path):
    """The development curves nu(s) of every engine with their block errors, and the shared initial state."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from .figures import _finish
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for i, (e, res) in enumerate(devs.items()):
        t = res.table
        style = dict(ms=7, mfc="none", lw=1) if i == 0 else dict(ms=3, lw=1)   # the reference open, around
        ax.errorbar(t.s, t.nu, yerr=np.nan_to_num(t.nu_se), fmt="o" if i == 0 else "s", capsize=1.5,
                    label=f"{e}: total", **style)
        ax.errorbar(t.s, t.nu_B, yerr=np.nan_to_num(t.nu_B_se), fmt="^" if i == 0 else "v", capsize=1.5,
                    label=f"{e}: B", **style)
    if initial is not None:
        ax.plot(initial.s, initial.nu, "k:", lw=0.8, label="initial state: total")
    t = next(iter(devs.values())).table
    for sec in ("right bend", "left bend"):
        d = t[t.section == sec]
        if len(d):
            ax.axvspan(d.s_lo.min(), d.s_hi.max(), color="0.9", zorder=0)
    meta = next(iter(devs.values())).meta
    if meta.get("x1") is not None:
        ax.axvspan(meta["x1"], meta["x2"], color="gold", alpha=0.4, zorder=0, label="observation region")
    ax.set_xlabel("abscissa along the channel mid-line s [m] (grey: bends)")
    ax.set_ylabel(r"cross-sectional averaged $\nu$ [-]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=3)
    ax.set_title("Track cross-check: development curve, one initial state", fontsize=9)
    fig.tight_layout()
    return Path(_finish(fig, path))
