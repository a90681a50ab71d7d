"""The whole race track (paper Fig 1) for the hard-sphere kernel: geometry and wall kernels (numba).

Track coordinates (contracts.md): sprocket axes at (0, 0) and (L, 0); the chain's rod axes on the loop of radius
Rc about the spine segment (0,0)-(L,0) (the chain's base surface is that loop), the stationary rod axes on the loop
of radius Ro = Rc + Y (the outer base surface). Loop arclength s starts at (0, -R) and runs counter-clockwise
(seen from +z): +x along the lower straight. Side walls at z = +Z/2 (camera glass) and z = -Z/2 (far side).
A sphere lives between the loops, Rc < rho < Ro (rho: distance of its centre from the spine).

* Chain rods: cylinders of radius d/2 along z, rod k at arclength (k + 1/2) p + U t (mod the perimeter n p). On the
  straights they translate at U along the loop; round a sprocket they turn rigidly with it (angular speed U / Rc
  about its axis), so the surface velocity at a contact point c is (U / Rc) z x (c - C), C the sprocket axis.
* Chain base: the loop rho = Rc moving with the chain (surface velocity U along the tangent); outer base: the
  loop rho = Ro at rest. They share the impact parameters of their rods.
* Stationary rods: at the given axes (the scene's spacing schedule), at rest.

Wall keys (second index of the wall table, as the window's): 0 stationary rods and outer base, 1 chain rods and
chain base, 2 camera wall (z = +Z/2), 3 far wall (z = -Z/2).

Exact impacts (backtrack = 1): the time s since first touch is found on the true relative path. For a stationary
rod, a base plane or a side wall the sphere's ballistic path against a fixed surface gives a quadratic; for a chain
rod the axis moves along the loop (straight or arc) during s, so |x - v s - A(t - s)| = d/2 + r is solved by
Newton's method from the straight-line root (exact at once on a straight; converged to round-off on an arc). The
curved bases are cylinders about the sprocket axes: a rotating cylinder is invariant, so a quadratic again.
Neighbour search: chain rods from the sphere's arclength on the chain loop (uniform pitch: the nearest index from
(s - U t) / p); stationary rods from bins of arclength on the outer loop, each bin listing the rods that can reach
it. No loop over all rods.
"""
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .walls import impact

# tp (track parameters) layout, float64
T_L, T_RC, T_RO, T_Z, T_ROD, T_U, T_PC, T_NC, T_BIN, T_NBIN, T_RMAX = range(11)
N_TP = 11
_NEWTON = 12     # Newton iterations at most for a chain rod on an arc (converges in 3-4)


@dataclass(frozen=True, eq=False)
class Track:
    """The race track for reference_dem.simulate. Lengths [m], U [m/s].

    straight: straight length L (distance between the sprocket axes); Y: gap; Z: depth; d: rod diameter; Rc:
    chain-axis loop radius (the scene's, so that the loop is n_chain whole pitches); chain_pitch; n_chain;
    stationary_xy (m, 2): stationary rod axes; stationary_s (m,): their arclength on the outer loop (Rc + Y)."""
    straight: float
    Y: float
    Z: float
    d: float
    U: float
    Rc: float
    chain_pitch: float
    n_chain: int
    stationary_xy: np.ndarray = field(repr=False)
    stationary_s: np.ndarray = field(repr=False)
    kind = "track"

    def __post_init__(self):
        for name in ("straight", "Y", "Z", "d", "Rc", "chain_pitch"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val > 0):
                raise ValueError(f"Track.{name} = {val!r}: must be a positive length in metres")
        P = 2.0 * self.straight + 2.0 * math.pi * self.Rc
        if abs(self.n_chain * self.chain_pitch - P) > 1e-9 * P:
            raise ValueError(f"Track: the chain loop 2 L + 2 pi Rc = {P} m is not n_chain x chain_pitch = "
                             f"{self.n_chain * self.chain_pitch} m; build it from the scene (Rc adjusted)")
        xy = np.ascontiguousarray(self.stationary_xy, dtype=np.float64).reshape(-1, 2)
        s = np.ascontiguousarray(self.stationary_s, dtype=np.float64).reshape(-1)
        if len(xy) != len(s) or len(s) == 0:
            raise ValueError("Track: stationary_xy (m, 2) and stationary_s (m,) must describe the same m > 0 rods")
        object.__setattr__(self, "stationary_xy", xy)
        object.__setattr__(self, "stationary_s", s)

    @property
    def Ro(self):
        """Radius of the loop of stationary rod axes, Rc + Y [m]."""
        return self.Rc + self.Y

    @property
    def lo(self):
        m = self.d
        return np.array([-self.Ro - m, -self.Ro - m, -0.5 * self.Z])

    @property
    def L(self):
        """Edge lengths of the bounding box [m] (the cell list's domain; nothing is periodic)."""
        m = self.d
        return np.array([self.straight + 2 * (self.Ro + m), 2 * (self.Ro + m), self.Z])

    @property
    def periodic(self):
        return np.zeros(3, np.int64)

    @property
    def volume(self):
        """Volume between the axis loops and the side walls [m^3] (the track scene's volume)."""
        return (2.0 * self.straight * self.Y + math.pi * (self.Ro ** 2 - self.Rc ** 2)) * self.Z

    def kernel_arrays(self, r_max):
        """(tp (N_TP,), stationary xy (m, 2), bin start (nb + 1,), bin rods) for spheres of radius <= r_max [m].

        The outer loop's arclength is cut into bins of about a stationary pitch; a bin lists every rod whose
        arclength lies within 2 (d/2 + r_max) of it (cyclic), which holds every rod a sphere projected into the bin
        can touch (the projection shortens arcs by at most Ro / (Ro - d/2 - r_max) in the curves)."""
        Ro = self.Ro
        Po = 2.0 * self.straight + 2.0 * math.pi * Ro
        reach = 2.0 * (0.5 * self.d + r_max)
        nb = max(1, int(Po / max(self.d, 1e-6)))
        hb = Po / nb
        s = np.mod(self.stationary_s, Po)
        lists = [[] for _ in range(nb)]
        for k, sk in enumerate(s):
            b0 = int(math.floor((sk - reach) / hb))
            b1 = int(math.floor((sk + reach) / hb))
            for b in range(b0, b1 + 1):
                lists[b % nb].append(k)
        start = np.zeros(nb + 1, np.int64)
        start[1:] = np.cumsum([len(set(q)) for q in lists])
        rods = np.array([k for q in lists for k in sorted(set(q))], np.int64)
        tp = np.zeros(N_TP)
        tp[T_L], tp[T_RC], tp[T_RO], tp[T_Z], tp[T_ROD], tp[T_U] = (self.straight, self.Rc, Ro, self.Z,
                                                                    0.5 * self.d, self.U)
        tp[T_PC], tp[T_NC], tp[T_BIN], tp[T_NBIN], tp[T_RMAX] = self.chain_pitch, self.n_chain, hb, nb, r_max
        return tp, self.stationary_xy, start, rods


# ------------------------------------------------------------------------------------------ loop geometry
def spine_np(x, Ls):
    """Distance [m] of the centres x (N, >= 2) from the spine segment (0,0)-(Ls,0) (numpy)."""
    dx = x[:, 0] - np.clip(x[:, 0], 0.0, Ls)
    return np.hypot(dx, x[:, 1])


@njit(cache=True, error_model="numpy")
def spine(x, y, Ls):
    """(rho, ex, ey): distance [m] of (x, y) from the spine segment (0,0)-(Ls,0) and the unit vector from its
    nearest spine point."""
    qx = min(max(x, 0.0), Ls)
    dx = x - qx
    rho = math.sqrt(dx * dx + y * y)
    if rho > 0.0:
        return rho, dx / rho, y / rho
    return 0.0, 0.0, -1.0


@njit(cache=True, error_model="numpy")
def arclength(x, y, Ls, R):
    """Arclength [m] on the loop of radius R of the point's projection from the spine (0 <= s < perimeter)."""
    S1 = Ls
    S2 = Ls + math.pi * R
    S3 = 2.0 * Ls + math.pi * R
    if x > Ls:
        return S1 + (math.atan2(y, x - Ls) + 0.5 * math.pi) * R
    if x < 0.0:
        phi = math.atan2(y, x)
        if phi < 0.0:
            phi += 2.0 * math.pi
        return S3 + (phi - 0.5 * math.pi) * R
    if y < 0.0:
        return x
    return S2 + (Ls - x)


@njit(cache=True, error_model="numpy")
def loop_point(s, Ls, R):
    """(px, py, tx, ty, cx, curve) at arclength s [m] of the loop of radius R: point, unit tangent (direction of the
    flow), the abscissa of the sprocket axis of the curve (0 or Ls) and curve = 1 in a curve, else 0."""
    P = 2.0 * Ls + 2.0 * math.pi * R
    s = s % P
    S1 = Ls
    S2 = Ls + math.pi * R
    S3 = 2.0 * Ls + math.pi * R
    if s < S1:
        return s, -R, 1.0, 0.0, 0.0, 0
    if s < S2:
        phi = -0.5 * math.pi + (s - S1) / R
        c = math.cos(phi)
        sn = math.sin(phi)
        return Ls + R * c, R * sn, -sn, c, Ls, 1
    if s < S3:
        return Ls - (s - S2), R, -1.0, 0.0, 0.0, 0
    phi = 0.5 * math.pi + (s - S3) / R
    c = math.cos(phi)
    sn = math.sin(phi)
    return R * c, R * sn, -sn, c, 0.0, 1


@njit(cache=True, error_model="numpy")
def track_bound(x, v, radius, tp, skin):
    """Wall term of the approach bound [m/s] (simulate.approach_bound's for the track): spheres within reach of the
    chain side approach it at most at |v_xy - U t| + (U / Rc) (2 (d/2 + r) + skin) in a curve or within that
    span of a join (a rod's rigid turn and its axis direction differ from U t by at most that over the contact
    region), else |v_xy - U t|; the outer side at |v_xy|, a side wall at |v_z|."""
    Ls = tp[T_L]
    Rc = tp[T_RC]
    Ro = tp[T_RO]
    zw = 0.5 * tp[T_Z]
    rod = tp[T_ROD]
    U = tp[T_U]
    om = abs(U) / Rc
    g2 = 0.0
    for i in range(x.shape[0]):
        ri = radius[i]
        reach = ri + rod + skin
        rho, ex, ey = spine(x[i, 0], x[i, 1], Ls)
        if rho - Rc < reach:
            a0 = v[i, 0] + U * ey      # v - U t, t = z x e = (-ey, ex)
            a1 = v[i, 1] - U * ex
            q = math.sqrt(a0 * a0 + a1 * a1)
            span = 2.0 * (rod + ri) + skin
            if x[i, 0] < span or x[i, 0] > Ls - span:   # in a curve, or near a join: a rod within reach may turn
                q += om * span
            if q * q > g2:
                g2 = q * q
        if Ro - rho < reach:
            q = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
            if q > g2:
                g2 = q
        if zw - abs(x[i, 2]) < ri + skin:
            q = v[i, 2] * v[i, 2]
            if q > g2:
                g2 = q
    return math.sqrt(g2)


# ------------------------------------------------------------------------------------------ impacts
@njit(cache=True, error_model="numpy")
def _root_back(d2, b, a, rt2):
    """Smallest s >= 0 with |p - q s|^2 = rt2 given d2 = |p|^2, b = p.q, a = |q|^2 (cancellation-free roots)."""
    c = d2 - rt2
    disc = math.sqrt(max(b * b - a * c, 0.0))
    if c < 0.0:       # inside the contact radius now, outside before: b < 0
        return c / (b - disc)
    return c / (b + disc)   # outside a concave surface's contact radius now (b > 0)


@njit(cache=True, error_model="numpy")
def chain_rod_back(x0, x1, v0, v1, sk, U, Ls, Rc, rc, s_lin):
    """Time s [s] since first touch of a sphere at (x0, x1) moving at (v0, v1) (xy) with the chain rod whose axis is
    at arclength sk now (its axis at time -s is at sk - U s): the root of |x - v s - A(sk - U s)| = rc near the
    straight-line estimate s_lin. Returns (s, axis x, axis y, tangent x, tangent y, sprocket cx, curve) at touch."""
    s = s_lin
    for it in range(_NEWTON):
        ax, ay, tx, ty, cx, cv = loop_point(sk - U * s, Ls, Rc)
        p0 = x0 - v0 * s - ax
        p1 = x1 - v1 * s - ay
        f = p0 * p0 + p1 * p1 - rc * rc
        q0 = -v0 + U * tx          # dp/ds
        q1 = -v1 + U * ty
        fp = 2.0 * (p0 * q0 + p1 * q1)
        if fp == 0.0:
            break
        ds = f / fp
        s -= ds
        if abs(ds) <= 1e-15 * (abs(s) + 1e-300) or ds == 0.0:
            break
    if s < 0.0:
        s = 0.0
    ax, ay, tx, ty, cx, cv = loop_point(sk - U * s, Ls, Rc)
    return s, ax, ay, tx, ty, cx, cv


@njit(cache=True, error_model="numpy")
def _chain_rods(i, x, v, w, disp, radius, mass, inertia, species, tp, t, wall_tab, stats, dt, backtrack, tally):
    """Collide sphere i with the chain rods near it; returns 0, or -1 if its centre is inside a rod."""
    Ls = tp[T_L]
    Rc = tp[T_RC]
    rod = tp[T_ROD]
    U = tp[T_U]
    p = tp[T_PC]
    nc = tp[T_NC]
    P = nc * p
    ri = radius[i]
    rc = ri + rod
    s = species[i]
    ssph = arclength(x[i, 0], x[i, 1], Ls, Rc)
    k0 = math.floor((ssph - U * t) / p)
    K = int(1.2 * rc / p) + 1
    for dk in range(-K, K + 1):
        sk = ((k0 + dk + 0.5) * p + U * t) % P
        ax, ay, tx, ty, cx, cv = loop_point(sk, Ls, Rc)
        dx = x[i, 0] - ax
        dy = x[i, 1] - ay
        d2 = dx * dx + dy * dy
        if d2 >= rc * rc:
            continue
        if d2 < rod * rod:
            return -1
        qx = v[i, 0] - U * tx        # relative to the axis: the rigid turn adds nothing along the normal
        qy = v[i, 1] - U * ty
        if qx * dx + qy * dy >= 0.0:
            continue
        s_back = 0.0
        if backtrack:
            sb = _root_back(d2, qx * dx + qy * dy, qx * qx + qy * qy, rc * rc)
            if sb <= dt:     # on the true path (the axis may be on an arc): Newton from the straight-line root
                sb, ax, ay, tx, ty, cx, cv = chain_rod_back(x[i, 0], x[i, 1], v[i, 0], v[i, 1], sk, U, Ls, Rc, rc, sb)
            if sb <= dt:
                s_back = sb
                dx = x[i, 0] - v[i, 0] * sb - ax
                dy = x[i, 1] - v[i, 1] * sb - ay
            else:
                ax, ay, tx, ty, cx, cv = loop_point(sk, Ls, Rc)
        dist = math.sqrt(dx * dx + dy * dy)
        nx = dx / dist
        ny = dy / dist
        if cv == 1:     # turning with the sprocket: omega z x (c - C), c the contact point
            om = U / Rc
            c0 = ax + rod * nx - cx
            c1 = ay + rod * ny
            ux = -om * c1
            uy = om * c0
        else:
            ux = U * tx
            uy = U * ty
        impact(i, nx, ny, 0.0, ux, uy, s_back, x, v, w, disp, radius, mass, inertia, wall_tab[s, 1, 0],
               wall_tab[s, 1, 1], wall_tab[s, 1, 2], 0.0, stats, rc - math.sqrt(d2), tally, 1)
    return 0


@njit(cache=True, error_model="numpy")
def _stationary_rods(i, x, v, w, disp, radius, mass, inertia, species, tp, st_xy, bstart, brods, wall_tab, stats,
                     dt, backtrack, tally):
    """Collide sphere i with the stationary rods of its arclength bin; returns 0, or -1 if inside a rod."""
    rod = tp[T_ROD]
    ri = radius[i]
    rc = ri + rod
    s = species[i]
    so = arclength(x[i, 0], x[i, 1], tp[T_L], tp[T_RO])
    nb = int(tp[T_NBIN])
    b = int(so / tp[T_BIN])
    if b >= nb:
        b = nb - 1
    for m in range(bstart[b], bstart[b + 1]):
        k = brods[m]
        dx = x[i, 0] - st_xy[k, 0]
        dy = x[i, 1] - st_xy[k, 1]
        d2 = dx * dx + dy * dy
        if d2 >= rc * rc:
            continue
        if d2 < rod * rod:
            return -1
        qx = v[i, 0]
        qy = v[i, 1]
        b_ = qx * dx + qy * dy
        if b_ >= 0.0:
            continue
        s_back = 0.0
        if backtrack:
            sb = _root_back(d2, b_, qx * qx + qy * qy, rc * rc)
            if sb <= dt:
                s_back = sb
                dx -= qx * sb
                dy -= qy * sb
        dist = math.sqrt(dx * dx + dy * dy)
        impact(i, dx / dist, dy / dist, 0.0, 0.0, 0.0, s_back, x, v, w, disp, radius, mass, inertia,
               wall_tab[s, 0, 0], wall_tab[s, 0, 1], wall_tab[s, 0, 2], 0.0, stats, rc - math.sqrt(d2), tally, 0)
    return 0


@njit(cache=True, error_model="numpy")
def _bases(i, x, v, w, disp, radius, mass, inertia, species, tp, wall_tab, stats, dt, backtrack, tally):
    """The chain base (rho = Rc, moving at U along the loop) and the outer base (rho = Ro, at rest)."""
    Ls = tp[T_L]
    Rc = tp[T_RC]
    Ro = tp[T_RO]
    U = tp[T_U]
    ri = radius[i]
    s = species[i]
    curve = x[i, 0] < 0.0 or x[i, 0] > Ls
    cx = 0.0 if x[i, 0] < 0.0 else Ls
    for side in (1, 0):
        rho, ex, ey = spine(x[i, 0], x[i, 1], Ls)
        if side == 1:
            ov = ri - (rho - Rc)
            vn = v[i, 0] * ex + v[i, 1] * ey      # along the normal e (base -> sphere)
            if ov <= 0.0 or vn >= 0.0:
                continue
            nsg = 1.0
            rt = Rc + ri
        else:
            ov = ri - (Ro - rho)
            vn = -(v[i, 0] * ex + v[i, 1] * ey)   # normal -e
            if ov <= 0.0 or vn >= 0.0:
                continue
            nsg = -1.0
            rt = Ro - ri
        s_back = 0.0
        nx = nsg * ex
        ny = nsg * ey
        if backtrack:
            if curve:    # a cylinder about the sprocket axis (turning in itself for the chain): quadratic
                p0 = x[i, 0] - cx
                p1 = x[i, 1]
                sb = _root_back(p0 * p0 + p1 * p1, p0 * v[i, 0] + p1 * v[i, 1],
                                v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1], rt * rt)
                if sb <= dt:
                    s_back = sb
                    p0 -= v[i, 0] * sb
                    p1 -= v[i, 1] * sb
                    q = math.sqrt(p0 * p0 + p1 * p1)
                    nx = nsg * p0 / q
                    ny = nsg * p1 / q
            else:
                sb = ov / abs(vn)
                if sb <= dt:
                    s_back = sb
        # chain base: the surface moves at U along the tangent t = z x e (straight or turning at radius Rc)
        ux = -U * ny if side == 1 else 0.0
        uy = U * nx if side == 1 else 0.0
        impact(i, nx, ny, 0.0, ux, uy, s_back, x, v, w, disp, radius, mass, inertia, wall_tab[s, side, 0],
               wall_tab[s, side, 1], wall_tab[s, side, 2], 0.0, stats, ov, tally, side)


@njit(cache=True, error_model="numpy")
def track_walls(i, x, v, w, disp, radius, mass, inertia, species, tp, st_xy, bstart, brods, t, wall_tab, stats,
                dt, backtrack, tally):
    """Resolve every contact of sphere i with the track's boundaries at time t [s] after a step dt [s] (in place).
    Returns 0, or -1 if the sphere's centre left the channel (behind a base, beyond a side wall, inside a rod)."""
    ri = radius[i]
    rod = tp[T_ROD]
    zw = 0.5 * tp[T_Z]
    rho, ex, ey = spine(x[i, 0], x[i, 1], tp[T_L])
    if rho <= tp[T_RC] or rho >= tp[T_RO] or x[i, 2] <= -zw or x[i, 2] >= zw:
        return -1
    if rho - tp[T_RC] < ri + rod:
        if _chain_rods(i, x, v, w, disp, radius, mass, inertia, species, tp, t, wall_tab, stats, dt, backtrack,
                       tally) < 0:
            return -1
    if tp[T_RO] - rho < ri + rod:
        if _stationary_rods(i, x, v, w, disp, radius, mass, inertia, species, tp, st_xy, bstart, brods, wall_tab,
                            stats, dt, backtrack, tally) < 0:
            return -1
    _bases(i, x, v, w, disp, radius, mass, inertia, species, tp, wall_tab, stats, dt, backtrack, tally)
    z = x[i, 2]
    if zw - z < ri and v[i, 2] > 0.0:
        ov = ri - (zw - z)
        sb = ov / v[i, 2] if backtrack else 0.0
        impact(i, 0.0, 0.0, -1.0, 0.0, 0.0, sb if sb <= dt else 0.0, x, v, w, disp, radius, mass, inertia,
               wall_tab[species[i], 2, 0], wall_tab[species[i], 2, 1], wall_tab[species[i], 2, 2], 0.0, stats, ov,
               tally, 2)
    z = x[i, 2]
    if z + zw < ri and v[i, 2] < 0.0:
        ov = ri - (z + zw)
        sb = ov / -v[i, 2] if backtrack else 0.0
        impact(i, 0.0, 0.0, 1.0, 0.0, 0.0, sb if sb <= dt else 0.0, x, v, w, disp, radius, mass, inertia,
               wall_tab[species[i], 3, 0], wall_tab[species[i], 3, 1], wall_tab[species[i], 3, 2], 0.0, stats, ov,
               tally, 3)
    return 0
