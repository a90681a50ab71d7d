"""The full race track (paper Fig 1, section 4): chain loop, outer stationary bumpy boundary, spacing schedule.

Track coordinates (docs/contracts.md): sprocket axes at (0, 0) and (L, 0); the lower straight (region I, observed)
has chain rod axes at y = -Rc and stationary rod axes at y = -(Rc + Y); the chain runs counter-clockwise seen from
+z, so the flow runs +x in the lower straight (I), round the curve about (L, 0) (II), -x in the upper straight (III)
and round the curve about (0, 0) (IV). Map to the window frame: y_win = y_track + Rc + Y. Lengths in metres.

Loop arclength s starts at (0, -R) (upstream end of region I) and increases in the direction of the flow. Both the
chain loop (R = Rc) and the outer loop of stationary rod axes (R = Rc + Y) use the same parametrisation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..cases.model import WALL_KEYS
from ..errors import CaseError
from .scene import WALLS_LOOPS, Observation, Packing, Piece, Scene, bumpiness_lines, mesh_knobs
from .loop import loop_arclength, loop_frame, spine_distance
from .window import chain_pitch, stationary_pitch

def stationary_spacing(xi, cell):
    """Nominal stationary gap s [m] between adjacent rod edges at distance xi [m] from the upstream end of a
    straight (section 4): s_curve at xi = 0, rising linearly to s_straight at xi = L/2, s_straight downstream."""
    xi = np.asarray(xi, dtype=float)
    h = 0.5 * cell.L
    return cell.s_curve + (cell.s_straight - cell.s_curve) * np.clip(xi / h, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class TrackScene(Scene):
    """Geometry of the whole race track. Lengths [m], speed [m/s], angles [rad].

    Chain: n_chain rods on the loop of radius Rc (perimeter = n_chain * chain_pitch), axes at arclength
    chain_s0 (n_chain,) at t = 0. Stationary: rods on the loop of radius Rc + Y at stationary_xy (m, 2),
    arclength stationary_s (m,) along that loop, region stationary_region (m,) (0..3 = I..IV),
    stationary_gap (m,) = distance to the next rod's axis minus d (the local spacing s, cyclic).
    theta: bumpiness per region, eq 21 (dict, see `track_scene`).
    """
    L: float
    Y: float
    Z: float
    d: float
    U: float
    R_inner: float
    Rc: float
    chain_pitch: float
    stationary_pitch: float
    n_chain: int
    chain_s0: np.ndarray
    stationary_xy: np.ndarray
    stationary_s: np.ndarray
    stationary_region: np.ndarray
    stationary_gap: np.ndarray
    stationary_xi: np.ndarray          # distance from the upstream end of the straight (nan in the curves) [m]
    n_curve_rods: int                  # stationary rods in each curve
    ramp_length: float                 # length of the spacing ramp from the upstream end of a straight [m]
    s_curve_eff: float                 # actual gap in the curves (chord based) [m]
    theta: dict
    x1: float
    x2: float
    notes: str = ""
    kind = "track"
    impact_keys = WALL_KEYS
    moving_pieces = ("chain rods",)
    caption = "race track, chain = inner loop, observation window boxed"
    picture_width = 2000

    @classmethod
    def from_case(cls, case, n_periods=None):
        """The race track of `case` (see `track_scene`; n_periods does not apply to the track)."""
        return track_scene(case)

    @property
    def R_outer(self):
        """Radius of the loop of stationary rod axes, Rc + Y [m]."""
        return self.Rc + self.Y

    @property
    def perimeter(self):
        """Chain loop perimeter 2 L + 2 pi Rc [m]."""
        return 2.0 * self.L + 2.0 * math.pi * self.Rc

    @property
    def outer_perimeter(self):
        """Perimeter of the loop of stationary rod axes [m]."""
        return 2.0 * self.L + 2.0 * math.pi * self.R_outer

    @property
    def n_stationary(self):
        """Number of stationary rods."""
        return len(self.stationary_s)

    @property
    def area(self):
        """Area [m^2] between the chain-axis loop and the stationary-axis loop: 2 L Y + pi ((Rc+Y)^2 - Rc^2)."""
        return 2.0 * self.L * self.Y + math.pi * (self.R_outer ** 2 - self.Rc ** 2)

    @property
    def volume(self):
        """Nominal volume area * Z [m^3]: the basis of the track's volume fractions."""
        return self.area * self.Z

    def path_point(self, s):
        """Chain path point(s) (..., 2) [m] at arclength s [m]."""
        return loop_frame(s, self.L, self.Rc)[0]

    def path_tangent(self, s):
        """Unit tangent(s) (..., 2) of the chain path at arclength s, in the direction of motion."""
        return loop_frame(s, self.L, self.Rc)[1]

    def chain_s(self, t):
        """Arclength [m] of every chain rod axis at time t [s], shape (n_chain,), wrapped to [0, perimeter)."""
        return np.mod(self.chain_s0 + self.U * t, self.perimeter)

    def chain_rods(self, t=0.0):
        """Chain rods at time t [s]: (xy (n,2) [m], tangent (n,2), grain-side normal (n,2), region (n,))."""
        return loop_frame(self.chain_s(t), self.L, self.Rc)

    def stationary_frames(self):
        """Stationary rods: (xy (m,2) [m], tangent (m,2), grain-side normal (m,2) pointing inward, region (m,))."""
        _, t, n, reg = loop_frame(self.stationary_s, self.L, self.R_outer)
        return self.stationary_xy, t, -n, reg

    def to_window_y(self, y_track):
        """Window ordinate y_win = y_track + Rc + Y [m] (lower straight)."""
        return np.asarray(y_track) + self.Rc + self.Y

    @property
    def n_rods(self):
        return self.n_chain + self.n_stationary

    def to_dict(self):
        """JSON-able record of the scene (stored in the run record); `Scene.from_dict` rebuilds it exactly."""
        return {
            "kind": self.kind, "L": self.L, "Y": self.Y, "Z": self.Z, "d": self.d, "U": self.U,
            "R_inner": self.R_inner, "Rc": self.Rc, "R_outer": self.R_outer, "perimeter": self.perimeter,
            "chain_pitch": self.chain_pitch, "stationary_pitch": self.stationary_pitch, "n_chain": self.n_chain,
            "chain_s0": [float(v) for v in self.chain_s0],
            "n_stationary": self.n_stationary,
            "stationary_xy": [[float(a), float(b)] for a, b in self.stationary_xy],
            "stationary_region": [int(v) for v in self.stationary_region],
            "stationary_gap": [float(v) for v in self.stationary_gap],
            "stationary_s": [float(v) for v in self.stationary_s],
            # nan (in the curves) is stored as null: strict JSON
            "stationary_xi": [None if math.isnan(v) else float(v) for v in self.stationary_xi],
            "n_curve_rods": self.n_curve_rods, "ramp_length": self.ramp_length, "s_curve_eff": self.s_curve_eff,
            "theta": dict(self.theta), "x1": self.x1, "x2": self.x2, "notes": self.notes,
        }

    @classmethod
    def _from_record(cls, d):
        L, Rc, Y = float(d["L"]), float(d["Rc"]), float(d["Y"])
        xy = np.asarray(d["stationary_xy"], dtype=float).reshape(-1, 2)
        region = np.asarray(d["stationary_region"], dtype=np.int8)
        if "stationary_s" in d:
            st_s = np.asarray(d["stationary_s"], dtype=float)
        else:       # records written before it was stored: invert the loop parametrisation
            st_s = loop_arclength(xy, region, L, Rc + Y)
        if "stationary_xi" in d:
            st_xi = np.array([math.nan if v is None else float(v) for v in d["stationary_xi"]])
        else:
            S2 = L + math.pi * (Rc + Y)
            st_xi = np.select([region == 0, region == 2], [st_s, st_s - S2], math.nan)
        return cls(L=L, Y=Y, Z=float(d["Z"]), d=float(d["d"]), U=float(d["U"]), R_inner=float(d["R_inner"]), Rc=Rc,
                   chain_pitch=float(d["chain_pitch"]), stationary_pitch=float(d["stationary_pitch"]),
                   n_chain=int(d["n_chain"]), chain_s0=np.asarray(d["chain_s0"], dtype=float), stationary_xy=xy,
                   stationary_s=st_s, stationary_region=region,
                   stationary_gap=np.asarray(d["stationary_gap"], dtype=float), stationary_xi=st_xi,
                   n_curve_rods=int(d["n_curve_rods"]), ramp_length=float(d["ramp_length"]),
                   s_curve_eff=float(d["s_curve_eff"]), theta={k: float(v) for k, v in d["theta"].items()},
                   x1=float(d["x1"]), x2=float(d["x2"]), notes=str(d.get("notes", "")))

    def default_nu(self, case):
        """The cell means (Table 2): the track holds the whole charge."""
        return tuple(s.nu for s in case.species), "nu"

    # ---- initial states ----
    def packing(self, t=0.0):
        """Centres between the chain-axis loop (Rc) and the stationary-axis loop (Rc + Y) and the side walls;
        rods: chain at time t [s], then stationary."""
        rods = np.concatenate([self.chain_rods(t)[0], self.stationary_xy])
        Ro, m = self.R_outer, self.d
        return Packing(periodic=np.zeros(3, np.int64), L=np.zeros(3),
                       lo=np.array([-Ro - m, -Ro - m, -0.5 * self.Z]),
                       hi=np.array([self.L + Ro + m, Ro + m, 0.5 * self.Z]), walls=WALLS_LOOPS, side_walls=True,
                       geo=np.array([self.Rc, Ro, 0.5 * self.Z, self.L]), rods=rods, rod_d=self.d)

    def sample_centres(self, rng, r):
        """Uniform random centres (N, 3) [m] between the loops and the side walls for radii r (N,) [m]: rejection
        from the loops' bounding box, then z."""
        N = len(r)
        out = np.empty((N, 3))
        Ro, Rc, L = self.R_outer, self.Rc, self.L
        todo = np.arange(N)
        while len(todo):
            xy = np.stack([rng.uniform(-Ro, L + Ro, len(todo)), rng.uniform(-Ro, Ro, len(todo))], 1)
            rho, _ = spine_distance(xy, L)
            ok = (rho >= Rc + r[todo]) & (rho <= Ro - r[todo])
            out[todo[ok], :2] = xy[ok]
            todo = todo[~ok]
        out[:, 2] = rng.uniform(-0.5 * self.Z + r, 0.5 * self.Z - r)
        return out

    def shear_velocity(self, x):
        """Shear along the loops [m/s]: along the loop tangent, U (R_outer - rho) / Y clipped to [0, U], rho the
        distance from the spine; (N, 3)."""
        rho, e = spine_distance(x[:, :2], self.L)
        speed = self.U * np.clip((self.R_outer - rho) / self.Y, 0.0, 1.0)
        u = np.zeros((len(x), 3))
        u[:, 0] = -e[:, 1] * speed
        u[:, 1] = e[:, 0] * speed
        return u

    # ---- observation ----
    @property
    def observation(self):
        """The camera's window x1 <= x < x2 of the lower straight; not periodic."""
        return Observation(self.x1, self.x2, self.Y, self.Z, None)

    def to_observation(self, x):
        """Lower straight to window coordinates, y_win = y_track + Rc + Y; the mask keeps x1 <= x < x2 and
        -Y < y_win < 2 Y (the lower straight, not the upper one)."""
        x = np.array(x, dtype=float)
        x[:, 1] += self.Rc + self.Y
        m = (x[:, 0] >= self.x1) & (x[:, 0] < self.x2) & (x[:, 1] > -self.Y) & (x[:, 1] < 2 * self.Y)
        return x[m], m

    def loop_geometry(self):
        """(L, Rc, Y, Z) [m]: straight length, chain-axis loop radius, gap, depth."""
        return self.L, self.Rc, self.Y, self.Z

    # ---- meshes and pictures ----
    def boundary_meshes(self, t=0.0, n_arc=None, n_z=None, max_edge=None):
        """"chain_rods" (at time t [s]), "inner_wall", "stationary", "side_camera", "side_far" (geometry.mesh)."""
        from .mesh import track_meshes
        n_arc, n_z, max_edge = mesh_knobs(n_arc, n_z, max_edge)
        return track_meshes(self, n_arc, n_z, max_edge, t)

    @property
    def bounds(self):
        # sprocket axes at (0, 0) and (L, 0); the outer rods' axes on the loop of radius R_outer
        R = self.R_outer + self.d / 2
        return -R, self.L + R, -R, R, -self.Z / 2, self.Z / 2

    def picture(self, t=0.0):
        """The rods (chain advanced by U t along the loop), the inner base loop, the outer bumpy band, the far plate,
        the outline of the camera-side plate, the base lines of both boundaries, and the observation window."""
        pieces = self.boundary_meshes(t=t)
        xy, tg, nm, _ = self.chain_rods(t)
        sxy, stg, snm, _ = self.stationary_frames()
        ylo, yhi = -(self.Rc + self.Y), -self.Rc
        return [
            Piece("chain rods", "rod", "rods", (xy, tg, nm, self.d, self.Z)),
            Piece("stationary rods", "rod", "rods", (sxy, stg, snm, self.d, self.Z)),
            Piece("inner wall", "rod", "mesh", pieces["inner_wall"]),
            Piece("stationary band", "rod", "mesh", pieces["stationary"]),
            Piece("far wall", "wall", "mesh", pieces["side_far"]),
            Piece("glass wall", "glass", "outline", pieces["side_camera"]),
            # the base lines of both boundaries as seen through the glass (their sheets are edge-on in this view)
            Piece("inner outline", "line", "outline", pieces["inner_wall"]),
            Piece("band outline", "line", "outline", pieces["stationary"]),
            Piece("observation window", "marker", "rect",
                  ((self.x1, ylo, self.Z / 2), (self.x2 - self.x1, 0, 0), (0, yhi - ylo, 0))),
        ]

    def describe(self):
        return ([f"  chain: {self.n_chain} rods on Rc = {self.Rc * 1e3:.4f} mm; stationary: {self.n_stationary} rods "
                 f"on R = {self.R_outer * 1e3:.4f} mm"] + bumpiness_lines(sorted(self.theta.items())))


def _march(cell, xi0, ramp, xi_end):
    """Rod axes along one straight from its upstream end, for a ramp of length `ramp` [m].

    The gap between rods k and k+1 is the schedule evaluated at the gap's midpoint m = xi_k + d/2 + s/2:
    s = s_c + (s_straight - s_c) m / ramp on the ramp, solved exactly as s = (s_c + a (xi_k + d/2)) / (1 - a/2)
    with a = (s_straight - s_c) / ramp; s = s_straight downstream of the ramp. Rods are added while xi <= xi_end.
    Returns xi (k,) [m]."""
    d, s_c, s_st = cell.d, cell.s_curve, cell.s_straight
    a = (s_st - s_c) / ramp
    xs = [xi0]
    while True:
        x = xs[-1]
        s = (s_c + a * (x + 0.5 * d)) / (1.0 - 0.5 * a)
        if x + 0.5 * d + 0.5 * s >= ramp:
            s = s_st
        nxt = x + d + s
        if nxt > xi_end + 1e-12:
            return np.array(xs)
        xs.append(nxt)


def _straight_rods(cell, xi0, xi_end):
    """Rod axes along one straight: first rod at xi0, last rod exactly at xi_end (so that the gaps to both curves
    are as prescribed), schedule of section 4 in between.

    The ramp length is tuned near L/2 (within 20 %) so that a whole number of rods fits: at the
    ramp length where the rod count steps up, the extra rod lands exactly on xi_end; it is found by bisection.
    Returns (xi (k,) [m], ramp length [m])."""
    h, p_s = 0.5 * cell.L, cell.d + cell.s_straight
    if cell.s_straight == cell.s_curve:         # no ramp: uniform spacing, fit by the count alone
        xi = _march(cell, xi0, h, xi_end)
        return xi, h
    lo_list = np.linspace(0.8 * h, min(1.2 * h, cell.L - 2 * p_s), 161)
    counts = np.array([len(_march(cell, xi0, r, xi_end)) for r in lo_list])
    steps = np.nonzero(np.diff(counts) != 0)[0]
    if len(steps) == 0:
        raise CaseError("cell.s_straight", "could not fit the stationary spacing schedule into the straight",
                        "check L, d, s_curve and s_straight")
    k = steps[np.argmin(np.abs(lo_list[steps] - h))]
    a, b = lo_list[k], lo_list[k + 1]
    na = counts[k]
    for _ in range(60):
        m = 0.5 * (a + b)
        if len(_march(cell, xi0, m, xi_end)) == na:
            a = m
        else:
            b = m
    xi = _march(cell, xi0, b, xi_end + 1e-9)
    return xi, b


def track_scene(case):
    """Race-track geometry of `case` (a granseg.cases.Case).

    Rc: R_inner adjusted to the nearest radius that makes the chain loop a whole number of pitches.
    Stationary rods: closely spaced (gap >= s_curve, chord based) in the curves, the spacing schedule of section 4
    along each straight. The observation window x1..x2 must lie in the downstream half of the lower straight.
    """
    c = case.cell
    p_c, p_s = chain_pitch(c), stationary_pitch(c)
    h = 0.5 * c.L
    if not (c.x1 >= h - 1e-12 and c.x2 <= c.L + 1e-12):
        raise CaseError("cell.x1/cell.x2",
                        f"the window [{c.x1 * 1e3:.4g}, {c.x2 * 1e3:.4g}] mm is not in the downstream half "
                        f"[{h * 1e3:.4g}, {c.L * 1e3:.4g}] mm of the straight, where the stationary spacing is uniform",
                        "choose L/2 <= x1 < x2 <= L")
    # chain loop: whole number of pitches
    P_nom = 2.0 * c.L + 2.0 * math.pi * c.R_inner
    n_chain = int(round(P_nom / p_c))
    Rc = (n_chain * p_c - 2.0 * c.L) / (2.0 * math.pi)
    if Rc <= c.d:
        raise CaseError("cell.R_inner", f"chain loop radius {Rc * 1e3:.4g} mm is not larger than the rod diameter",
                        "use a larger R_inner")
    chain_s0 = (np.arange(n_chain) + 0.5) * p_c
    Ro = Rc + c.Y
    # curves: n rods whose neighbouring axes are at least d + s_curve apart (chord)
    chord_min = c.d + c.s_curve
    dphi_min = 2.0 * math.asin(min(1.0, chord_min / (2.0 * Ro)))
    n_curve = int(math.floor(math.pi / dphi_min + 1e-9))
    dphi = math.pi / n_curve
    s_curve_eff = 2.0 * Ro * math.sin(0.5 * dphi) - c.d
    # first straight rod at distance d + s_curve from the last rod of the preceding curve; last straight rod at
    # distance d + s_straight from the first rod of the next curve (the downstream half keeps its spacing)
    sag, half = Ro * (1.0 - math.cos(0.5 * dphi)), Ro * math.sin(0.5 * dphi)
    xi0 = math.sqrt(chord_min ** 2 - sag ** 2) - half
    xi_end = c.L + half - math.sqrt((c.d + c.s_straight) ** 2 - sag ** 2)
    xi, ramp_len = _straight_rods(c, xi0, xi_end)
    S1, S2, S3 = c.L, c.L + math.pi * Ro, 2.0 * c.L + math.pi * Ro
    arc = (np.arange(n_curve) + 0.5) * dphi * Ro
    parts_s = [xi, S1 + arc, S2 + xi, S3 + arc]
    parts_xi = [xi, np.full(n_curve, np.nan), xi, np.full(n_curve, np.nan)]
    st_s = np.concatenate(parts_s)
    st_xi = np.concatenate(parts_xi)
    st_xy, _, _, st_reg = loop_frame(st_s, c.L, Ro)
    gap = np.linalg.norm(np.roll(st_xy, -1, axis=0) - st_xy, axis=1) - c.d
    if gap.min() < -1e-12:
        raise CaseError("cell.s_curve", f"stationary rods overlap by {-gap.min() * 1e3:.3g} mm",
                        "report this: the rod placement should prevent it")
    n_st = len(xi)
    # gaps inside each straight (exclude the junction gap to the next curve)
    gaps_straight = np.diff(xi) - c.d
    mid = xi[:-1] + 0.5 * np.diff(xi)
    ramp = gaps_straight[mid < ramp_len]
    down_gap_end = gap[n_st - 1]          # last straight rod -> first rod of the next curve
    if ramp_len > c.x1 - p_s:
        raise CaseError("cell.x1", f"the window starts at {c.x1 * 1e3:.4g} mm, inside the spacing ramp (which ends at "
                        f"{ramp_len * 1e3:.4g} mm)", "move the window downstream")
    in_window = (xi >= c.x1 - p_s) & (xi <= c.x2 + p_s)
    win_pitch = np.diff(xi[in_window])
    if len(win_pitch) == 0 or np.max(np.abs(win_pitch - p_s)) > 1e-9:
        raise CaseError("cell.x1/cell.x2", "the stationary rods under the window are not uniformly spaced",
                        "move the window downstream of L/2 + one pitch")
    theta = {
        "chain": case.theta(c.s_chain),
        "curves": case.theta(max(0.0, s_curve_eff)),
        "straight_upstream_min": case.theta(c.s_curve),
        "straight_upstream_max": case.theta(c.s_straight),
        "straight_downstream": case.theta(c.s_straight),
    }
    notes = (f"Rc = {Rc * 1e3:.4f} mm (R_inner {c.R_inner * 1e3:.4g} mm adjusted by {(Rc - c.R_inner) * 1e3:+.4f} mm "
             f"so the chain loop is {n_chain} pitches of {p_c * 1e3:.4g} mm = {n_chain * p_c * 1e3:.5g} mm); "
             f"stationary: {n_st} rods per straight (first at {xi0 * 1e3:.3f} mm, last at {xi[-1] * 1e3:.3f} mm "
             f"from the upstream end; {len(ramp)} ramp gaps from {ramp.min() * 1e3 if len(ramp) else 0:.3f} to "
             f"{ramp.max() * 1e3 if len(ramp) else 0:.3f} mm over a ramp of {ramp_len * 1e3:.2f} mm (L/2 = {h * 1e3:.4g} mm, "
             f"tuned so a whole number of rods fits); downstream pitch {p_s * 1e3:.4g} mm; gap to the next "
             f"curve {down_gap_end * 1e3:.3f} mm), {n_curve} rods per curve at radius {Ro * 1e3:.4f} mm "
             f"(gap {s_curve_eff * 1e3:.4f} mm); {len(st_s)} stationary rods in all")
    return TrackScene(L=c.L, Y=c.Y, Z=c.Z, d=c.d, U=case.U, R_inner=c.R_inner, Rc=Rc, chain_pitch=p_c,
                      stationary_pitch=p_s, n_chain=n_chain, chain_s0=chain_s0, stationary_xy=st_xy,
                      stationary_s=st_s, stationary_region=st_reg, stationary_gap=gap, stationary_xi=st_xi,
                      n_curve_rods=n_curve, ramp_length=ramp_len, s_curve_eff=s_curve_eff, theta=theta, x1=c.x1, x2=c.x2, notes=notes)
