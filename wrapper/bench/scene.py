"""Model no more than a scene needs: the window length, the side walls, and the periodic window against the full
track, for the developed profiles.

`window_length` runs the reference DEM window on several lengths (number of common rod periods): cost, noise
(mean standard error of u/U, sqrt(T)/U and phi over the slices) and bias (rms z against the longest window).
`side_walls` runs the window with and without its flat side walls on two seeds, and the kinetic theory at each
run's measured fractions with and without its side-wall terms. `benchmarks/bench_scene.py` is their front end.

`window_vs_track` takes a finished LIGGGHTS full-track run and runs, for the same case and duration, the periodic
window four times: LIGGGHTS with the track's own contact settings (the scene effect alone, same engine and
contacts), the default reference DEM on two seeds (the default theory scene, and the seed-to-seed noise floor),
and the reference DEM at the mean fractions the track has in its observation window (which differ from the
window's Fig 6 values: this separates the density difference from the streamwise development). Everything is averaged over the same t-dagger span with the same slices (track: the lower straight,
x1 <= x < x2 of section 4; window: the whole window) and compared per slice in units of the combined block
standard error (`granseg.analysis.compare.compare_profiles`). The track's first half of the span against its
second half says whether the track itself is developed. `benchmarks/bench_scene.py --track RUN` is the front
end (with --track); docs/benchmarks.md holds the figures.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

__all__ = ["QUANTITIES", "rms_z", "window_length", "side_walls", "track_window_variants", "window_vs_track",
           "plot_window_vs_track", "write_window_vs_track", "format_window_vs_track"]

#: profile quantities compared between scenes
QUANTITIES = ("u_over_U", "sqrtT_over_U", "nu", "phi")


def rms_z(cmp):
    """rms z (NaN-free) of a compare_profiles table over mixture u, T, nu and species A/B nu and phi.

    Returns (rms z overall, dict of z_<quantity>[_<species>] and rmsdiff_<...> per quantity and species,
    max |z|)."""
    keep = (((cmp.quantity == "phi") & cmp.species.isin(["A", "B"])) |
            ((cmp.quantity == "nu") & cmp.species.isin(["A", "B", "mixture"])) |
            (cmp.quantity.isin(["u_over_U", "sqrtT_over_U"]) & (cmp.species == "mixture")))
    cmp = cmp[keep]

    def rms(z):
        z = np.asarray(z, float)
        z = z[np.isfinite(z)]
        return float(np.sqrt(np.mean(z ** 2))) if z.size else float("nan")

    def name(q, sp):
        return f"{q}_{sp}" if sp != "mixture" else q
    per = {f"z_{name(q, sp)}": rms(g.z) for (q, sp), g in cmp.groupby(["quantity", "species"])}
    per.update({f"rmsdiff_{name(q, sp)}": rms(g["diff"]) for (q, sp), g in cmp.groupby(["quantity", "species"])})
    z = cmp.z.values[np.isfinite(cmp.z.values)]
    return rms(z), per, float(np.max(np.abs(z))) if z.size else float("nan")


def _say_runs(progress, says):
    """A workflow `step` that reports each run (says: label -> line) before it starts."""
    from contextlib import nullcontext

    def step(stage, label):
        if progress and stage == "run" and label in says:
            progress(says[label])
        return nullcontext()
    return step


def _wall_s(rd, fallback):
    """Recorded wall time of a run [s] (of an ensemble: per replica, the mean), else `fallback`."""
    from ..ensemble import Ensemble
    if isinstance(rd, Ensemble):
        return rd.stats["wall_time_s"] / rd.n_replicas or fallback
    return float(rd.record.get("stats", {}).get("wall_time_s") or fallback)


def _one_run(rd):
    """A run directory of `rd` (an ensemble's first replica), for sizes and contact statistics."""
    from ..ensemble import Ensemble
    return rd.replicas()[0] if isinstance(rd, Ensemble) else rd


def window_length(case, periods, duration, t_from, work_dir, n_slices=12, progress=None, replicas=1):
    """Reference DEM window runs of n_periods in `periods`, t-dagger `duration`, profiles averaged from t_from
    [t-dagger]; runs go to work_dir/p<n> (reused when their inputs match); replicas > 1: an ensemble per length,
    compared in units of the replica errors (work_dir/p<n>-x<replicas>). Returns one dict per length: n_periods,
    Lx [m], n_spheres, wall_s, se_u, se_sqrtT, se_phi (mean standard errors over the slices), max_overlap,
    rmsz_vs_longest (u/U, sqrt(T)/U and phi of A and B against the longest window) and se_u_x_sqrt_cost."""
    from ..workflow import RunSpec, run_workflow
    from .metrics import output_knobs, run_contact_stats
    knobs = output_knobs("reference", case, duration, int(round(duration / 0.25)))
    sfx = f"-x{replicas}" if replicas > 1 else ""
    specs = {n: RunSpec(case, "reference", "window", duration, Path(work_dir) / f"p{n}{sfx}", knobs, n_periods=n,
                        replicas=replicas) for n in periods}
    longest = max(periods)
    t0 = time.perf_counter()
    wf = run_workflow(specs, t_from_dagger=t_from, n_slices=n_slices, compare=[(n, longest) for n in periods],
                      quantities=("u_over_U", "sqrtT_over_U", "phi"),
                      step=_say_runs(progress, {n: f"reference window, {n} periods, t+ = {duration}"
                                                for n in periods}))
    rows = []
    for n in periods:
        rd, tab = wf.runs[n], wf.profiles[n].table
        mix = tab[tab.species == "mixture"]
        sp = tab[tab.species.isin(["A", "B"])]
        one = _one_run(rd)
        r = dict(n_periods=n, Lx=float(rd.scene.Lx), n_spheres=int(one.frame(0).x.shape[0]), replicas=replicas,
                 wall_s=_wall_s(rd, time.perf_counter() - t0), se_u=float(np.nanmean(mix.u_over_U_se)),
                 se_sqrtT=float(np.nanmean(mix.sqrtT_over_U_se)), se_phi=float(np.nanmean(sp.phi_se)),
                 max_overlap=run_contact_stats(one, 5)["max_overlap"])
        r["rmsz_vs_longest"] = rms_z(wf.vs_run[n, longest])[0]
        r["se_u_x_sqrt_cost"] = r["se_u"] * np.sqrt(r["wall_s"])
        rows.append(r)
    return rows


def side_walls(case, n_periods, duration, t_from, work_dir, n_slices=12, seed=12345, seed2=777, progress=None,
               replicas=1):
    """Side walls on/off: reference DEM window runs of n_periods with the flat side walls and without them
    (setting side_walls=false: z periodic with period Z), on two seeds each (the wall effect twice, and the
    seed-to-seed noise floor with and without walls), profiles averaged from t_from [t-dagger]; and the kinetic
    theory at each run's measured mean fractions with its side-wall terms (side_walls=sliding) and without them
    (side_walls=none), compared with both runs. Returns (runs, rows): one dict per run (seed, spheres, wall s,
    fractions) and one per comparison (rms z per quantity, theory differences, rms against the theory).
    replicas > 1: every run is an ensemble (base seeds seed and seed2) and z is in units of the replica errors."""
    from ..theory import TheoryOptions
    from ..workflow import RunSpec, run_workflow
    from .metrics import output_knobs
    variants = [("walls", True, seed), ("walls_seed2", True, seed2), ("no_walls", False, seed),
                ("no_walls_seed2", False, seed2)]
    specs, says = {}, {}
    for tag, walls, sd in variants:
        knobs = output_knobs("reference", case, duration, int(round(duration / 0.25)))
        if not walls:
            knobs["side_walls"] = False
        # the with-walls seed-12345 run is the window-length benchmark's p4 run (same knobs): reuse it
        name = f"p{n_periods}" if (walls and sd == 12345) else f"p{n_periods}_{tag}_s{sd}"
        if case.name != "test-II":
            name = f"{case.name}_{name}"
        if replicas > 1:
            name += f"-x{replicas}"
        specs[tag] = RunSpec(case, "reference", "window", duration, Path(work_dir) / name, knobs, sd, n_periods,
                             replicas=replicas)
        says[tag] = (f"reference window {n_periods} periods, side walls {'on' if walls else 'off'}, seed {sd}, "
                     f"t+ = {duration}")
    # the wall effect on two seeds, and the seed-to-seed noise with and without walls
    pairs = [("no_walls", "walls"), ("no_walls_seed2", "walls_seed2"), ("walls_seed2", "walls"),
             ("no_walls_seed2", "no_walls")]
    t0 = time.perf_counter()
    wf = run_workflow(specs, t_from_dagger=t_from, n_slices=n_slices, compare=pairs, quantities=QUANTITIES,
                      step=_say_runs(progress, says))
    runs = [dict(run=tag, side_walls=walls, seed=sd, replicas=replicas,
                 n_spheres=int(_one_run(wf.runs[tag]).frame(0).x.shape[0]),
                 wall_s=_wall_s(wf.runs[tag], time.perf_counter() - t0), nubar_A=wf.profiles[tag].nubar[0],
                 nubar_B=wf.profiles[tag].nubar[1]) for tag, walls, sd in variants]
    rows = []
    for a, b in pairs:
        z, per, zmax = rms_z(wf.vs_run[a, b])
        rows.append(dict(comparison=f"DEM {a} vs {b}", rms_z=z, max_abs_z=zmax, **per))
    # theory with and without its side-wall terms, at each run's own mean fractions
    theory = {(tag, opt): run_workflow({tag: wf.profiles[tag]}, theory=TheoryOptions(side_walls=opt), case=case)
              for tag in ("walls", "no_walls") for opt in ("sliding", "none")}
    cols = ("u_over_U", "sqrtT_over_U", "nu", "phi_A", "phi_B")
    for tag in ("walls", "no_walls"):
        a, b = theory[tag, "sliding"].theory.profiles, theory[tag, "none"].theory.profiles
        rows.append(dict(comparison=f"theory sliding vs none (nu of {tag})",
                         **{f"maxdiff_{c}": float(np.max(np.abs(a[c].values - b[c].values))) for c in cols}))
        for opt in ("sliding", "none"):
            r = theory[tag, opt].vs_theory[tag]
            rows.append(dict(comparison=f"DEM {tag} vs theory side_walls={opt}",
                             **{f"rmsdiff_{q}": float(d) for q, d in zip(r.quantity, r.rms_diff)},
                             **{f"rmsz_{q}": float(d) for q, d in zip(r.quantity, r.rms_z)}))
    return runs, rows


def track_window_variants(case, duration, contacts, n_frames, n_periods=4, seed=12345, seed2=777):
    """The window runs compared with a track run: list of (label, engine, knobs, seed, work-folder name).

    contacts: the track's contact knobs (granseg.engines.hooke.CONTACT_SETTINGS); n_frames: LIGGGHTS window frames
    over `duration` [t-dagger]. The reference runs use the knobs and folder names of bench_scene's window-length
    and side-wall benchmarks, so their t-dagger 250 runs are reused."""
    from .metrics import output_knobs
    n = n_periods
    prefix = "" if case.name == "test-II" else f"{case.name}_"
    ref_knobs = _reference_knobs(case, duration, n_frames)
    t_tag = "" if duration == 250 else f"_t{duration:g}"
    lig_name = f"{prefix}p{n}{t_tag}_liggghts_" + "_".join(f"{k}{v}" for k, v in sorted(contacts.items()))
    return [
        ("window liggghts, track contacts", "liggghts",
         {**contacts, **output_knobs("liggghts", case, duration, n_frames)}, seed, lig_name),
        ("window reference", "reference", ref_knobs, seed, f"{prefix}p{n}{t_tag}"),
        ("window reference seed2", "reference", ref_knobs, seed2,
         f"{prefix}p{n}_walls_seed2_s{seed2}" if not t_tag else f"{prefix}p{n}{t_tag}_s{seed2}"),
    ]


def _reference_knobs(case, duration, n_frames):
    """Reference DEM window knobs: frames every 0.25 t-dagger (as the side-wall bench), or n_frames if more."""
    from .metrics import output_knobs
    return output_knobs("reference", case, duration, max(n_frames, int(round(duration / 0.25))))


def window_vs_track(track_path, work_dir, n_periods=4, t_from=None, n_slices=12, seed=12345, seed2=777,
                    progress=None):
    """Compare a finished full-track run with periodic-window runs of the same case, duration and span.

    track_path: run directory of a complete LIGGGHTS track run. work_dir: where the window runs go (reused when
    their inputs match). t_from [t-dagger]: start of the averaging span (default: the second half of the track
    run). Returns dict: case, t_dagger, t_from, t_half, contacts (the track's contact knobs), runs (one dict per
    run: cost and mean fractions), rows (one dict per comparison: rms_z, max_abs_z, z_<q> and rmsdiff_<q>),
    profiles {label: profiles table}, metas {label: analysis meta}. Raises GransegError for a run that is not a
    finished track.
    """
    from ..analysis.run import open_run, run_profiles
    from ..engines.hooke import CONTACT_SCHEMA
    CONTACT_KNOBS = CONTACT_SCHEMA.defaults()
    from ..errors import GransegError, RunDirError
    from ..workflow import RunSpec, run_workflow
    from .metrics import run_contact_stats
    track, _ = open_run(track_path)
    try:
        track.scene.loop_geometry()     # only a scene with the race-track loop has one
    except RunDirError:
        raise GransegError(f"{track_path} is a '{track.scene.kind}' run -- fix: pass a finished full-track run "
                           "(granseg run CASE --scene track ...)") from None
    if track.status != "complete":
        raise GransegError(f"{track_path} is a run with status '{track.status}' -- fix: pass a finished full-track "
                           "run (granseg run CASE --scene track ...)")
    case = track.case
    duration = float(track.record["t_dagger"])
    t_from = 0.5 * duration if t_from is None else float(t_from)
    knobs = track.record["knobs"]
    contacts = {k: v for k, v in knobs.items() if k in CONTACT_KNOBS and v is not None}
    n_frames = max(2, track.n_frames - 1)          # the windows get the track's frame rate
    says = {}
    say = _say_runs(progress, says)
    specs = {}
    for label, engine, kn, sd, name in track_window_variants(case, duration, contacts, n_frames, n_periods, seed,
                                                             seed2):
        says[label] = f"{label}: {engine} window {n_periods} periods, seed {sd}, t+ = {duration:g}"
        specs[label] = RunSpec(case, engine, "window", duration, Path(work_dir) / name, kn, sd, n_periods)
    avg = dict(t_from_dagger=t_from, n_slices=n_slices)
    wf = run_workflow({**specs, "track": track}, step=say, **avg)
    # the track's own mean fractions in its observation window differ from the window's (Fig 6) ones: a window at
    # the track's local fractions separates the density difference from the streamwise development
    local = _with_window_fractions(case, *wf.profiles["track"].nubar)
    label = "window reference, track's local nu"
    says[label] = (f"{label}: reference window {n_periods} periods, nu_A {local.species[0].nu_window:.4f}, "
                   f"nu_B {local.species[1].nu_window:.4f}, seed {seed}")
    local_wf = run_workflow({label: RunSpec(local, "reference", "window", duration,
                                            Path(work_dir) / f"{local.name}_p{n_periods}_t{duration:g}_s{seed}",
                                            _reference_knobs(local, duration, n_frames), seed, n_periods)},
                            step=say, **avg)
    half = 0.5 * (t_from + duration)
    halves = {"first": run_profiles(track.path, t_from_dagger=t_from, t_to_dagger=half, n_slices=n_slices),
              "second": run_profiles(track.path, t_from_dagger=half, n_slices=n_slices)}
    order = [*specs, "track", label]
    results = {**wf.profiles, **local_wf.profiles}
    rds = {**wf.runs, **local_wf.runs}
    pairs = [("track", "window liggghts, track contacts"), ("track", "window reference"),
             ("track", "window reference, track's local nu"),
             ("window liggghts, track contacts", "window reference"), ("window reference seed2", "window reference"),
             ("second", "first")]
    cmp = run_workflow({**{k: results[k] for k in order}, **halves}, compare=pairs, quantities=QUANTITIES).vs_run
    runs = []
    for k in order:
        rd, res = rds[k], results[k]
        wall = float(rd.record.get("stats", {}).get("wall_time_s") or np.nan)
        stats = run_contact_stats(rd, 5)
        runs.append(dict(run=k, engine=rd.record["engine"], scene=rd.scene.kind, seed=rd.record["seed"],
                         n_spheres=int(rd.frame(0).x.shape[0]), np=int(rd.record["knobs"].get("np") or 1),
                         wall_s=wall, wall_s_per_tdagger=wall / float(rd.record["t_dagger"]),
                         nubar_A=res.nubar[0], nubar_B=res.nubar[1],
                         max_overlap=stats["max_overlap"], multi_contact_fraction=stats["multi_contact_fraction"]))
    rows = []
    for a, b in pairs:
        z, per, zmax = rms_z(cmp[a, b])
        name = f"{a} vs {b}" if a != "second" else f"track t+ {half:g}-{duration:g} vs {t_from:g}-{half:g}"
        rows.append(dict(comparison=name, rms_z=z, max_abs_z=zmax, **per))
    return dict(case=case.name, t_dagger=duration, t_from=t_from, t_half=half, n_periods=n_periods,
                n_slices=n_slices, track_run=str(track.path), contacts=contacts, runs=runs, rows=rows,
                profiles={k: results[k].table for k in order}, metas={k: results[k].meta for k in order})


def _with_window_fractions(case, nu_A, nu_B):
    """Copy of `case` whose window volume fractions (nu_window, Fig 6) are nu_A, nu_B (rounded to 1e-4)."""
    from ..cases import Case
    d = case.to_dict()
    nus = (round(float(nu_A), 4), round(float(nu_B), 4))
    keys = list(d["species"])
    for k, nu in zip(keys, nus):
        d["species"][k] = dict(d["species"][k], nu_window=nu)
    d["name"] = f"{case.name}-nuw{nus[0]:.4f}-{nus[1]:.4f}"
    return Case.from_dict(d)


def plot_window_vs_track(result, path):
    """Fig 6-style overlay of the track and the two first window runs of a window_vs_track result (PNG)."""
    from ..engines.hooke import CONTACT_SCHEMA
    CONTACT_KNOBS = CONTACT_SCHEMA.defaults()
    from ..figures import plot_compare
    changed = {k: v for k, v in result["contacts"].items() if v != CONTACT_KNOBS[k]}
    legend = (("track", {"engine": "liggghts", **changed}), ("window liggghts, track contacts", changed),
              ("window reference", {}), ("window reference, track's local nu", {}))
    return plot_compare([(result["profiles"][k], {**result["metas"][k], "engine": k, "scene": "", "knobs_set": ks})
                         for k, ks in legend], path,
                        scene_title="Full track (observation window x1..x2) against the periodic window")


def write_window_vs_track(result, out_dir, tag=""):
    """Write a window_vs_track result to out_dir: scene_window_vs_track<tag>.csv (one row per comparison), .json
    (runs, rows and the profiles) and .png (plot_window_vs_track). Returns the three paths."""
    import json
    import time

    from .calibrate import write_csv
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = out_dir / f"scene_window_vs_track{tag}"
    csv = write_csv(stem.with_suffix(".csv"), result["rows"])
    png = plot_window_vs_track(result, stem.with_suffix(".png"))
    out = {k: v for k, v in result.items() if k not in ("profiles", "metas")}
    out.update(benchmark="periodic window vs full track, developed profiles",
               date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               profiles={k: v.to_dict(orient="list") for k, v in result["profiles"].items()})
    js = stem.with_suffix(".json")
    js.write_text(json.dumps(out, indent=1, default=float))
    return csv, js, png


def format_window_vs_track(result):
    """Text table of a window_vs_track result: one line per run (cost, fractions), one per comparison."""
    lines = [f"{result['case']}: track vs {result['n_periods']}-period window, t+ {result['t_from']:g}-"
             f"{result['t_dagger']:g}, {result['n_slices']} slices"]
    for r in result["runs"]:
        lines.append(f"  {r['run']:32s} {r['engine']:9s} N={r['n_spheres']:6d} np={r['np']} "
                     f"{r['wall_s_per_tdagger']:9.4g} s/t+  nubar A {r['nubar_A']:.4f} B {r['nubar_B']:.4f}  "
                     f"max overlap {100 * r['max_overlap']:.3g} %")
    for r in result["rows"]:
        per = "  ".join(f"{k[2:]} {v:.3g}" for k, v in r.items() if k.startswith("z_"))
        lines.append(f"  {r['comparison']:58s} rms z {r['rms_z']:6.3g}  ({per})")
    return "\n".join(lines)
