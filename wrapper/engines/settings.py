"""Declared engine settings (`--set KEY=VALUE`): one `Setting` per knob, one `Schema` per engine.

A Setting names its type, default, allowed range or choices, unit and one-line meaning; the Schema validates a
dict of user values (strings from `--set`, or Python values from the API) and returns them typed and checked. It
is the only place a setting's default lives (`Engine.default_knobs` is derived from it; a default that a kernel
also needs, like the reference DEM's overlap_tolerance, is read from the kernel's constant), and
`granseg settings ENGINE` prints it.

Rules: booleans are only true/false, 1/0, yes/no, on/off (any case); numbers are finite and in range, integers
whole; an optional setting (default None: derived from others) also takes "none"; an unknown name is an error
with the nearest known name. Errors are GransegError with one line naming the setting and the fix.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field

from ..errors import GransegError

TRUE_WORDS = ("true", "1", "yes", "on")
FALSE_WORDS = ("false", "0", "no", "off")
KINDS = ("bool", "int", "float", "choice", "vector3", "text")


@dataclass(frozen=True)
class Setting:
    """One engine setting. kind: bool | int | float | choice | vector3 (three numbers 'ax ay az') | text.
    gt/ge/lt/le: bounds of a number (or of each vector component); choices: allowed words of a choice;
    optional: None allowed (the default is then derived, `meaning` says how)."""
    name: str
    kind: str
    default: object
    meaning: str
    unit: str = "-"
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple = ()
    optional: bool = False

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"setting {self.name}: unknown kind {self.kind!r}")

    # ---- description
    def range_text(self):
        """The allowed values in words, e.g. '> 0 and < 0.5', 'true/false', 'spheres | sections'."""
        if self.kind == "bool":
            return "true/false, 1/0, yes/no, on/off"
        if self.kind == "choice":
            return " | ".join(self.choices)
        if self.kind == "text":
            return "text"
        parts = [f"{op} {_fmt(v)}" for op, v in ((">", self.gt), (">=", self.ge), ("<", self.lt), ("<=", self.le))
                 if v is not None]
        what = {"int": "whole number", "float": "number", "vector3": "three numbers"}[self.kind]
        return what + (" " + " and ".join(parts) if parts else "") + (", or none" if self.optional else "")

    def example(self):
        """A value to suggest in a fix: the default, else the lower bound."""
        if self.default is not None:
            d = self.default
            if self.kind == "bool":
                return "true" if d else "false"
            if self.kind == "vector3":
                return "'" + " ".join(_fmt(v) for v in _as_tuple(d)) + "'"
            return _fmt(d)
        if self.optional:
            return "none"   # back to the derived default
        return _fmt(self.ge) if self.ge is not None else "1"

    # ---- validation
    def _fail(self, engine, value, problem):
        where = f"engine '{engine}' setting" if engine else "setting"
        default = "" if self.default is None else " (the default)"
        raise GransegError(f"{where} '{self.name}' = {value!r} {problem}; fix: use e.g. "
                           f"--set {self.name}={self.example()}{default}")

    def convert(self, value, engine=""):
        """The typed, checked value of a user value (string or Python value); GransegError if invalid."""
        if self.optional and (value is None or (isinstance(value, str) and value.strip().lower() in ("none", ""))):
            return None
        if value is None:
            self._fail(engine, value, f"needs a value ({self.range_text()})")
        k = self.kind
        if k == "bool":
            if isinstance(value, bool):
                return value
            if isinstance(value, (int, float)) and value in (0, 1):
                return bool(value)
            if isinstance(value, str):
                w = value.strip().lower()
                if w in TRUE_WORDS:
                    return True
                if w in FALSE_WORDS:
                    return False
            self._fail(engine, value, "is not a boolean: accepted words are true/false, 1/0, yes/no, on/off")
        if k == "choice":
            w = value.strip() if isinstance(value, str) else value
            if w not in self.choices:
                self._fail(engine, value, f"is not one of {', '.join(self.choices)}")
            return w
        if k == "text":
            if not isinstance(value, str):
                self._fail(engine, value, "must be text")
            return value
        if k == "vector3":
            raw = value.replace(",", " ").split() if isinstance(value, str) else value
            try:
                vec = tuple(self._number(v) for v in raw)
            except (TypeError, ValueError):
                vec = ()
            if len(vec) != 3:
                self._fail(engine, value, f"must be three numbers 'ax ay az' [{self.unit}]")
            for c in vec:
                self._check_range(engine, value, c)
            return vec
        try:
            x = self._number(value)
        except (TypeError, ValueError):
            self._fail(engine, value, f"is not a {'whole number' if k == 'int' else 'number'}: must be a "
                                      f"{self.range_text()}")
        if not math.isfinite(x):
            self._fail(engine, value, f"is not finite: must be a {self.range_text()}")
        if k == "int":
            if x != int(x):
                self._fail(engine, value, f"is not whole: must be a {self.range_text()}")
            x = int(x)
        self._check_range(engine, value, x)
        return x

    @staticmethod
    def _number(v):
        if isinstance(v, bool):
            raise TypeError("a boolean is not a number")
        if isinstance(v, str):
            return float(v.strip())
        if isinstance(v, (int, float)):
            return v
        import numbers
        if isinstance(v, numbers.Real):   # numpy scalars
            return float(v)
        raise TypeError(f"{type(v).__name__} is not a number")

    def _check_range(self, engine, value, x):
        if not math.isfinite(x):
            self._fail(engine, value, f"is not finite: must be {self.range_text()}")
        bad = ((self.gt is not None and not x > self.gt) or (self.ge is not None and not x >= self.ge)
               or (self.lt is not None and not x < self.lt) or (self.le is not None and not x <= self.le))
        if bad:
            self._fail(engine, value, f"is out of range: must be a {self.range_text()}"
                                      + (f" [{self.unit}]" if self.unit not in ("-", "") else ""))

    def row(self):
        """(name, default, allowed, unit, meaning) for listings."""
        d = "derived" if self.default is None else self.example().strip("'")
        return self.name, d, self.range_text(), self.unit, self.meaning


def _as_tuple(v):
    return tuple(float(x) for x in (v.replace(",", " ").split() if isinstance(v, str) else v))


def _fmt(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
        return str(int(v)) if abs(v) >= 1 or v == 0 else repr(v)
    return str(v) if not isinstance(v, float) else f"{v:g}"


@dataclass
class Schema:
    """The settings of one engine, in declaration order. `resolve(user)` -> all settings, typed;
    `check(user)` -> the user's settings only, typed (what the run record keeps as `knobs_set`)."""
    engine: str
    settings: list = field(default_factory=list)

    def __post_init__(self):
        seen = {}
        for s in self.settings:
            if s.name in seen and seen[s.name] is not s:
                raise ValueError(f"setting {s.name} declared twice in schema {self.engine}")
            seen[s.name] = s
        self._by_name = seen
        self.settings = list(seen.values())

    def __contains__(self, name):
        return name in self._by_name

    def __getitem__(self, name):
        return self._by_name[name]

    def __iter__(self):
        return iter(self.settings)

    @property
    def names(self):
        return [s.name for s in self.settings]

    def defaults(self):
        """{name: default} of every setting (the declared default, as declared)."""
        return {s.name: s.default for s in self.settings}

    def unknown_message(self, name):
        near = difflib.get_close_matches(name, self.names, n=1, cutoff=0.6)
        hint = f" (did you mean '{near[0]}'?)" if near else ""
        return (f"engine '{self.engine}' has no setting '{name}'{hint}; known settings: {', '.join(sorted(self.names))}"
                f"; fix: use one of them (`granseg settings {self.engine}` lists them with ranges)")

    def check(self, user=None):
        """The user's values, each converted and checked; an unknown name is an error naming the nearest."""
        out = {}
        for k, v in (user or {}).items():
            if k not in self._by_name:
                raise GransegError(self.unknown_message(k))
            out[k] = self._by_name[k].convert(v, self.engine)
        return out

    def resolve(self, user=None):
        """Every setting: the declared default, or the user's value (converted and checked)."""
        out = self.defaults()
        out.update(self.check(user))
        return out

    def subset(self, values):
        """`values` restricted to this schema's names (None values dropped), checked: for layers that each validate
        their own settings in a shared dict."""
        return self.check({k: v for k, v in (values or {}).items() if k in self._by_name and v is not None})

    def table(self):
        """Plain-text listing: one block per setting (name, default, allowed values, unit, meaning)."""
        rows = [s.row() for s in self.settings]
        w = max(len(r[0]) for r in rows) if rows else 0
        lines = []
        for name, d, allowed, unit, meaning in rows:
            u = "" if unit in ("-", "") else f" [{unit}]"
            lines.append(f"  {name:<{w}}  default {d}{u}; {allowed}")
            lines.append(f"  {'':<{w}}  {meaning}")
        return "\n".join(lines)


def merged(engine, *groups):
    """A Schema from several lists of Settings (a shared Setting object may appear in more than one list)."""
    out = []
    for g in groups:
        out.extend(g)
    return Schema(engine, out)


# ---------------------------------------------------------------- settings every engine has
#: limits checked by the runner before a run directory is created (wrapper/runner.py)
COMMON = [
    # a default LIGGGHTS track run (27 000 spheres, 500 frames, dumps kept) writes about 3 GB
    Setting("max_output_gb", "float", 10.0,
            "refuse a run whose estimated output (frames + VTK files) exceeds this size", "GB", gt=0),
    Setting("max_spheres", "int", 1_000_000,
            "refuse a run with more spheres than this (the initial packing alone would take long)", "-", ge=1),
]


# ---------------------------------------------------------------- options of the commands
def check_duration(value, option="--duration"):
    """A simulated time in t-dagger: finite and > 0. Returns it as a float (None stays None)."""
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not (math.isfinite(v) and v > 0):
        raise GransegError(f"{option} = {value!r} must be a finite simulated time > 0 in t-dagger (t U / Y); "
                           f"fix: use e.g. {option} 30")
    return v


def check_replicas(value, option="--replicas"):
    """A replica count from the command line: the digits of a whole number >= 1 (no sign, no leading zeros)."""
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1 or str(value).strip() != str(n):
        raise GransegError(f"{option} = {value!r} must be a whole number >= 1; fix: use e.g. {option} 4")
    return n


def check_seed(value, option="--seed"):
    """A seed of the initial state: a whole number >= 0 (an int, or its digits from the command line)."""
    import numbers
    if isinstance(value, str) and value.strip().isdigit():   # from the command line
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 0 <= int(value) < 2 ** 63:
        raise GransegError(f"{option} = {value!r} must be a whole number >= 0; fix: use e.g. {option} 12345")
    return int(value)
