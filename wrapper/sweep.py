"""Parameter sweeps: the cartesian product of `--vary KEY=V1,V2,...` values, each point an ensemble of replicas,
every replica of every point one Dask task (granseg.execution), gathered into one tidy results table and plots.

Keys are case fields as in case files and `--set` (`species.B.nu_window`, `experiment.U`,
`pairs.acrylic-acrylic.e`, `cell.Y`, ...) or engine settings (`overlap_tolerance`, `speed_limit_U`, ...): a key whose
first part names a table of the case is a case field, any other is a setting of the engine.

Layout of a sweep folder::

    OUT/sweep.json                          case, engine, the varied keys and values, the points, the command
    OUT/points/p000-KEY=V-KEY=V/            one ensemble per point (granseg.ensemble): replica-000/, ...
    OUT/results.csv (+ results.parquet)     one row per point: varied values, status, headline numbers, errors, theory
    OUT/plots/vs-KEY.png                    each headline against each varied key (simulation and theory)
    OUT/plots/map-seg_B.png                 for two varied keys: the segregation measure over both

Every value is checked before anything runs (each point's case is validated and each point preflighted like one
run). Running the same command again resumes the sweep: finished replicas are reused, the others run.
"""
from __future__ import annotations

import itertools
import json
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

from .errors import GransegError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

FORMAT = "granseg-sweep/1"
RECORD = "sweep.json"
#: top-level tables of a case: a --vary key starting with one of them is a case field
CASE_TABLES = ("experiment", "species", "cell", "walls", "materials", "pairs")


@dataclass
class Vary:
    """One varied key: its name, the values as given (text) and as used (case fields: TOML-typed; settings:
    the text, which the engine converts and checks), and whether it is a case field or an engine setting."""
    key: str
    texts: list
    values: list
    kind: str   # "case" or "setting"


def _typed(text):
    """A --vary value as TOML reads it (0.05 -> float, 3 -> int, true -> bool); anything else stays text."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_vary(items, settings=None):
    """['KEY=V1,V2,...', ...] -> [Vary]. Raises GransegError naming the --vary at fault and the fix.
    settings: the --set settings (a key may not be both varied and set)."""
    if not items:
        raise GransegError("granseg sweep needs at least one --vary KEY=V1,V2,...; fix: e.g. --vary "
                           "experiment.U=0.8,1.0")
    out, seen = [], set()
    for item in items:
        key, eq, rest = str(item).partition("=")
        key = key.strip()
        if not eq or not key:
            raise GransegError(f"--vary {item!r}: expected KEY=V1,V2,... ; fix: e.g. --vary species.B.nu_window="
                               "0.03,0.05")
        if not re.fullmatch(r"[A-Za-z0-9_.\-]+", key) or key.startswith(".") or key.endswith(".") or ".." in key:
            raise GransegError(f"--vary {key!r}: not a case field or setting name (letters, digits, _ - and dots "
                               "between parts); fix: use a key as in case files, e.g. experiment.U")
        if key in seen:
            raise GransegError(f"--vary {key} is given twice; fix: give all its values in one --vary {key}=V1,V2")
        seen.add(key)
        if settings and key in settings:
            raise GransegError(f"--vary {key} and --set {key} both given; fix: remove one of them")
        texts = [t.strip() for t in rest.split(",")]
        if not rest.strip() or any(not t for t in texts):
            raise GransegError(f"--vary {item!r}: an empty value; fix: give values separated by commas, e.g. "
                               f"--vary {key}=0.8,1.0")
        if len(set(texts)) != len(texts):
            dup = next(t for t in texts if texts.count(t) > 1)
            raise GransegError(f"--vary {key}: value {dup} is given twice; fix: list each value once")
        top = key.split(".", 1)[0]
        if top in CASE_TABLES:
            if "." not in key:
                raise GransegError(f"--vary {key}: names the whole [{key}] table; fix: name one field, e.g. "
                                   + {"experiment": "experiment.U", "species": "species.B.nu_window",
                                      "pairs": "pairs.acrylic-acrylic.e"}.get(key, f"{key}.FIELD"))
            out.append(Vary(key, texts, [_typed(t) for t in texts], "case"))
        else:
            out.append(Vary(key, texts, list(texts), "setting"))
    return out


def _override(key, value):
    """'species.B.nu_window', 0.05 -> {'species': {'B': {'nu_window': 0.05}}}."""
    d = value
    for part in reversed(key.split(".")):
        d = {part: d}
    return d


def _safe(text):
    """A value as it may appear in a folder name."""
    return re.sub(r"[^A-Za-z0-9_.+\-]", "_", str(text))


@dataclass
class Point:
    """One point of a sweep: its index, the varied values (key -> text), its case, settings and folder name."""
    index: int
    texts: dict
    case: object
    knobs: dict
    name: str
    ensemble: object = None
    tasks: list = field(default_factory=list)


def plan_points(case_source, varies, engine, knobs=None, scene_kind="window", t_dagger=None, seed=12345,
                n_periods=None, oversubscribe=False):
    """Every point of the sweep (cartesian product, first key slowest), each case validated and each point
    preflighted like one run (settings, duration, sizes, binary), before anything is written. Raises
    GransegError naming the --vary value at fault."""
    from .cases import _merge, load_case
    from .runner import preflight
    from .engines import get_engine
    knobs = dict(knobs or {})
    points = []
    for i, combo in enumerate(itertools.product(*[range(len(v.texts)) for v in varies])):
        over, kn, texts = {}, dict(knobs), {}
        for v, j in zip(varies, combo):
            texts[v.key] = v.texts[j]
            if v.kind == "case":
                over = _merge(over, _override(v.key, v.values[j]))
            else:
                kn[v.key] = v.values[j]
        where = ", ".join(f"{k}={t}" for k, t in texts.items())
        try:
            case = load_case(case_source, over or None)
        except GransegError as exc:
            if not over:
                raise
            raise GransegError(f"--vary point {where}: {exc}") from None
        eng = get_engine(engine)
        kn = {**eng.scene_knobs(scene_kind), **kn}
        try:
            preflight(case, engine, scene_kind, t_dagger, kn, seed, n_periods, progress=False,
                      oversubscribe=oversubscribe, check_binary=(i == 0))
        except GransegError as exc:
            raise GransegError(f"--vary point {where}: {exc}") from None
        name = f"p{i:03d}-" + "-".join(f"{k}={_safe(t)}" for k, t in texts.items())
        points.append(Point(i, texts, case, kn, name))
    return points


def sweep_key(points, varies, engine, knobs, scene_kind, t_dagger, seed, n_replicas, n_periods):
    """Hash of what makes a sweep (its points' cases, so an edited case file is another sweep)."""
    import hashlib
    d = {"cases": [p.case.digest() for p in points], "vary": [[v.key, v.texts] for v in varies], "engine": engine,
         "knobs": knobs,
         "scene": scene_kind, "t_dagger": t_dagger, "seed": seed, "n": n_replicas, "n_periods": n_periods}
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:20]


@dataclass
class Sweep:
    """A planned (or finished) sweep: its folder, varied keys, points, and after `run_sweep` the outcomes and the
    results table."""
    path: Path
    varies: list
    points: list
    record: dict
    outcomes: list = field(default_factory=list)
    results: object = None
    files: list = field(default_factory=list)

    @property
    def failed_points(self):
        """Names of the points whose ensemble is not complete (after run_sweep)."""
        if self.results is None:
            return []
        return list(self.results.loc[self.results.status != "complete", "point"])


def plan_sweep(case_source, varies, engine, out, n_replicas=1, knobs=None, scene_kind="window", t_dagger=None,
               seed=12345, n_periods=None, command=None, oversubscribe=False):
    """Check every point, claim `out` and plan one ensemble per point (granseg.ensemble.plan_ensemble). A folder
    holding the same sweep (same case, keys, values, engine, settings, duration, seed, replicas) is resumed.
    Returns a Sweep whose points carry their Ensemble and RunTasks."""
    from .ensemble import plan_ensemble
    from .outdir import check_claim, claim, note_written
    from .engines.settings import check_duration, check_seed
    if isinstance(n_replicas, bool) or not isinstance(n_replicas, int) or n_replicas < 1:
        raise GransegError(f"--replicas = {n_replicas!r} must be a whole number >= 1; fix: use e.g. --replicas 4")
    t_dagger = None if t_dagger is None else check_duration(t_dagger)
    seed = check_seed(seed)
    points = plan_points(case_source, varies, engine, knobs, scene_kind, t_dagger, seed, n_periods, oversubscribe)
    key = sweep_key(points, varies, engine, knobs, scene_kind, t_dagger, seed, n_replicas, n_periods)
    out = Path(out)
    check_claim(out, overwrite=True, busy_file=RECORD)
    from .outdir import read_manifest
    man = read_manifest(out) if out.is_dir() else None
    if man and man.get("entries") and man.get("kind") != "sweep":
        raise GransegError(f"--out {out} holds a granseg {man.get('kind')} folder, not a sweep -- fix: choose "
                           "another --out folder")
    rp = out / RECORD
    if rp.is_file():
        try:
            old = json.loads(rp.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            old = {}
        if not isinstance(old, dict) or old.get("key") != key:
            raise GransegError(f"--out {out} holds another sweep (different case, --vary values, engine, settings, "
                               "duration, seed or replicas) -- fix: choose another --out folder, or run that "
                               "sweep's own command to resume it")
    from .outdir import now_iso
    path = claim(out, "sweep", busy_file=None)
    cmd = list(command if command is not None else sys.argv)
    record = {"format": FORMAT, "key": key, "case_source": str(case_source), "case_name": points[0].case.name,
              "engine": engine, "scene_kind": scene_kind, "t_dagger": t_dagger, "seed": seed,
              "n_replicas": n_replicas, "n_periods": n_periods, "knobs_set": dict(knobs or {}),
              "vary": [{"key": v.key, "values": v.texts, "kind": v.kind} for v in varies],
              "points": [{"name": p.name, "values": p.texts} for p in points], "command": cmd, "created": now_iso()}
    if rp.is_file():
        record["created"] = json.loads(rp.read_text()).get("created", record["created"])
    from .rundir import atomic_write_text
    atomic_write_text(rp, json.dumps(record, indent=1))
    note_written(rp)
    pdir = claim(path / "points", "sweep-points")
    for p in points:
        p.ensemble, p.tasks = plan_ensemble(p.case, engine, n_replicas, scene_kind, t_dagger, pdir / p.name,
                                            knobs=p.knobs, seed=seed, n_periods=n_periods, command=cmd,
                                            case_source=case_source, oversubscribe=oversubscribe)
    return Sweep(path, varies, points, record)


def run_sweep(case_source, varies, engine, out, n_replicas=1, knobs=None, scene_kind="window", t_dagger=None,
              seed=12345, n_periods=None, execution=None, progress=True, command=None, t_from_dagger=None,
              n_slices=20, oversubscribe=False):
    """Plan the sweep (plan_sweep), run every replica of every point in one granseg.execution.run_tasks call
    (one progress bar; a failed task is reported and the others go on), then gather the results from the run
    directories (gather) and write the table and plots. Returns the Sweep."""
    from .execution import outcome_table, run_tasks
    sw = plan_sweep(case_source, varies, engine, out, n_replicas, knobs, scene_kind, t_dagger, seed, n_periods,
                    command, oversubscribe)
    tasks = [t for p in sw.points for t in p.tasks]
    sw.outcomes = run_tasks(tasks, execution, progress=progress, desc=f"{sw.path.name}: runs")
    by_path = {str(Path(o.path)): o for o in sw.outcomes}
    for p in sw.points:
        mine = [by_path[str(Path(t.out))] for t in p.tasks if str(Path(t.out)) in by_path]
        p.ensemble.log(event="sweep", outcomes=outcome_table(mine), status=p.ensemble.describe_status())
    sw.results = gather(sw, t_from_dagger=t_from_dagger, n_slices=n_slices)
    sw.files = write_results(sw)
    return sw


def _point_row(p, t_from_dagger, n_slices):
    """One results row of point `p` (its ensemble finished or not): headline per complete replica, their mean
    and error, the theory at the measured mean fractions."""
    from .analysis.headline import NAMES, combine_headlines, headline, positions, theory_headline
    from .analysis.run import run_profiles
    ens = p.ensemble
    row = {"point": p.name, **p.texts, "status": ens.status, "n_replicas": 0,
           "n_replicas_planned": ens.n_replicas, "error": "none", "t_from_dagger": math.nan,
           "t_to_dagger": math.nan}
    heads, nubars, steady, at, notes = [], [], [], None, []
    for rd in ens.replicas(complete_only=True):
        try:
            res = run_profiles(rd.path, t_from_dagger=t_from_dagger, n_slices=n_slices)
        except GransegError as exc:
            notes.append(f"{rd.path.name}: {exc}")
            continue
        heads.append(headline(res))
        nubars.append(res.nubar)
        steady.append(bool(res.meta.get("steady")))
        at = at or positions(res.table)
        row["t_from_dagger"], row["t_to_dagger"] = res.t_from_dagger, res.t_to_dagger
    h, kind = combine_headlines(heads)
    row.update(n_replicas=len(heads), n_steady=sum(steady), error=kind, **h)
    th = {f"theory_{n}": math.nan for n in NAMES}
    if nubars:
        import numpy as np
        from .theory import solve_window
        nu = tuple(float(np.mean([nb[i] for nb in nubars])) for i in (0, 1))
        try:
            th = {f"theory_{k}": v for k, v in
                  theory_headline(solve_window(p.case, nu=nu).profiles, p.case, at).items()}
        except Exception as exc:    # noqa: BLE001 -- a theory that fails at one point must not lose the table
            notes.append(f"theory: {exc if isinstance(exc, GransegError) else repr(exc)}")
    row.update(th)
    if ens.status != "complete":
        states = ens.replica_states()
        msgs = []
        for rp, st in zip(ens.replica_paths, states):
            if st != "complete":
                msg = ""
                try:
                    from .rundir import RunDir
                    msg = (RunDir.open(rp).record.get("message") or "").splitlines()[0]
                except (GransegError, IndexError):
                    pass
                msgs.append(f"{rp.name} {st}{': ' + msg if msg else ''}")
        notes = msgs + notes
    row["notes"] = "; ".join(notes)
    return row


def gather(sw, t_from_dagger=None, n_slices=20):
    """The results table (pandas DataFrame, one row per point) read from the points' run directories: varied
    values, status, n_replicas (used) and n_replicas_planned, n_steady (replicas whose profiles pass the
    steadiness check: first vs second half of the averaging window), error ("replica": between-replica standard errors;
    "block": one run's block errors), the averaging window, each headline and its _se, theory_<headline>,
    notes (failed replicas, theory failures)."""
    import pandas as pd
    rows = [_point_row(p, t_from_dagger, n_slices) for p in sw.points]
    df = pd.DataFrame(rows)
    for v in sw.varies:      # numeric keys as numbers in the table
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v.values):
            df[v.key] = [float(x) for x in (v.values[v.texts.index(t)] for t in df[v.key])]
        elif v.kind == "setting":
            conv = [_typed(t) for t in df[v.key]]
            if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in conv):
                df[v.key] = [float(x) for x in conv]
    return df


def write_results(sw):
    """Write OUT/results.csv (+ results.parquet when pyarrow is importable) and the plots; returns the paths."""
    from .outdir import note_written
    files = []
    csv = sw.path / "results.csv"
    sw.results.to_csv(csv, index=False, float_format="%.8g")
    note_written(csv)
    files.append(csv)
    try:
        import pyarrow  # noqa: F401 -- optional: parquet only when the user has it
    except ImportError:
        pass
    else:
        pq = sw.path / "results.parquet"
        sw.results.to_parquet(pq, index=False)
        note_written(pq)
        files.append(pq)
    files += plot_sweep(sw.results, [v.key for v in sw.varies], sw.path / "plots", title=_title(sw))
    return files


def _title(sw):
    r = sw.record
    n = r.get("n_replicas", 1)
    err = f"errors: between {n} replicas" if n > 1 else "errors: block (time) of one run"
    dur = r.get("t_dagger") or (sw.points[0].ensemble.record.get("t_dagger") if sw.points[0].ensemble else None)
    return (f"{r.get('case_name')} {r.get('scene_kind')}, {r.get('engine')}"
            + (f", t-dagger {dur:g}" if dur else "") + f"; {err}; lines: theory at the measured mean fractions")


def _axis_values(series):
    """x positions of a varied key's values: the numbers themselves, or 0, 1, ... for text values (with labels)."""
    import numpy as np
    vals = list(dict.fromkeys(series))
    if all(isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool) for v in vals):
        return {v: float(v) for v in vals}, None
    return {v: float(i) for i, v in enumerate(vals)}, [str(v) for v in vals]


def plot_sweep(df, keys, out_dir, title=""):
    """Plots of a results table: plots/vs-KEY.png for each varied key (every headline against it: simulation
    with error bars, theory as dashed lines; one colour per value of the other keys) and, for two varied keys,
    plots/map-seg_B.png (the segregation measure over both keys, simulation and theory). Returns the paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from .analysis.headline import LABELS, NAMES
    from .outdir import claim, note_written
    out_dir = claim(out_dir, "plots", option="plots folder")
    files = []
    for key in keys:
        xmap, xlabels = _axis_values(df[key])
        others = [k for k in keys if k != key]
        groups = list(df.groupby(others, sort=False)) if others else [((), df)]
        ncol = 4
        nrow = math.ceil(len(NAMES) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.0 * ncol, 3.0 * nrow), squeeze=False)
        for k, name in enumerate(NAMES):
            ax = axes.flat[k]
            for g, (gkey, d) in enumerate(groups):
                gkey = gkey if isinstance(gkey, tuple) else (gkey,)
                lab = ", ".join(f"{o}={v:g}" if isinstance(v, float) else f"{o}={v}" for o, v in zip(others, gkey))
                c = f"C{g % 10}"
                d = d.assign(_x=[xmap[v] for v in d[key]]).sort_values("_x")
                ax.errorbar(d._x, d[name], yerr=d[name + "_se"], fmt="o", color=c, capsize=3, ms=4,
                            label=(lab + " " if lab else "") + "simulation")
                ax.plot(d._x, d["theory_" + name], "--", color=c, lw=1.2, label=(lab + " " if lab else "") + "theory")
            ax.set_title(LABELS[name], fontsize=9)
            ax.set_xlabel(key, fontsize=8)
            if xlabels:
                ax.set_xticks(range(len(xlabels)), xlabels)
            ax.tick_params(labelsize=7)
        for ax in axes.flat[len(NAMES):]:
            ax.axis("off")
        handles, labels = axes.flat[0].get_legend_handles_labels()
        if len(NAMES) < nrow * ncol:    # the legend in the free panel
            axes.flat[len(NAMES)].legend(handles, labels, loc="center", fontsize=7, frameon=False)
        else:
            axes.flat[0].legend(fontsize=6)
        fig.suptitle(title, fontsize=9)
        fig.tight_layout()
        path = out_dir / f"vs-{_safe(key)}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        note_written(path)
        files.append(path)
    if len(keys) == 2:
        files.append(_plot_map(df, keys, out_dir, title, plt, np))
    return files


def _plot_map(df, keys, out_dir, title, plt, np):
    """The segregation measure seg_B over two varied keys: simulation (value and error in each cell) and theory."""
    from .analysis.headline import LABELS
    from .outdir import note_written
    kx, ky = keys[1], keys[0]
    xs, ys = list(dict.fromkeys(df[kx])), list(dict.fromkeys(df[ky]))
    sim, se, th = (np.full((len(ys), len(xs)), np.nan) for _ in range(3))
    for _, r in df.iterrows():
        i, j = ys.index(r[ky]), xs.index(r[kx])
        sim[i, j], se[i, j], th[i, j] = r["seg_B"], r["seg_B_se"], r["theory_seg_B"]
    both = np.concatenate([sim[np.isfinite(sim)], th[np.isfinite(th)]])
    lim = float(np.max(np.abs(both))) if both.size else 1.0
    lim = lim or 1.0
    fig, axes = plt.subplots(1, 2, figsize=(4.0 + 1.2 * len(xs) * 2, 1.6 + 0.9 * len(ys)), squeeze=False)
    for ax, m, what in ((axes[0, 0], sim, "simulation"), (axes[0, 1], th, "theory")):
        im = ax.imshow(m, origin="lower", cmap="RdBu_r", vmin=-lim, vmax=lim, aspect="auto")
        for i in range(len(ys)):
            for j in range(len(xs)):
                txt = "n/a" if not np.isfinite(m[i, j]) else (
                    f"{m[i, j]:.3f}\n+-{se[i, j]:.3f}" if what == "simulation" and np.isfinite(se[i, j])
                    else f"{m[i, j]:.3f}")
                dark = np.isfinite(m[i, j]) and abs(m[i, j]) > 0.6 * lim    # light text on dark cells
                ax.text(j, i, txt, ha="center", va="center", fontsize=8, color="w" if dark else "k")
        ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys])
        ax.set_xlabel(kx)
        ax.set_ylabel(ky)
        ax.set_title(f"{what}: {LABELS['seg_B']}", fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    path = out_dir / "map-seg_B.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    note_written(path)
    return path
