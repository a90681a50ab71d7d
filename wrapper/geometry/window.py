"""The periodic observation window: a fully developed slice of the lower straight (paper Fig 1, section 5).

Window coordinates (docs/contracts.md): x in [0, Lx) periodic, flow and chain motion along +x at U; y = 0 at the
axes of the stationary rods, y = Y at the axes of the chain rods; z in [-Z/2, Z/2], z = +Z/2 the camera side.
Stationary rod axes at x_k = (k + 1/2) p_s, chain rod axes at (k + 1/2) p_c + U t (mod Lx). All lengths in metres.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..cases.model import WALL_KEYS
from ..errors import CaseError
from .scene import WALLS_PLANES, Observation, Packing, Piece, Scene, bumpiness_lines, mesh_knobs

# Pitches are compared on an integer grid of this many metres, so that 3.2 mm and 4.8 mm have an exact LCM.
_GRID = 1e-9
# A common period longer than this many paper windows means the pitches are (nearly) incommensurate.
_MAX_LCM_WINDOWS = 8


def chain_pitch(cell):
    """Chain rod pitch p_c = d + s_chain [m] (rods closely spaced, s_chain = 0 by default)."""
    return cell.d + cell.s_chain


def stationary_pitch(cell):
    """Stationary rod pitch in the downstream half of the straight, p_s = d + s_straight [m]."""
    return cell.d + cell.s_straight


def pitch_lcm(p_c, p_s):
    """Least common multiple [m] of two pitches [m], computed on a 1 nm grid.

    Raises CaseError when the LCM exceeds eight paper windows (the pitches are incommensurate in practice)."""
    a, b = int(round(p_c / _GRID)), int(round(p_s / _GRID))
    if a <= 0 or b <= 0:
        raise CaseError("cell.d", f"rod pitches must be positive, got {p_c} and {p_s} m", "give d > 0 and s >= 0")
    lcm = a * b // math.gcd(a, b) * _GRID
    return lcm


@dataclass(frozen=True, eq=False)
class WindowScene(Scene):
    """Geometry of the periodic window. Lengths [m], speed [m/s]; arrays are rod axis abscissae at t = 0.

    Lx: periodic length, a whole multiple of both pitches; chain_x0: (n,) chain rod axes at t = 0;
    stationary_x: (m,) stationary rod axes; theta_chain / theta_stationary: bumpiness [rad], eq 21.
    """
    Lx: float
    Y: float
    Z: float
    d: float
    U: float
    chain_pitch: float
    stationary_pitch: float
    chain_x0: np.ndarray
    stationary_x: np.ndarray
    n_periods: int
    period: float            # LCM of the two pitches [m]
    theta_chain: float
    theta_stationary: float
    notes: str = ""
    kind = "window"
    impact_keys = WALL_KEYS
    moving_pieces = ("chain rods",)
    caption = "periodic window, chain at the top"

    @classmethod
    def from_case(cls, case, n_periods=None):
        """The periodic window of `case` (see `window_scene`)."""
        return window_scene(case, n_periods=n_periods)

    @property
    def n_chain(self):
        """Number of chain rods in the window."""
        return len(self.chain_x0)

    @property
    def n_stationary(self):
        """Number of stationary rods in the window."""
        return len(self.stationary_x)

    @property
    def volume(self):
        """Nominal volume Lx * Y * Z [m^3] (between the two rod-axis planes and the side walls): the basis of
        the volume fractions of the initial state."""
        return self.Lx * self.Y * self.Z

    def chain_x(self, t):
        """Chain rod axes [m], shape (n,), at time t [s]: x0 + U t wrapped into [0, Lx)."""
        return np.mod(self.chain_x0 + self.U * t, self.Lx)

    @property
    def n_rods(self):
        return self.n_chain + self.n_stationary

    def to_dict(self):
        """JSON-able record of the scene (stored in the run record); `Scene.from_dict` rebuilds it exactly."""
        return {
            "kind": self.kind, "Lx": self.Lx, "Y": self.Y, "Z": self.Z, "d": self.d, "U": self.U,
            "chain_pitch": self.chain_pitch, "stationary_pitch": self.stationary_pitch,
            "n_periods": self.n_periods, "period": self.period,
            "chain_x0": [float(v) for v in self.chain_x0],
            "stationary_x": [float(v) for v in self.stationary_x],
            "theta_chain": self.theta_chain, "theta_stationary": self.theta_stationary,
            "notes": self.notes,
        }

    @classmethod
    def _from_record(cls, d):
        # records may lack the derived fields (period, n_periods, bumpiness): recompute or leave them unknown
        p_c, p_s = float(d["chain_pitch"]), float(d["stationary_pitch"])
        Lx = float(d["Lx"])
        period = float(d["period"]) if "period" in d else pitch_lcm(p_c, p_s)
        return cls(Lx=Lx, Y=float(d["Y"]), Z=float(d["Z"]), d=float(d["d"]), U=float(d["U"]), chain_pitch=p_c,
                   stationary_pitch=p_s, chain_x0=np.asarray(d["chain_x0"], dtype=float),
                   stationary_x=np.asarray(d["stationary_x"], dtype=float),
                   n_periods=int(d["n_periods"]) if "n_periods" in d else int(round(Lx / period)), period=period,
                   theta_chain=float(d.get("theta_chain", math.nan)),
                   theta_stationary=float(d.get("theta_stationary", math.nan)), notes=str(d.get("notes", "")))

    # ---- initial states ----
    def packing(self, t=0.0):
        """Centres in [0, Lx) periodic x between the base planes y = 0, Y and the side walls; rods: chain, then
        stationary, at time t [s]."""
        rods = np.concatenate([np.stack([self.chain_x(t), np.full(self.n_chain, self.Y)], 1),
                               np.stack([self.stationary_x, np.zeros(self.n_stationary)], 1)])
        return Packing(periodic=np.array([1, 0, 0], np.int64), L=np.array([self.Lx, 0.0, 0.0]),
                       lo=np.array([0.0, -self.d, -0.5 * self.Z]),
                       hi=np.array([self.Lx, self.Y + self.d, 0.5 * self.Z]), walls=WALLS_PLANES, side_walls=True,
                       geo=np.array([0.0, self.Y, 0.5 * self.Z, 0.0]), rods=rods, rod_d=self.d)

    def sample_centres(self, rng, r):
        """Uniform random centres (N, 3) [m] where spheres of radii r (N,) [m] fit between the walls (not the
        rods): x in [0, Lx), y in [r, Y - r], |z| <= Z/2 - r (drawn in that order)."""
        N = len(r)
        out = np.empty((N, 3))
        out[:, 0] = rng.uniform(0.0, self.Lx, N)
        out[:, 1] = rng.uniform(r, self.Y - r)
        out[:, 2] = rng.uniform(-0.5 * self.Z + r, 0.5 * self.Z - r)
        return out

    def shear_velocity(self, x):
        """Linear shear [m/s] across the gap: u_x = U y / Y, clipped to [0, U]; (N, 3)."""
        u = np.zeros((len(x), 3))
        u[:, 0] = self.U * np.clip(x[:, 1] / self.Y, 0.0, 1.0)
        return u

    # ---- observation ----
    @property
    def observation(self):
        """The whole window: x in [0, Lx), period Lx."""
        return Observation(0.0, self.Lx, self.Y, self.Z, self.Lx)

    def to_observation(self, x):
        """The window is its own observation frame: every sphere counts."""
        x = np.array(x, dtype=float)
        return x, np.ones(len(x), dtype=bool)

    # ---- meshes and pictures ----
    def boundary_meshes(self, t=0.0, n_arc=None, n_z=None, max_edge=None):
        """"chain", "stationary" (rods with their base strips), "side_camera", "side_far" (see geometry.mesh)."""
        from .mesh import window_meshes
        n_arc, n_z, max_edge = mesh_knobs(n_arc, n_z, max_edge)
        return window_meshes(self, n_arc, n_z, max_edge, t)

    @property
    def bounds(self):
        d = self.d
        return 0.0, self.Lx, -d / 4, self.Y + d / 4, -self.Z / 2, self.Z / 2

    def picture(self, t=0.0):
        """Stationary rods (axes y = 0) and chain rods (y = Y, at x0 + U t mod Lx), the base planes as slabs d/4
        deep behind them (so they show in the front view), the far wall and the outline of the glass wall."""
        d, Lx, Y, Z = self.d, self.Lx, self.Y, self.Z
        xs = self.stationary_x
        xc = self.chain_x(t)
        side = self.boundary_meshes(t=t)
        return [
            Piece("stationary rods", "rod", "rods",
                  (np.stack([xs, np.zeros(len(xs))], 1), (1.0, 0.0), (0.0, 1.0), d, Z)),
            Piece("chain rods", "rod", "rods", (np.stack([xc, np.full(len(xc), Y)], 1), (1.0, 0.0), (0.0, -1.0), d, Z)),
            Piece("stationary base", "rod", "box", (0, Lx, -d / 4, 0, -Z / 2, Z / 2)),
            Piece("chain base", "rod", "box", (0, Lx, Y, Y + d / 4, -Z / 2, Z / 2)),
            Piece("far wall", "wall", "mesh", side["side_far"]),
            Piece("glass wall", "glass", "rect", ((0, 0, Z / 2), (Lx, 0, 0), (0, Y, 0))),
        ]

    def describe(self):
        return bumpiness_lines((("chain", self.theta_chain), ("stationary", self.theta_stationary)))


def window_scene(case, n_periods=None):
    """Periodic window of `case` (a granseg.cases.Case).

    Lx = n_periods * LCM(p_c, p_s). By default n_periods rounds the paper's window x2 - x1 (34 mm) to the nearest
    whole number of common periods (3.2 mm and 4.8 mm -> 9.6 mm period, 4 periods, Lx = 38.4 mm); pass
    n_periods (int >= 1) for the scaling studies. The choice is reported in `notes`.
    """
    c = case.cell
    p_c, p_s = chain_pitch(c), stationary_pitch(c)
    period = pitch_lcm(p_c, p_s)
    paper = c.x2 - c.x1
    if period > _MAX_LCM_WINDOWS * max(paper, p_s):
        raise CaseError("cell.s_straight / cell.s_chain",
                        f"the rod pitches {p_c * 1e3:.4g} mm and {p_s * 1e3:.4g} mm have no common multiple below "
                        f"{_MAX_LCM_WINDOWS} windows ({period * 1e3:.4g} mm), so no periodic window fits both",
                        "choose spacings whose pitches d + s have a small common multiple (e.g. s = 0 and 1.6 mm)")
    if n_periods is None:
        n = max(1, int(round(paper / period)))
        how = f"x2 - x1 = {paper * 1e3:.4g} mm rounded to {n} common period(s)"
    else:
        if isinstance(n_periods, bool) or int(n_periods) != n_periods or int(n_periods) < 1:
            raise CaseError("n_periods", f"must be a whole number >= 1, got {n_periods!r}",
                            f"pass 1, 2, 4, ... (each period is {period * 1e3:.4g} mm long)")
        n = int(n_periods)
        how = f"n_periods = {n} requested"
    Lx = n * period
    n_c = int(round(Lx / p_c))
    n_s = int(round(Lx / p_s))
    chain_x0 = (np.arange(n_c) + 0.5) * p_c
    stationary_x = (np.arange(n_s) + 0.5) * p_s
    notes = (f"Lx = {Lx * 1e3:.4g} mm = {n} x LCM({p_c * 1e3:.4g} mm, {p_s * 1e3:.4g} mm) = {n} x "
             f"{period * 1e3:.4g} mm ({how}; paper window {paper * 1e3:.4g} mm, change {(Lx - paper) * 1e3:+.4g} mm); "
             f"{n_c} chain rods, {n_s} stationary rods")
    return WindowScene(Lx=Lx, Y=c.Y, Z=c.Z, d=c.d, U=case.U, chain_pitch=p_c, stationary_pitch=p_s,
                       chain_x0=chain_x0, stationary_x=stationary_x, n_periods=n, period=period,
                       theta_chain=case.theta(c.s_chain), theta_stationary=case.theta(c.s_straight), notes=notes)
