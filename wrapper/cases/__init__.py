"""Case library: the paper's data (Tables 1 and 2, section 4) and user case files, resolved and validated.

    >>> from granseg.cases import load_case
    >>> case = load_case("test-II")
    >>> case.species[0].radius          # m
    0.0016

A user case file (TOML) starts from a built-in case and overrides any field::

    base = "test-II"
    name = "test-II-faster"
    [experiment]
    U = 1.2
    [species.B]
    nu = 0.08
    [pairs.acrylic-acrylic]
    e = 0.9
"""
from __future__ import annotations

import copy
import sys
from importlib.resources import files
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from ..errors import CaseError
from .model import Case, Cell, Impact, Species, Walls, pair_key, number_fraction, RANDOM_CLOSE_PACKING, WALL_KEYS, \
    SPECIES_KEYS, BODY_KEYS, ROD_KEYS

__all__ = ["load_case", "list_cases", "Case", "Cell", "Impact", "Species", "Walls", "pair_key",
           "number_fraction", "RANDOM_CLOSE_PACKING", "WALL_KEYS", "SPECIES_KEYS", "BODY_KEYS", "ROD_KEYS", "base_dict"]

_DATA = files(__name__) / "data"


def _read_toml(path):
    try:
        return tomllib.loads(Path(path).read_text() if not hasattr(path, "read_text") else path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(str(path), f"is not valid TOML ({exc})", "fix the syntax at the position shown") from None
    except UnicodeDecodeError:
        raise CaseError(str(path), "is not a text file", "give a TOML case file (UTF-8 text)") from None
    except OSError as exc:
        raise CaseError(str(path), f"cannot be read ({exc.strerror})",
                        "give a case file you can read, or fix its permissions") from None


#: top-level tables a case file without `base` must define itself ([walls] has defaults)
_REQUIRED = ("experiment", "species.A", "species.B", "cell", "materials", "pairs")


def _missing_tables(d):
    """The required tables (see _REQUIRED) a case dictionary lacks, in order, as 'species.B' style names."""
    out = []
    for name in _REQUIRED:
        top, _, sub = name.partition(".")
        t = d.get(top)
        if not isinstance(t, dict) or (sub and not isinstance(t.get(sub), dict)):
            out.append(name)
    return out


def list_cases():
    """Names and descriptions of the built-in cases: list of (name, description)."""
    out = []
    for p in sorted((_DATA / "cases").iterdir(), key=lambda p: p.name):
        if p.name.endswith(".toml"):
            d = _read_toml(p)
            out.append((d["name"], d.get("description", "")))
    return out


def _merge(base, over, where=""):
    """Deep-merge `over` into a copy of `base` (tables merge, values replace)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v, f"{where}{k}.")
        else:
            out[k] = copy.deepcopy(v)
    return out


def _builtin_dict(name, field="case"):
    """Canonical dictionary of a built-in case from the data files; `field` names the input in errors."""
    path = _DATA / "cases" / f"{name}.toml"
    if not path.is_file():
        names = [n for n, _ in list_cases()]
        raise CaseError(field, f"no built-in case '{name}'", f"use one of {names} or a TOML path")
    spec = _read_toml(path)
    mats = _read_toml(_DATA / "materials.toml")
    exps = _read_toml(_DATA / "experiments.toml")
    cell = _read_toml(_DATA / "cell.toml")
    ex = exps[spec["experiment"]]
    walls = cell.pop("walls")
    sources = {"experiment": ex["source"], "species": ex["source"] + "; nu_window: Fig. 6 caption",
               "cell": "section 4 (see wrapper/cases/data/cell.toml for assumptions)", "pairs": "Table 1",
               "walls": "ASSUMPTION: camera side glass, far side aluminum (not stated in the paper)"}
    return {
        "name": spec["name"], "description": spec.get("description", ""),
        "experiment": {k: ex[k] for k in ("U", "F", "t_dagger", "t0")},
        "species": {s: dict(ex[s]) for s in ("A", "B")},
        "cell": cell, "walls": walls,
        "materials": mats["materials"], "pairs": mats["pairs"], "sources": sources,
    }


def base_dict(name):
    """Public copy of a built-in case's canonical dictionary (for building variants in code)."""
    return _builtin_dict(name)


def load_case(name_or_path, overrides=None):
    """Resolve a case.

    name_or_path: a built-in name ("test-I", "test-II") or a path to a TOML case file. A file may name
    `base = "<built-in>"` and override any field; without `base` it must be complete.
    overrides: optional dict merged last (same structure as the TOML).
    Returns a validated `Case`; raises `CaseError` naming the field and the fix.
    """
    if not str(name_or_path).strip():
        raise CaseError("case", "is empty", f"give a built-in name {[n for n, _ in list_cases()]} or a TOML file")
    p = Path(str(name_or_path))
    if p.suffix == ".toml" or p.exists():
        if p.is_dir():
            raise CaseError("case", f"'{p}' is a directory, not a case file",
                            f"give a TOML case file (e.g. {p / 'case.toml'}) or a built-in name "
                            f"{[n for n, _ in list_cases()]}")
        if not p.is_file():
            raise CaseError("case", f"case file '{p}' does not exist",
                            f"give a built-in name {[n for n, _ in list_cases()]} or an existing TOML file")
        user = _read_toml(p)
        base = user.pop("base", None)
        gtab = user.get("gravity")
        if isinstance(gtab, dict) and isinstance(gtab.get("file"), str) and gtab["file"].strip():
            # a gravity table file is relative to the case file
            gtab["file"] = str((p.parent / gtab["file"]).resolve()) if not Path(gtab["file"]).is_absolute() \
                else gtab["file"]
        if base is None:
            missing = _missing_tables(user)
            if missing:   # report what is absent, not the first number the validator happens to look for
                raise CaseError(str(p), "has no 'base' and lacks " + ", ".join(f"[{m}]" for m in missing),
                                'add base = "test-II" (or "test-I") to start from a built-in case, or define '
                                "every missing table")
        d = _merge(_builtin_dict(base, "base"), user) if base is not None else user
        d.setdefault("name", p.stem)
    else:
        d = _builtin_dict(str(name_or_path))
    if overrides:
        d = _merge(d, overrides)
    return Case.from_dict(d)
