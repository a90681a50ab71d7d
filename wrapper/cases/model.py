"""The resolved case: materials, species, impact pairs, cell and experiment, validated, with derived numbers.

Every engine and post-processor reads the same `Case`. Build one with `granseg.cases.load_case`; this module only
knows the canonical dictionary form (see `Case.to_dict`) and checks it.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, asdict

from ..errors import CaseError

RANDOM_CLOSE_PACKING = 0.64   # upper bound on the total solid fraction of a random sphere packing
SPECIES_KEYS = ("A", "B")
#: the cell's boundaries, each with its own material and impact properties (Table 1): stationary rods, chain rods,
#: the glass (camera) side wall at z = +Z/2, the aluminium far side wall at z = -Z/2
WALL_KEYS = ("bumps", "chain", "camera_side", "far_side")
#: the walls that are rods (hemi-cylinders of diameter d)
ROD_KEYS = WALL_KEYS[:2]
#: every body an impact can involve, in the one order all engines use (LIGGGHTS atom/wall types 1..6, YADE
#: materials, the reference DEM's impact tables)
BODY_KEYS = SPECIES_KEYS + WALL_KEYS


@dataclass(frozen=True)
class Impact:
    """Walton's three impact coefficients for one pair (Table 1)."""
    e: float        # normal restitution [-]
    mu_f: float     # Coulomb friction [-]
    beta0: float    # tangential restitution of sticking impacts [-]
    source: str = ""

    @property
    def e_eff(self):
        """Effective restitution including friction, eq 13: e - (pi/2) mu_f."""
        return self.e - 0.5 * math.pi * self.mu_f


@dataclass(frozen=True)
class Species:
    """One sphere species. SI units."""
    name: str           # "A" or "B"
    material: str
    radius: float       # m
    density: float      # kg/m^3
    nu: float           # mean volume fraction in the cell (Table 2)
    nu_window: float    # volume fraction in the fully developed window (Fig 6)

    @property
    def volume(self):
        """Sphere volume [m^3]."""
        return 4.0 / 3.0 * math.pi * self.radius ** 3

    @property
    def mass(self):
        """Sphere mass [kg]."""
        return self.density * self.volume

    @property
    def inertia(self):
        """Moment of inertia of a solid sphere [kg m^2]."""
        return 0.4 * self.mass * self.radius ** 2

    def number_density(self, nu=None):
        """Number density n = nu / V [1/m^3] at volume fraction nu (default: the cell mean)."""
        return (self.nu if nu is None else nu) / self.volume


@dataclass(frozen=True)
class Cell:
    """Race-track cell dimensions, section 4 [m]."""
    L: float
    Y: float
    Z: float
    R_inner: float
    d: float
    s_curve: float
    s_straight: float
    s_chain: float
    x1: float
    x2: float
    image_width: float


@dataclass(frozen=True)
class Walls:
    """Which material each boundary is made of (keys of the materials table)."""
    camera_side: str = "glass"     # flat wall at z = +Z/2
    far_side: str = "aluminum"     # flat wall at z = -Z/2
    bumps: str = "bump"            # stationary rods
    chain: str = "bump"            # moving chain rods


@dataclass(frozen=True)
class Case:
    name: str
    description: str
    U: float            # chain speed [m/s]
    F: float            # camera frame rate [Hz]
    t_dagger: float     # dimensionless duration t U / Y
    t0: float           # s
    species: tuple      # (Species A, Species B)
    cell: Cell
    walls: Walls
    materials: dict     # name -> dict(kind, density?, source)
    pairs: dict         # "a-b" (sorted names) -> Impact
    sources: dict = field(default_factory=dict)
    gravity_spec: dict = field(default_factory=dict)   # the canonical [gravity] table ({}: none)

    @property
    def gravity(self):
        """The case's gravity history (granseg.cases.gravity.GravityHistory, scene axes, m/s^2) or None (zero
        gravity, the default)."""
        from .gravity import from_case_dict
        return from_case_dict(self.gravity_spec)

    # ---- derived numbers (paper notation) ----
    @property
    def r_AB(self):
        """Sum of the two species radii [m] (section 2)."""
        return self.species[0].radius + self.species[1].radius

    @property
    def m_AB(self):
        """Sum of the two species masses [kg] (section 2)."""
        return self.species[0].mass + self.species[1].mass

    @property
    def delta_r(self):
        """delta r = r_A / r_B - 1 (section 2)."""
        return self.species[0].radius / self.species[1].radius - 1.0

    @property
    def delta_m(self):
        """delta m = (m_A - m_B) / (m_A + m_B) (section 2)."""
        a, b = self.species
        return (a.mass - b.mass) / (a.mass + b.mass)

    @property
    def Y_prime(self):
        """Y' = Y - d - r_AB: the theory's domain between the loci of sphere centres [m] (section 2)."""
        return self.cell.Y - self.cell.d - self.r_AB

    @property
    def Z_prime(self):
        """Z' = Z - r_AB [m] (section 2)."""
        return self.cell.Z - self.r_AB

    @property
    def time_scale(self):
        """Y / U [s]: physical time t = t_dagger * Y / U (section 4)."""
        return self.cell.Y / self.U

    def theta(self, s):
        """Wall bumpiness theta = asin((d + s) / (d + r_AB)) [rad], eq 21, for rod spacing s [m]."""
        return math.asin((self.cell.d + s) / (self.cell.d + self.r_AB))

    def material_of(self, key):
        """Material name of a species ("A"/"B"), wall key, or material name."""
        for sp in self.species:
            if key == sp.name:
                return sp.material
        if key in WALL_KEYS:
            return getattr(self.walls, key)
        if key in self.materials:
            return key
        raise CaseError("impact", f"unknown body '{key}'",
                        f"use a species name {[s.name for s in self.species]}, a wall key {list(WALL_KEYS)} "
                        f"or a material {sorted(self.materials)}")

    def impact(self, a, b):
        """Impact coefficients (Table 1) between two bodies: species names, wall keys or material names."""
        ma, mb = self.material_of(a), self.material_of(b)
        key = pair_key(ma, mb)
        if key not in self.pairs:
            raise CaseError(f"pairs.{key}", f"no impact properties for the pair {ma}/{mb}",
                            f"add a table [pairs.{key}] with e, mu_f and beta0")
        return self.pairs[key]

    def derived(self):
        """The derived quantities shown by `granseg case show`, as an ordered dict of (value, unit)."""
        a, b = self.species
        c = self.cell
        out = {
            "m_A": (a.mass, "kg"), "m_B": (b.mass, "kg"),
            "n_A (cell)": (a.number_density(), "1/m^3"), "n_B (cell)": (b.number_density(), "1/m^3"),
            "n_A (window)": (a.number_density(a.nu_window), "1/m^3"),
            "n_B (window)": (b.number_density(b.nu_window), "1/m^3"),
            "fbar_A (cell, number fraction)": (number_fraction(a, b, a.nu, b.nu), "-"),
            "fbar_A (window)": (number_fraction(a, b, a.nu_window, b.nu_window), "-"),
            "r_AB": (self.r_AB, "m"), "m_AB": (self.m_AB, "kg"),
            "delta_r": (self.delta_r, "-"), "delta_m": (self.delta_m, "-"),
            "Y'": (self.Y_prime, "m"), "Z'": (self.Z_prime, "m"),
            "theta chain (s_chain)": (math.degrees(self.theta(c.s_chain)), "deg"),
            "theta stationary, window (s_straight)": (math.degrees(self.theta(c.s_straight)), "deg"),
            "theta stationary, curves (s_curve)": (math.degrees(self.theta(c.s_curve)), "deg"),
            "Y/U (time scale)": (self.time_scale, "s"),
            "t for t_dagger": (self.t_dagger * self.time_scale, "s"),
        }
        return out

    # ---- serialisation ----
    def to_dict(self):
        """Canonical, JSON-able form; `Case.from_dict(case.to_dict())` gives the same case."""
        return {
            "name": self.name, "description": self.description,
            "experiment": {"U": self.U, "F": self.F, "t_dagger": self.t_dagger, "t0": self.t0},
            "species": {s.name: {"material": s.material, "radius": s.radius, "nu": s.nu,
                                 "nu_window": s.nu_window} for s in self.species},
            "cell": asdict(self.cell),
            "walls": asdict(self.walls),
            "materials": {k: dict(v) for k, v in self.materials.items()},
            "pairs": {k: asdict(v) for k, v in self.pairs.items()},
            "sources": dict(self.sources),
            # only when set, so that the digests of cases without gravity stay as they were
            **({"gravity": dict(self.gravity_spec)} if self.gravity_spec else {}),
        }

    @classmethod
    def from_dict(cls, d):
        """Validate a canonical dictionary and build the case (raises CaseError naming the field)."""
        return _build(d)

    def digest(self):
        """Stable short hash of the resolved case, for caching results."""
        blob = json.dumps(self.to_dict(), sort_keys=True, default=float).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def pair_key(a, b):
    """Order-independent key of a material pair, e.g. 'acrylic-ceramic'."""
    return "-".join(sorted((a, b)))


def number_fraction(a, b, nu_a, nu_b):
    """Number fraction of species a given both volume fractions [-]."""
    na, nb = nu_a / a.volume, nu_b / b.volume
    return na / (na + nb)


# ---------------------------------------------------------------- validation
def _num(d, key, where, lo=None, hi=None, lo_open=False, fix=""):
    field_name = f"{where}.{key}" if where else key
    if key not in d:
        raise CaseError(field_name, "is missing", fix or f"set {field_name}")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CaseError(field_name, f"must be a finite number, got {v!r}", fix or "give a number in SI units")
    v = float(v)
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise CaseError(field_name, f"must be {'>' if lo_open else '>='} {lo}, got {v}", fix)
    if hi is not None and v > hi:
        raise CaseError(field_name, f"must be <= {hi}, got {v}", fix)
    return v


def _check_keys(d, allowed, where):
    unknown = sorted(set(d) - set(allowed))
    if unknown:
        raise CaseError(f"{where}.{unknown[0]}" if where else unknown[0], "is not a known field",
                        f"remove it or use one of {sorted(allowed)}")


def _build(d):
    _check_keys(d, {"name", "description", "experiment", "species", "cell", "walls", "materials", "pairs",
                    "sources", "gravity"}, "")
    # materials
    materials = {}
    for name, m in d.get("materials", {}).items():
        where = f"materials.{name}"
        _check_keys(m, {"kind", "density", "radii", "radius", "source"}, where)
        kind = m.get("kind")
        if kind not in ("sphere", "rod", "flat"):
            raise CaseError(f"{where}.kind", f"must be 'sphere', 'rod' or 'flat', got {kind!r}")
        mm = dict(m)
        if kind == "sphere":
            mm["density"] = _num(m, "density", where, lo=0, lo_open=True, fix="density in kg/m^3, > 0")
        materials[name] = mm
    # pairs
    pairs = {}
    for key, p in d.get("pairs", {}).items():
        where = f"pairs.{key}"
        _check_keys(p, {"e", "mu_f", "beta0", "source"}, where)
        names = key.split("-")
        if len(names) != 2 or any(n not in materials for n in names):
            raise CaseError(where, "does not name two known materials joined by '-'",
                            f"use names from {sorted(materials)}, e.g. 'acrylic-glass'")
        pairs[pair_key(*names)] = Impact(
            e=_num(p, "e", where, 0.0, 1.0, fix="restitution must lie in [0, 1]"),
            mu_f=_num(p, "mu_f", where, 0.0, fix="friction coefficient must be >= 0"),
            beta0=_num(p, "beta0", where, -1.0, 1.0, fix="tangential restitution must lie in [-1, 1]"),
            source=str(p.get("source", "")))
    # experiment
    ex = d.get("experiment", {})
    _check_keys(ex, {"U", "F", "t_dagger", "t0"}, "experiment")
    U = _num(ex, "U", "experiment", 0, lo_open=True, fix="chain speed in m/s, > 0")
    F = _num(ex, "F", "experiment", 0, lo_open=True, fix="camera frame rate in Hz, > 0")
    t_dagger = _num(ex, "t_dagger", "experiment", 0, lo_open=True, fix="dimensionless time t U / Y, > 0")
    t0 = _num(ex, "t0", "experiment", 0)
    # cell
    c = d.get("cell", {})
    cell_fields = list(Cell.__dataclass_fields__)
    _check_keys(c, cell_fields, "cell")
    vals = {k: _num(c, k, "cell", 0, lo_open=k in ("L", "Y", "Z", "R_inner", "d", "image_width"),
                    fix="length in metres") for k in cell_fields}
    cell = Cell(**vals)
    for s_name in ("s_curve", "s_straight", "s_chain"):
        s = getattr(cell, s_name)
        if s >= cell.Y or s >= cell.L:
            raise CaseError(f"cell.{s_name}", f"bump spacing {s} m is larger than the cell (Y = {cell.Y} m)",
                            "give the gap between adjacent rod edges in metres, e.g. 0.0016")
    if not (0 <= cell.x1 < cell.x2 <= cell.L):
        raise CaseError("cell.x1/cell.x2", f"window [{cell.x1}, {cell.x2}] m is outside the straight section "
                        f"[0, {cell.L}] m", "choose 0 <= x1 < x2 <= L")
    if cell.image_width > cell.x2 - cell.x1 + 1e-12:
        raise CaseError("cell.image_width", f"{cell.image_width} m is wider than the window x2 - x1",
                        "make it <= x2 - x1")
    # walls
    w = d.get("walls", {})
    _check_keys(w, WALL_KEYS, "walls")
    walls = Walls(**{k: w.get(k, getattr(Walls, k)) for k in WALL_KEYS})
    for k in WALL_KEYS:
        m = getattr(walls, k)
        want = "rod" if k in ROD_KEYS else "flat"
        if m not in materials:
            raise CaseError(f"walls.{k}", f"unknown material '{m}'", f"use one of {sorted(materials)}")
        if materials[m]["kind"] != want:
            raise CaseError(f"walls.{k}", f"material '{m}' is a {materials[m]['kind']}, not a {want}",
                            f"choose a material of kind '{want}'")
    # species
    sp = d.get("species", {})
    if sorted(sp) != ["A", "B"]:
        raise CaseError("species", f"needs exactly the two species A and B, got {sorted(sp)}",
                        "define [species.A] and [species.B]")
    species = []
    for name in ("A", "B"):
        s = sp[name]
        where = f"species.{name}"
        _check_keys(s, {"material", "radius", "nu", "nu_window"}, where)
        mat = s.get("material")
        if mat not in materials:
            raise CaseError(f"{where}.material", f"unknown material '{mat}'",
                            f"use one of {sorted(k for k, v in materials.items() if v['kind'] == 'sphere')}")
        if materials[mat]["kind"] != "sphere":
            raise CaseError(f"{where}.material", f"'{mat}' is a {materials[mat]['kind']}, not a sphere material")
        r = _num(s, "radius", where, 0, lo_open=True, fix="sphere radius in metres, > 0 (e.g. 1.6e-3)")
        if 2 * r >= cell.Y - cell.d:
            raise CaseError(f"{where}.radius", f"sphere of radius {r} m does not fit between the bumps "
                            f"(Y - d = {cell.Y - cell.d} m)", "use a smaller radius or a wider cell")
        nu = _num(s, "nu", where, 0, 1, lo_open=True, fix="volume fraction in (0, 0.64)")
        nu_w = _num(s, "nu_window", where, 0, 1, lo_open=True, fix="volume fraction in (0, 0.64)") \
            if "nu_window" in s else nu
        species.append(Species(name, mat, r, materials[mat]["density"], nu, nu_w))
    for attr, label in (("nu", "nu"), ("nu_window", "nu_window")):
        tot = sum(getattr(s, attr) for s in species)
        if tot > RANDOM_CLOSE_PACKING:
            raise CaseError(f"species.A.{label} + species.B.{label}",
                            f"total solid fraction {tot:.3f} is above random close packing ({RANDOM_CLOSE_PACKING})",
                            "lower the volume fractions")
    gravity_spec = {}
    if "gravity" in d:
        from .gravity import check_case_dict
        gravity_spec = check_case_dict(d["gravity"])
        if gravity_spec["model"] == "none":
            gravity_spec = {}
    name = str(d.get("name", "case"))
    # the name becomes part of default output paths (runs/NAME-ENGINE-SCENE): it must not escape them
    if not name.strip() or name.startswith(".") or any(c in name for c in "/\\\0:") or len(name) > 100:
        raise CaseError("name", f"{name!r} is not a plain name (it becomes part of output folder names: no path "
                        "separators, not starting with '.', at most 100 characters)",
                        "give a name like \"test-II-dense\"")
    case = Case(name=name, description=str(d.get("description", "")), U=U, F=F,
                t_dagger=t_dagger, t0=t0, species=tuple(species), cell=cell, walls=walls,
                materials=materials, pairs=pairs, sources=dict(d.get("sources", {})), gravity_spec=gravity_spec)
    # every pair an engine needs must exist
    bodies = ["A", "B", *WALL_KEYS]
    for i, a in enumerate(("A", "B")):
        for b in bodies[i:]:
            case.impact(a, b)
    # eq 21 needs (d + s) <= (d + r_AB): wider gaps let spheres fall between the rods
    for s_name in ("s_curve", "s_straight", "s_chain"):
        if getattr(cell, s_name) >= case.r_AB:
            raise CaseError(f"cell.{s_name}", f"gap between rods {getattr(cell, s_name)} m is not smaller than "
                            f"r_A + r_B = {case.r_AB} m, so spheres fall between the rods (eq 21 undefined)",
                            "use a spacing smaller than r_A + r_B")
    return case
