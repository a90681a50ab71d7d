"""Gravity histories: the body acceleration g(t) [m/s^2] on the grains, in the scene's axes (window: x along the flow,
y across the gap, z across the depth; the track uses the same y and z), for the aircraft's parabola (section 4).

A `GravityHistory` is a table of knots (times [s], g [m/s^2]) read as piecewise linear between knots and constant
before the first and after the last. Every engine evaluates the same history:

- the reference DEM takes the table and integrates it exactly between knots (reference_dem.simulate);
- LIGGGHTS evaluates it as an equal-style formula (`expressions`): a sum of ramps through the knots, and for the
  parabola model the exact sum of sinusoids its table samples (the table then differs from the formula by at most
  `sampling_error`, recorded).

Built-ins:
    constant(g)               one knot
    parabola(...)             a pull-up at pull_mag along pull_dir, a linear transition, then reduced gravity with
                              band-limited random fluctuations of a given peak-to-peak amplitude (seeded)
    from_table(path)          a measured record: columns t, gx, gy, gz (CSV or whitespace), '#' comments
A case file's optional `[gravity]` table selects one (`from_case_dict`; docs/gravity.md).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import GransegError

MODELS = ("none", "constant", "table", "parabola")
#: knots per period of the highest fluctuation frequency in the parabola's table: a sinusoid sampled at h = T/40
#: and read linearly is off by at most (2 pi / 40)^2 / 8 = 0.3 % of its amplitude
SAMPLES_PER_PERIOD = 40
#: sinusoids per axis in the parabola's fluctuations
N_WAVES = 12


class GravityHistory:
    """g(t) [m/s^2] at knots `times` (M,) [s] (strictly increasing), `g` (M, 3); piecewise linear between knots,
    constant outside. `model`/`params` say where it came from (to_record/from_record rebuild it); `waves` (for the
    parabola: amplitude (K, 3) [m/s^2], frequency (K,) [Hz], phase (K, 3) [rad]) and `base` (a coarse table) give
    the exact form the table samples: g_exact(t) = base(t) + sum_k a_k sin(2 pi f_k t + phi_k)."""

    def __init__(self, times, g, model="table", params=None, base=None, waves=None, shift=0.0):
        t = np.atleast_1d(np.asarray(times, dtype=float))
        g = np.asarray(g, dtype=float).reshape(len(t), 3)
        if len(t) == 0:
            raise GransegError("gravity history: no knots; fix: give at least one row t, gx, gy, gz")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(g))):
            raise GransegError("gravity history: non-finite time or acceleration; fix: give finite numbers")
        if np.any(np.diff(t) <= 0):
            raise GransegError("gravity history: times must increase strictly; fix: sort the rows, drop repeats")
        self.times, self.g = t, g
        self.model, self.params = model, dict(params or {})
        self.base, self.waves, self.shift = base, waves, float(shift)

    # ---- evaluation
    def at(self, t):
        """g at time(s) t [s]: (3,) for a scalar, (n, 3) for an array."""
        tt = np.asarray(t, dtype=float)
        out = np.stack([np.interp(tt, self.times, self.g[:, c]) for c in range(3)], axis=-1)
        return out

    def exact(self, t):
        """The exact form the table samples (base + sinusoids) at time(s) t [s]; the table itself without waves."""
        if self.waves is None:
            return self.at(t)
        tt = np.asarray(t, dtype=float)
        bt, bg = self.base
        out = np.stack([np.interp(tt, bt, bg[:, c]) for c in range(3)], axis=-1)
        amp, f, ph = self.waves
        arg = 2 * np.pi * f[:, None] * tt.reshape(-1)[None, :]          # (K, n)
        s = np.einsum("kc,kcn->nc", amp, np.sin(arg[:, None, :] + ph[:, :, None]))
        return out + s.reshape(out.shape)

    @property
    def max_norm(self):
        """Largest |g| [m/s^2] (at a knot: |g| of a piecewise-linear g peaks at knots)."""
        return float(np.max(np.linalg.norm(self.g, axis=1)))

    @property
    def end(self):
        """Time of the last knot [s]."""
        return float(self.times[-1])

    @property
    def is_zero(self):
        return not np.any(self.g) and self.waves is None

    def sampling_error(self):
        """Largest |table - exact| [m/s^2] on a grid 8x finer than the knots (0 without waves)."""
        if self.waves is None:
            return 0.0
        tt = np.linspace(self.times[0], self.times[-1], 8 * len(self.times) + 1)
        return float(np.max(np.abs(self.at(tt) - self.exact(tt))))

    def kernel_table(self):
        """(M, 4) float64 rows (t, gx, gy, gz) for reference_dem.simulate."""
        return np.ascontiguousarray(np.column_stack([self.times, self.g]), dtype=np.float64)

    # ---- transforms
    def shifted(self, t0):
        """The history from t0 [s] on, with t0 as the new zero (for a continuation from another run's time t0)."""
        t0 = float(t0)
        keep = self.times > t0
        times = np.concatenate([[0.0], self.times[keep] - t0])
        g = np.vstack([self.at(t0)[None, :], self.g[keep]])
        base = waves = None
        if self.waves is not None:
            bt, bg = self.base
            bk = bt > t0
            base = (np.concatenate([[0.0], bt[bk] - t0]),
                    np.vstack([np.array([np.interp(t0, bt, bg[:, c]) for c in range(3)])[None, :], bg[bk]]))
            amp, f, ph = self.waves
            waves = (amp, f, ph + 2 * np.pi * f[:, None] * t0)
        return GravityHistory(times, g, self.model, self.params, base, waves, self.shift + t0)

    # ---- description and record
    def describe(self):
        """One line for logs and `granseg case show`."""
        p = self.params
        if self.model == "constant":
            s = f"constant g = ({', '.join(f'{c:.6g}' for c in self.g[0])}) m/s^2"
        elif self.model == "parabola":
            s = (f"parabola: pull {p['pull_mag']:g} m/s^2 along {tuple(p['pull_dir'])} for {p['pull_duration']:g} s, "
                 f"transition {p['transition']:g} s, then reduced gravity with fluctuations {p['jitter_pp']:g} m/s^2 "
                 f"peak to peak in {p['band'][0]:g}-{p['band'][1]:g} Hz (seed {p['seed']}), {len(self.times)} knots "
                 f"to {self.end + self.shift:g} s")
        else:
            src = f" from {p['file']}" if p.get("file") else ""
            s = f"table{src}: {len(self.times)} knots, {self.times[0] + self.shift:g}-{self.end + self.shift:g} s, " \
                f"max |g| {self.max_norm:.4g} m/s^2"
        return s + (f", from t = {self.shift:g} s on" if self.shift else "")

    def to_record(self):
        """JSON-able dict: the model and its parameters (the parabola is rebuilt from its seed) or the table."""
        rec = {"model": self.model, "params": _jsonable(self.params), "shift_s": self.shift,
               "max_norm": self.max_norm, "n_knots": int(len(self.times))}
        if self.model in ("table", "constant"):
            rec["times"] = (self.times + 0.0).tolist()
            rec["g"] = self.g.tolist()
        if self.waves is not None:
            rec["sampling_error"] = self.sampling_error()
        return rec

    @classmethod
    def from_record(cls, d):
        """Inverse of to_record."""
        model = d.get("model")
        if model == "parabola":
            h = parabola(**{k: v for k, v in d["params"].items() if k != "t_on"})
        elif model in ("table", "constant"):
            h = cls(d["times"], d["g"], model, d.get("params"))
            return h if not d.get("shift_s") else GravityHistory(h.times, h.g, model, d.get("params"),
                                                                  shift=d["shift_s"])
        else:
            raise GransegError(f"gravity record: unknown model {model!r}; fix: rebuild the run")
        return h.shifted(d["shift_s"]) if d.get("shift_s") else h

    def __repr__(self):
        return f"GravityHistory({self.describe()})"

    def __eq__(self, other):
        return (isinstance(other, GravityHistory) and np.array_equal(self.times, other.times)
                and np.array_equal(self.g, other.g))


def _jsonable(p):
    out = {}
    for k, v in p.items():
        out[k] = list(v) if isinstance(v, (tuple, list, np.ndarray)) else v
    return out


# ---------------------------------------------------------------- models
def constant(g):
    """A constant g (3,) [m/s^2]."""
    g = np.asarray(g, float).reshape(3)
    return GravityHistory([0.0], g[None, :], "constant", {"g": g.tolist()})


def parabola(pull_mag=18.0, pull_dir=(0.0, -1.0, 0.0), pull_duration=20.0, jitter_pp=0.2, band=(0.05, 1.0),
             seed=1, duration=None, transition=1.0):
    """The aircraft's parabola (section 4) in the cell's frame.

    pull_mag [m/s^2] along pull_dir (normalised; default -y: ASSUMPTION, the grains pressed against the stationary
    rods, the cell's orientation in the aircraft is not in the paper) for pull_duration [s] (ASSUMPTION: ~20 s, as
    long as the reduced-gravity phase), then a linear transition over `transition` [s] to zero mean, then reduced
    gravity. Fluctuations on each axis through the whole history: N_WAVES sinusoids of equal amplitude with
    log-uniform random frequencies in band = (f_lo, f_hi) [Hz] and random phases (numpy default_rng(seed)), scaled
    so their peak-to-peak over [0, duration] is jitter_pp [m/s^2] (the paper: below +-0.1, so 0.2).
    duration [s]: the history's end (default pull_duration + transition + 20 s); time 0 is the pull-up's start.
    The onset of reduced gravity (the motor's start) is at t_on = pull_duration + transition (params['t_on']).
    """
    pull_dir = np.asarray(pull_dir, float).reshape(3)
    n = float(np.linalg.norm(pull_dir))
    for name, v, ok in (("pull_mag", pull_mag, pull_mag >= 0), ("pull_duration", pull_duration, pull_duration >= 0),
                        ("transition", transition, transition >= 0), ("jitter_pp", jitter_pp, jitter_pp >= 0)):
        if not (math.isfinite(v) and ok):
            raise GransegError(f"gravity {name} = {v}: must be a finite number >= 0; fix: e.g. the default")
    if not n > 0:
        raise GransegError("gravity pull_dir must be a non-zero vector; fix: e.g. pull_dir = [0, -1, 0]")
    f_lo, f_hi = (float(b) for b in band)
    if not (0 < f_lo < f_hi and math.isfinite(f_hi)):
        raise GransegError(f"gravity band = {list(band)}: need 0 < f_lo < f_hi [Hz]; fix: e.g. band = [0.05, 1.0]")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise GransegError(f"gravity seed = {seed!r}: must be an integer >= 0; fix: e.g. seed = 1")
    t_on = pull_duration + transition
    if duration is None:
        duration = t_on + 20.0
    if not (math.isfinite(duration) and duration > t_on):
        raise GransegError(f"gravity duration = {duration} s must exceed pull_duration + transition = {t_on:g} s; "
                           "fix: give a longer duration")
    pull = pull_mag * pull_dir / n
    bt = [0.0]
    bg = [pull]
    if pull_duration > 0:
        bt.append(pull_duration)
        bg.append(pull)
    if transition > 0 or pull_duration == 0:
        bt.append(t_on if t_on > bt[-1] else bt[-1] + 1e-9)
        bg.append(np.zeros(3))
    bt.append(duration)
    bg.append(np.zeros(3))
    base = (np.array(bt), np.array(bg))
    h = 1.0 / (SAMPLES_PER_PERIOD * f_hi)
    grid = np.union1d(np.linspace(0.0, duration, int(math.ceil(duration / h)) + 1), base[0])
    params = dict(pull_mag=float(pull_mag), pull_dir=tuple(float(c) for c in pull_dir), pull_duration=float(pull_duration),
                  jitter_pp=float(jitter_pp), band=(f_lo, f_hi), seed=int(seed), duration=float(duration),
                  transition=float(transition))
    waves = None
    if jitter_pp > 0:
        rng = np.random.default_rng(int(seed))
        f = np.exp(rng.uniform(math.log(f_lo), math.log(f_hi), N_WAVES))
        ph = rng.uniform(0, 2 * np.pi, (N_WAVES, 3))
        amp = np.ones((N_WAVES, 3))
        # scale each axis to the peak-to-peak on the dense grid of the table
        s = np.einsum("kc,kcn->nc", amp, np.sin(2 * np.pi * f[:, None, None] * grid[None, None, :] + ph[:, :, None]))
        amp = amp * (jitter_pp / (s.max(axis=0) - s.min(axis=0)))[None, :]
        waves = (amp, f, ph)
    hist = GravityHistory(grid, np.zeros((len(grid), 3)), "parabola", params, base, waves)
    hist.g = hist.exact(grid)
    hist.params["t_on"] = float(t_on)
    return hist


def from_table(path, field="gravity.file"):
    """A measured acceleration record: rows t [s], gx, gy, gz [m/s^2], separated by commas or whitespace; blank
    lines and '#' comments skipped; a first line of column names (t, gx, gy, gz) allowed. Errors name the file,
    line and column."""
    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) else "not a text file"
        raise GransegError(f"{field}: gravity table '{p}' cannot be read ({why}); fix: give a readable text file "
                           "with columns t, gx, gy, gz") from None
    rows = []
    cols = ("t", "gx", "gy", "gz")
    for ln, line in enumerate(text.splitlines(), 1):
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        parts = [q for q in s.replace(",", " ").split()]
        if not rows and [q.lower() for q in parts] == list(cols):
            continue
        if len(parts) != 4:
            raise GransegError(f"{p}: line {ln} has {len(parts)} columns, expected 4 (t, gx, gy, gz); fix: give "
                               "one row 't gx gy gz' per line (s, m/s^2)")
        row = []
        for c, q in enumerate(parts):
            try:
                val = float(q)
            except ValueError:
                val = float("nan")
            if not math.isfinite(val):
                raise GransegError(f"{p}: line {ln}, column {c + 1} ({cols[c]}): {q!r} is not a finite number; "
                                   "fix: give numbers in s and m/s^2")
            row.append(val)
        if rows and row[0] <= rows[-1][0]:
            raise GransegError(f"{p}: line {ln}, column 1 (t): time {row[0]:g} s does not increase (previous "
                               f"{rows[-1][0]:g} s); fix: sort the rows by time and drop repeats")
        rows.append(row)
    if not rows:
        raise GransegError(f"{p}: no rows; fix: give at least one row 't gx gy gz' (s, m/s^2)")
    a = np.array(rows)
    return GravityHistory(a[:, 0], a[:, 1:], "table", {"file": str(p)})


# ---------------------------------------------------------------- the case file's [gravity] table
_KEYS = {"none": {"model"}, "constant": {"model", "g"}, "table": {"model", "file", "start"},
         "parabola": {"model", "pull_mag", "pull_dir", "pull_duration", "jitter_pp", "band", "seed", "duration",
                      "transition", "start"}}


def check_case_dict(d, where="gravity"):
    """Validate a case's [gravity] table (a dict); returns its canonical form (the table read in for 'table',
    so the case is self-contained). Raises CaseError naming the field."""
    from ..errors import CaseError
    if not isinstance(d, dict):
        raise CaseError(where, "must be a table", 'write [gravity] with model = "none", "constant", "table" or '
                        '"parabola"')
    model = d.get("model", "none")
    if model not in MODELS:
        raise CaseError(f"{where}.model", f"must be one of {list(MODELS)}, got {model!r}",
                        'e.g. model = "parabola"')
    unknown = sorted(set(d) - _KEYS[model] - ({"times", "g"} if model == "table" else set()))
    if unknown:
        raise CaseError(f"{where}.{unknown[0]}", f"is not a field of model '{model}'",
                        f"remove it or use one of {sorted(_KEYS[model])}")
    out = dict(d)
    out["model"] = model
    if "start" in d:    # the history's time [s] at the run's t = 0 (e.g. the onset of reduced gravity)
        st = d["start"]
        if isinstance(st, bool) or not isinstance(st, (int, float)) or not (math.isfinite(st) and st >= 0):
            raise CaseError(f"{where}.start", f"must be a time >= 0 in seconds, got {st!r}",
                            "e.g. start = 21.0 (the run begins 21 s into the history)")
        out["start"] = float(st)
    try:
        if model == "constant":
            g = d.get("g")
            if not (isinstance(g, (list, tuple)) and len(g) == 3 and all(
                    isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c) for c in g)):
                raise CaseError(f"{where}.g", f"must be three numbers [gx, gy, gz] in m/s^2, got {g!r}",
                                "e.g. g = [0.0, -0.1, 0.0]")
            out["g"] = [float(c) for c in g]
        elif model == "table":
            if "times" in d and "g" in d:     # already read (a canonical dict)
                GravityHistory(d["times"], d["g"])
            else:
                f = d.get("file")
                if not isinstance(f, str) or not f.strip():
                    raise CaseError(f"{where}.file", "is missing", 'give file = "gravity.csv" (columns t, gx, gy, gz; '
                                    "relative to the case file)")
                h = from_table(f, f"case field '{where}.file'")
                out["times"], out["g"] = h.times.tolist(), h.g.tolist()
        elif model == "parabola":
            kw = {k: v for k, v in d.items() if k not in ("model", "start")}
            for k in ("pull_dir", "band"):
                if k in kw and not (isinstance(kw[k], (list, tuple))):
                    raise CaseError(f"{where}.{k}", f"must be a list, got {kw[k]!r}",
                                    "e.g. pull_dir = [0, -1, 0], band = [0.05, 1.0]")
            for k, v in kw.items():
                vals = v if isinstance(v, (list, tuple)) else [v]
                if not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in vals):
                    raise CaseError(f"{where}.{k}", f"must be numeric, got {v!r}", "give numbers in SI units")
            parabola(**kw)
    except CaseError:
        raise
    except GransegError as exc:
        raise CaseError(where, str(exc).replace("; fix:", " --").split(" -- ")[0],
                        str(exc).split("fix: ")[-1] if "fix: " in str(exc) else "") from None
    except TypeError as exc:
        raise CaseError(where, f"bad parameter ({exc})", "see docs/gravity.md") from None
    return out


def from_case_dict(d):
    """The GravityHistory of a canonical [gravity] dict (check_case_dict's output), or None for model 'none'."""
    if not d or d.get("model", "none") == "none":
        return None
    m = d["model"]
    if m == "constant":
        return constant(d["g"])
    if m == "table":
        h = GravityHistory(d["times"], d["g"], "table", {"file": d.get("file", "")})
    else:
        h = parabola(**{k: v for k, v in d.items() if k not in ("model", "start")})
    return h.shifted(d["start"]) if d.get("start") else h


# ---------------------------------------------------------------- LIGGGHTS form
def expressions(history, tvar):
    """The history as three LAMMPS/LIGGGHTS equal-style formulas of the time expression `tvar` (e.g.
    '(step*1e-6)'): g at the first knot plus, per linear piece k, its slope times clamp(t - t_k, 0, t_k+1 - t_k)
    = 0.5 (|t - t_k| - |t - t_k+1| + t_k+1 - t_k) (piecewise linear, constant outside; the parabola's coarse base),
    plus the parabola's sinusoids (exact). Returns a list of 3 strings ('0' for a component zero throughout)."""
    if history.waves is not None:
        bt, bg = history.base
    else:
        bt, bg = history.times, history.g
    out = []
    for c in range(3):
        terms = [f"{bg[0, c]:.17g}"] if bg[0, c] != 0 else []
        for k in range(len(bt) - 1):
            h = bt[k + 1] - bt[k]
            slope = (bg[k + 1, c] - bg[k, c]) / h
            if slope != 0:
                # slope x clamp(t - t_k, 0, h): bounded terms, so late times do not cancel large ramps
                terms.append(f"{slope:.17g}*0.5*(abs({tvar}{-bt[k]:+.17g})-abs({tvar}{-bt[k + 1]:+.17g})"
                             f"+{h:.17g})")
        if history.waves is not None:
            amp, f, ph = history.waves
            for k in range(len(f)):
                if amp[k, c] != 0:
                    terms.append(f"{amp[k, c]:.15g}*sin({2 * math.pi * f[k]:.15g}*{tvar}+{ph[k, c]:.15g})")
        out.append("+".join(terms).replace("+-", "-") if terms else "0")
    return out


def liggghts_variables(history, dt, chunk=1500):
    """The `variable` lines of the history for a LIGGGHTS deck with time step dt [s]: time from the step count
    (t = step dt; LIGGGHTS' 'time' restarts at 0 after read_restart, the step number does not), each component's
    formula split into pieces of at most `chunk` characters (an input line has a length limit) and summed as
    v_gx, v_gy, v_gz. Returns a list of (name, formula)."""
    tvar = f"(step*{dt:.15g})"
    out = []
    for c, name in enumerate(("gx", "gy", "gz")):
        expr = expressions(history, tvar)[c]
        terms = _split_terms(expr)
        pieces, cur = [], ""
        for term in terms:
            if cur and len(cur) + len(term) > chunk:
                pieces.append(cur)
                cur = ""
            cur += term
        pieces.append(cur)
        if len(pieces) == 1:
            out.append((name, _strip_plus(pieces[0])))
        else:
            for j, p in enumerate(pieces):
                out.append((f"{name}_{j}", _strip_plus(p)))
            out.append((name, "+".join(f"v_{name}_{j}" for j in range(len(pieces)))))
    return out


def _split_terms(expr):
    """Top-level '+'/'-' separated terms of a formula, each keeping its sign."""
    terms, depth, start = [], 0, 0
    for i, ch in enumerate(expr):
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif ch in "+-" and depth == 0 and i > start and expr[i - 1] not in "e*(":
            terms.append(expr[start:i])
            start = i
    terms.append(expr[start:])
    return [t if t[0] in "+-" else "+" + t for t in terms if t]


def _strip_plus(s):
    return s[1:] if s.startswith("+") else s


def liggghts_context(history, dt, group, steps=None):
    """Template context of templates/liggghts/_gravity.j2: the history (or None: no block) at time step dt [s],
    acting on the atom group `group`. steps = (start_step, end_step): the deck runs in segments
    (liggghts_segments, the window); None: one formula for the whole history (liggghts_variables, the track's
    pitch loop)."""
    if history is None or history.is_zero:
        return dict(gravity_vars=[], gravity_segments=[], gravity_desc="", gravity_group=group)
    if steps is not None:
        return dict(gravity_vars=[], gravity_segments=liggghts_segments(history, dt, *steps),
                    gravity_desc=history.describe() + " (the table, in runs of constant g)", gravity_group=group)
    return dict(gravity_vars=liggghts_variables(history, dt), gravity_segments=[], gravity_desc=history.describe(),
                gravity_group=group)


def liggghts_segments(history, dt, start_step, end_step, n_sub=4):
    """The history as run segments of a LIGGGHTS deck covering the steps (start_step, end_step]: each linear piece
    of the table cut into n_sub runs of constant g (`fix gravity`, magnitude [m/s^2] and unit direction), the value
    at the run's midpoint; before the first knot and after the last g is constant (one run). The velocity gained
    over a piece is then exact (midpoint rule on a linear g), positions are second order (off by g' h^2 / 24 per
    sub-run of length h). No formula is evaluated per step: a constant fix costs what no gravity costs, where
    equal-style formulas of t cost ~30 us (one line per axis) to ~300 us (the whole parabola) per step (measured).
    Returns [{"end": step, "mag": |g|, "dir": (3,)}]."""
    t = history.times
    ks = np.rint(t / dt).astype(np.int64)        # the step nearest each knot
    bounds = [int(start_step)]
    for k in range(len(t) - 1):
        a, b = int(ks[k]), int(ks[k + 1])
        if b <= a:
            continue
        bounds.extend(int(round(a + (b - a) * j / n_sub)) for j in range(n_sub + 1))
    bounds.append(int(end_step))
    bounds = np.unique(np.clip(np.array(bounds), start_step, end_step))
    out = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        g = history.at(0.5 * (a + b) * dt)
        mag = float(np.linalg.norm(g))
        out.append({"end": int(b), "mag": mag, "dir": tuple(float(c) for c in (g / mag if mag > 0 else (0, 0, 1)))})
    return out
