"""Hopkins & Louge (1991) time-stepped hard spheres: the stepping kernel and a small Python API.

Each step (paper, section 3):
1. dt from the overlap tolerance and the fastest possible approach speed: dt = tol r_small / g_max, with
   g_max the largest relative speed over the Verlet pairs and over the spheres near a wall (approach_bound),
   so that no contact can close by more than tol r_small in one step and no impact is missed;
2. ballistic flight of every sphere (plus an optional residual gravity), periodic wrap;
3. every pair of the Verlet list that overlaps and approaches collides with Walton's operator
   (collision.py); then every sphere against the walls and rods (walls.py). Pairs and walls are visited in a
   fixed order, so a run is deterministic;
4. with backtrack (default) each impact is resolved as at first touch, traced back along the ballistic flight,
   and the spheres are moved on as an event-driven simulation would have them (walls.py explains).
The Verlet list (grid.py) is rebuilt only when the next step could bring an unlisted pair into contact (a
displacement criterion relative to the mean shear, see advance); dt is also capped by the skin.

Failure detection (status codes, each message names the knob to change):
overlap past min(overlap_fail_factor x tol, overlap_limit) (told apart: a time-step problem, or clustering/jamming when
many impacts are between spheres already in contact), a centre leaving the gap (escape), a speed above speed_limit
(energy growing without a source), a collision rate above collapse_rate per sphere per step (inelastic
collapse), non-finite values, and (fully periodic box, no gravity) kinetic energy rising.

Arrays: x, v, omega (N, 3) float64 [m, m/s, rad/s]; radius, mass (N,) [m, kg]; species (N,) int (0 = A, 1 = B).
Impact tables: pair (S, S, 3) and wall (S, 4, 3) of (e, mu_f, beta_0); wall keys in walls.WALL_KEYS.
"""
import math
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .collision import collide_pair_full
from . import parallel as _par
from .grid import build_pairs, min_image
from .tally import N_TALLY, add_flight, add_virial, record
from .thermal import N_THERMAL, TH_E_HI, TH_E_LO, TH_N_HI, TH_N_LO, TH_ON, ThermalBox, thermal_walls  # noqa: F401
from .track import track_bound, track_walls
from .walls import window_walls

# Kernels in reference_dem/ use error_model="numpy": divisions carry no zero-division branch (IEEE results, identical
# for every nonzero divisor; a 0/0 would end as the non-finite failure instead of a ZeroDivisionError). ~1.5 % faster.

# stats vector layout (float64)
# S_BLK_*: collisions and steps of the current collapse-test block (carried across calls of advance)
# S_TAU: time since the last list build [s]; S_PERSIST: sphere pairs that touched before the current step
S_STEPS, S_PP, S_WALL, S_OVL_SUM, S_OVL_MAX, S_REBUILDS, S_SLIDING, S_BLK_COLL, S_BLK_STEPS, S_TAU, S_PERSIST = \
    range(11)
N_STATS = 11

OK, FAIL_OVERLAP, FAIL_ESCAPE, FAIL_SPEED, FAIL_COLLAPSE, FAIL_NONFINITE, FAIL_ENERGY = range(7)
STATUS_NAMES = {OK: "ok", FAIL_OVERLAP: "overlap", FAIL_ESCAPE: "escape", FAIL_SPEED: "speed",
                FAIL_COLLAPSE: "collapse", FAIL_NONFINITE: "nonfinite", FAIL_ENERGY: "energy"}

OVERLAP_TOLERANCE = 0.01   # default largest overlap per step / smaller radius (the adapter's setting uses this one;
                           # every recorded run used 0.01)
OVERLAP_LIMIT = 0.1   # default absolute cap of the failure threshold, overlap / smaller radius: past a few % the
                      # spheres are no longer hard (enduring multi-contacts), whatever the tolerance
_COLLAPSE_BLOCK = 2000  # steps over which the collision rate is averaged for the collapse test


@njit(cache=True, error_model="numpy")
def approach_bound(x, v, radius, pairs, npairs, is_window, Y, Z, rod_r, U, skin):
    """Upper bound [m/s] of the approach speed of every contact that can form in the next step.

    While the Verlet list is valid only listed pairs can touch, and their approach speed is at most
    |v_i - v_j|; only spheres within skin of a boundary can reach it, with approach speed at most
    |v - u_wall| (in the xy plane for the rods and base planes, |v_z| for a side wall). This is about 1.5-2x
    tighter than 2 max|v| (or max|v| + U); dt = tol r_small / bound keeps the overlap closed in one step below
    tol r_small.
    """
    g2 = 0.0
    for k in range(npairs):
        i = pairs[k, 0]
        j = pairs[k, 1]
        d0 = v[i, 0] - v[j, 0]
        d1 = v[i, 1] - v[j, 1]
        d2 = v[i, 2] - v[j, 2]
        q = d0 * d0 + d1 * d1 + d2 * d2
        if q > g2:
            g2 = q
    if is_window:
        zw = 0.5 * Z
        for i in range(x.shape[0]):
            reach = radius[i] + rod_r + skin
            y = x[i, 1]
            if y < reach:
                q = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
                if q > g2:
                    g2 = q
            if Y - y < reach:
                q = (v[i, 0] - U) * (v[i, 0] - U) + v[i, 1] * v[i, 1]
                if q > g2:
                    g2 = q
            if zw - abs(x[i, 2]) < radius[i] + skin:
                q = v[i, 2] * v[i, 2]
                if q > g2:
                    g2 = q
    return math.sqrt(g2)


@njit(cache=True, error_model="numpy")
def _pair_table(pairs, npairs, N, start, index):
    """Sphere -> pair incidence of the Verlet list in CSR form (in place): the pairs of sphere i are
    index[start[i]:start[i + 1]]. start (N + 1,) int64, index (>= 2 npairs,) int64."""
    for i in range(N + 1):
        start[i] = 0
    for k in range(npairs):
        start[pairs[k, 0] + 1] += 1
        start[pairs[k, 1] + 1] += 1
    for i in range(N):
        start[i + 1] += start[i]
    fill = start[:N].copy()
    for k in range(npairs):
        for q in (pairs[k, 0], pairs[k, 1]):
            index[fill[q]] = k
            fill[q] += 1


@njit(cache=True, error_model="numpy")
def _pair_g2(v, i, j):
    """|v_i - v_j|^2 [m^2/s^2], the pair term of approach_bound."""
    d0 = v[i, 0] - v[j, 0]
    d1 = v[i, 1] - v[j, 1]
    d2 = v[i, 2] - v[j, 2]
    return d0 * d0 + d1 * d1 + d2 * d2


@njit(cache=True, error_model="numpy")
def _all_pair_g2(v, pairs, npairs, pg2):
    """Fill pg2[k] = |v_i - v_j|^2 for every listed pair; return (max, index of the max) (0, -1 if none)."""
    g2 = 0.0
    kmax = -1
    for k in range(npairs):
        q = _pair_g2(v, pairs[k, 0], pairs[k, 1])
        pg2[k] = q
        if q > g2:
            g2 = q
            kmax = k
    return g2, kmax


@njit(cache=True, error_model="numpy")
def _pair_g2_le(x, v, i, j, Ly, Ule):
    """|v_i - v_j'|^2 [m^2/s^2] with j' the image of j nearest to i in a Lees-Edwards box (the image above moves
    at +Ule = gamma Ly along x)."""
    d0 = v[i, 0] - v[j, 0]
    d = x[i, 1] - x[j, 1]
    if d > 0.5 * Ly:
        d0 -= Ule
    elif d < -0.5 * Ly:
        d0 += Ule
    d1 = v[i, 1] - v[j, 1]
    d2 = v[i, 2] - v[j, 2]
    return d0 * d0 + d1 * d1 + d2 * d2


@njit(cache=True, error_model="numpy")
def _all_pair_g2_le(x, v, pairs, npairs, pg2, Ly, Ule):
    """_all_pair_g2 in a Lees-Edwards box."""
    g2 = 0.0
    kmax = -1
    for k in range(npairs):
        q = _pair_g2_le(x, v, pairs[k, 0], pairs[k, 1], Ly, Ule)
        pg2[k] = q
        if q > g2:
            g2 = q
            kmax = k
    return g2, kmax


@njit(cache=True, error_model="numpy")
def _le_wrap(i, x, v, disp, y0, lo, L, off, Ule, tau):
    """Lees-Edwards wrap of sphere i across y (y in [lo_y, lo_y + Ly)): leaving through the top it re-enters at the
    bottom as the image below, x shifted by -off [m] and v_x by -Ule [m/s] (its velocity relative to the shear
    flow is unchanged); y0 and disp_x move with it so that the list-validity remainder stays continuous."""
    if x[i, 1] >= lo[1] + L[1]:
        k = 1.0
    elif x[i, 1] < lo[1]:
        k = -1.0
    else:
        return
    x[i, 1] -= k * L[1]
    x[i, 0] -= k * off
    v[i, 0] -= k * Ule
    y0[i] -= k * L[1]
    disp[i, 0] -= k * Ule * tau
    if x[i, 0] >= lo[0] + L[0]:
        x[i, 0] -= L[0]
    elif x[i, 0] < lo[0]:
        x[i, 0] += L[0]


@njit(cache=True, error_model="numpy")
def _shift(i, c0, c1, c2, x, disp, lo, L, px, py, pz):
    """Move sphere i by (c0, c1, c2) [m] (position and list displacement), wrapping periodic axes."""
    x[i, 0] += c0
    x[i, 1] += c1
    x[i, 2] += c2
    disp[i, 0] += c0
    disp[i, 1] += c1
    disp[i, 2] += c2
    if px:
        if x[i, 0] >= lo[0] + L[0]:
            x[i, 0] -= L[0]
        elif x[i, 0] < lo[0]:
            x[i, 0] += L[0]
    if py:
        if x[i, 1] >= lo[1] + L[1]:
            x[i, 1] -= L[1]
        elif x[i, 1] < lo[1]:
            x[i, 1] += L[1]
    if pz:
        if x[i, 2] >= lo[2] + L[2]:
            x[i, 2] -= L[2]
        elif x[i, 2] < lo[2]:
            x[i, 2] += L[2]


@njit(cache=True, error_model="numpy")
def _remainder(i, disp, y0, ux_ref, tau):
    """|disp_i - (ux_ref y0_i tau, 0, 0)| [m] for one sphere (see _max_remainder)."""
    ex = disp[i, 0] - ux_ref * y0[i] * tau
    return math.sqrt(ex * ex + disp[i, 1] * disp[i, 1] + disp[i, 2] * disp[i, 2])


@njit(cache=True, error_model="numpy")
def _max_remainder(disp, y0, ux_ref, tau):
    """max_i |disp_i - (ux_ref y0_i tau, 0, 0)| [m]: displacement since the build less the reference shear."""
    e2max = 0.0
    for i in range(disp.shape[0]):
        ex = disp[i, 0] - ux_ref * y0[i] * tau
        e2 = ex * ex + disp[i, 1] * disp[i, 1] + disp[i, 2] * disp[i, 2]
        if e2 > e2max:
            e2max = e2
    return math.sqrt(e2max)


@njit(cache=True, error_model="numpy")
def _flight_fix(tally, q, o0, o1, o2, v, x, mass, s, gam):
    """Move the last s [s] of sphere q's kinetic integral from its old velocity (o0, o1, o2) to its new one: the
    event-driven trajectory after a backtracked impact (before the position correction is applied)."""
    m = mass[q]
    y = x[q, 1]
    add_flight(tally, -1.0, m, o0, o1, o2, y, s, gam)
    add_flight(tally, 1.0, m, v[q, 0], v[q, 1], v[q, 2], y + (v[q, 1] - o1) * s, s, gam)


@njit(cache=True, error_model="numpy")
def _wall_hit(i, v, disp, y0, ux_ref, tau, emax, vmax, hit, hits, nhit):
    """Bookkeeping after sphere i hit a boundary: the list remainder, the speed bound and the hit list (for the
    next step's pair bound) take its new state. Returns (emax, vmax, nhit)."""
    emax = max(emax, _remainder(i, disp, y0, ux_ref, tau))
    s2 = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
    if s2 > vmax * vmax:
        vmax = math.sqrt(s2)
    if not hit[i]:
        hit[i] = True
        hits[nhit] = i
        nhit += 1
    return emax, vmax, nhit


@njit(cache=True, error_model="numpy")
def _gravity_at(tab, s):
    """g [m/s^2] at time s [s] of the table tab (M, 4) of rows (t, gx, gy, gz): piecewise linear between knots,
    constant outside (binary search)."""
    M = tab.shape[0]
    if M == 1 or s <= tab[0, 0]:
        return tab[0, 1], tab[0, 2], tab[0, 3]
    if s >= tab[M - 1, 0]:
        return tab[M - 1, 1], tab[M - 1, 2], tab[M - 1, 3]
    lo = 0
    hi = M - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if tab[mid, 0] <= s:
            lo = mid
        else:
            hi = mid
    f = (s - tab[lo, 0]) / (tab[hi, 0] - tab[lo, 0])
    return (tab[lo, 1] + f * (tab[hi, 1] - tab[lo, 1]), tab[lo, 2] + f * (tab[hi, 2] - tab[lo, 2]),
            tab[lo, 3] + f * (tab[hi, 3] - tab[lo, 3]))


@njit(cache=True, error_model="numpy")
def _gravity_step(tab, t, dt):
    """One step's gravity: dt [s] capped at the next knot after t (one linear piece per step), and g at t + dt/3
    (for the position) and at t + dt/2 (for the velocity). With g linear over the step these give the exact double
    and single time integrals: x += v dt + g(t + dt/3) dt^2/2, v += g(t + dt/2) dt. Returns (dt, 6 components)."""
    M = tab.shape[0]
    if M > 1 and t < tab[M - 1, 0]:
        lo = 0
        hi = M - 1
        if t < tab[0, 0]:
            hi = 0
        else:
            while hi - lo > 1:
                mid = (lo + hi) // 2
                if tab[mid, 0] <= t:
                    lo = mid
                else:
                    hi = mid
        # a knot within 1e-6 dt ahead counts as passed (t lands a round-off short of the knot after a capped step)
        if tab[hi, 0] - t > 1e-6 * dt and t + dt > tab[hi, 0]:
            dt = tab[hi, 0] - t
    px, py, pz = _gravity_at(tab, t + dt / 3.0)
    gx, gy, gz = _gravity_at(tab, t + 0.5 * dt)
    return dt, px, py, pz, gx, gy, gz


@njit(cache=True, nogil=True, error_model="numpy")   # nogil: the adapter's VTK writer thread runs meanwhile
def advance(x, v, w, radius, mass, inertia, species, lo, L, periodic, is_window, Y, Z, rod_r, p_s, x0_s, p_c,
            x0_c, U, pair_tab, wall_tab, gravity, t, t_stop, tol, r_small, skin, disp, y0, pairs, npairs, vmax,
            overlap_fail, collapse_rate, speed_limit, max_steps, backtrack, thermal, stats, tally, le, track, par=0):
    """Advance the system in place from time t to t_stop [s] (or until a failure or max_steps steps).

    lo, L (3,) [m] and periodic (3,) int64 describe the domain (grid.py); for the window (is_window = 1) also
    Y, Z [m], rod_r [m], pitches p_s, p_c [m], phases x0_s, x0_c [m] (chain axis at x0_c + U t), U [m/s].
    disp (N, 3) [m] is the displacement since the last list build, y0 (N,) [m] the y at the build; pairs/npairs the
    Verlet list; vmax [m/s] an upper bound of the current speeds; overlap_fail [-] the largest allowed overlap / smaller radius;
    collapse_rate [collisions per sphere per step]; speed_limit [m/s]; backtrack (1/0): resolve impacts as at
    first touch (see walls.py) or at the detected overlap. thermal (thermal.N_THERMAL,): the walls y = 0 and y = Y
    of the temperature-gradient box when thermal[TH_ON] != 0 (is_window = 0; thermal.py), else unused.
    stats (N_STATS,) and tally (tally.N_TALLY,), the impact
    tally of tally.py, are accumulated. le: None for the window; for a box (Lees-Edwards) the array
    (gamma [1/s], unused): the images above/below move at +-gamma Ly along x, shifted by gamma Ly t (mod Lx), and
    the kinetic stress integral is accumulated (gamma = 0: a plain periodic box). Code under `le is not None` is
    compiled out of the window's kernel (numba prunes the branch on the argument's type).
    track: None, or the race track's arrays (tp, stationary xy, bin start, bin rods) of track.Track.kernel_arrays
    (is_window = 0, U = 0 here: the chain speed is tp's; the plain displacement criterion of the list holds);
    its wall pass is compiled out of the other kernels likewise.
    par (1/0): do the flight, the overlap search of the pair loop and (track) the wall bound and the search for
    spheres touching a boundary as parallel read-only passes (parallel.py, numba threads; not for a Lees-Edwards box); the impacts stay serial, in
    the same order, so the trajectory is the serial one bit for bit for any thread count.
    Returns (t, vmax, pairs, npairs, status, culprit index, culprit value).
    """
    N = x.shape[0]
    px = periodic[0] != 0
    py = periodic[1] != 0
    pz = periodic[2] != 0
    hi0 = lo[0] + L[0]
    hi1 = lo[1] + L[1]
    hi2 = lo[2] + L[2]
    Uabs = abs(U)
    # gravity (M, 4): rows (t [s], gx, gy, gz [m/s^2]) evaluated per step (_gravity_step); the bounds use its
    # largest |g| (a piecewise-linear g peaks at a knot)
    lim2 = speed_limit * speed_limit
    gnorm = 0.0
    for q in range(gravity.shape[0]):
        gnorm = max(gnorm, math.sqrt(gravity[q, 1] ** 2 + gravity[q, 2] ** 2 + gravity[q, 3] ** 2))
    g_varies = gravity.shape[0] > 1
    gx = gpx = gravity[0, 1]     # a one-knot table is a constant: no per-step evaluation
    gy = gpy = gravity[0, 2]
    gz = gpz = gravity[0, 3]
    steps = 0
    th_on = thermal[TH_ON] != 0.0
    walls_on = is_window or th_on   # the wall term of approach_bound: the thermal box passes Z = inf, rod_r = 0
    # List validity. At the build every unlisted pair was >= r_i + r_j + skin apart. Split each displacement
    # since the build into the reference shear U y0 tau / Y (along x) plus a remainder e; the reference part
    # moves two spheres apart by at most lam = |U| tau / Y times their separation, so no unlisted pair can
    # touch while 2 max|e| + lam (2 r_max + skin) < skin. In shear flow this allows ~1.6x longer list lifetimes
    # than max|disp| < skin/2 (the rule for U = 0).
    rmax = 0.0
    for i in range(N):
        if radius[i] > rmax:
            rmax = radius[i]
    shear = Uabs / Y if is_window else 0.0
    ux_ref = U / Y if is_window else 0.0
    gam = 0.0    # imposed shear rate of a box [1/s] (reference flow gam y; kinetic integral, Lees-Edwards images)
    Ule = 0.0    # velocity of the image above [m/s]
    Ly = L[1]
    if le is not None:
        gam = le[0]
        Ule = gam * Ly
        Uabs = abs(Ule)
        shear = abs(gam)
        ux_ref = gam
    span = 2.0 * rmax + skin
    tau = stats[S_TAU]
    emax = _max_remainder(disp, y0, ux_ref, tau)
    # The pair term of approach_bound is kept up to date instead of recomputed each step (same value, bit for
    # bit): a pair's |v_i - v_j|^2 (pg2) only changes when one of its spheres collides (without gravity, which
    # adds g dt to every v and so changes the round-off of every difference). The pairs of a collided sphere
    # come from a CSR table; the wall term (a cheap pass over the spheres) is still computed each step.
    pg2 = np.empty(pairs.shape[0])
    pstart = np.empty(N + 1, np.int64)
    pindex = np.empty(2 * pairs.shape[0], np.int64)
    hit = np.zeros(N, np.bool_)
    hits = np.empty(N, np.int64)
    nhit = 0
    _pair_table(pairs, npairs, N, pstart, pindex)
    if le is not None:
        pair_g2, kmax = _all_pair_g2_le(x, v, pairs, npairs, pg2, Ly, Ule)
    else:
        pair_g2, kmax = _all_pair_g2(v, pairs, npairs, pg2)
    use_par = par != 0 and le is None
    cand = np.zeros(pairs.shape[0] if use_par else 0, np.uint8)   # pairs overlapping after the flight
    near = np.zeros(N if use_par else 0, np.uint8)                 # spheres past the wall pre-filter
    cv2 = np.zeros(_par.NCHUNK)
    ce2 = np.zeros(_par.NCHUNK)
    cbad = np.zeros(_par.NCHUNK, np.int64)
    while t < t_stop and steps < max_steps:
        # = approach_bound(x, v, radius, pairs, npairs, ...); npairs = 0 gives its wall term alone
        if track is not None:
            if use_par:
                gmax = max(math.sqrt(pair_g2), _par.track_bound(x, v, radius, track[0], skin, cv2))
            else:
                gmax = max(math.sqrt(pair_g2), track_bound(x, v, radius, track[0], skin))
        else:
            gmax = max(math.sqrt(pair_g2), approach_bound(x, v, radius, pairs, 0, walls_on, Y, Z, rod_r, U, skin))
        dt = t_stop - t
        if gmax > 0.0 and tol * r_small / gmax < dt:
            dt = tol * r_small / gmax
        # no sphere may cross more than half the skin in one step (walls are checked for spheres within skin)
        if vmax > 0.0 and (vmax * dt + gnorm * dt * dt) > 0.5 * skin:
            dt = 0.5 * skin / (vmax + math.sqrt(gnorm * 0.5 * skin))
        # rebuild now if the list might not survive this step (worst-case growth of e: (vmax + |U|) dt)
        grow = (vmax + Uabs) * dt + gnorm * dt * dt
        if 2.0 * (emax + grow) + shear * (tau + dt) * span >= skin:
            pairs, npairs = build_pairs(x, radius, lo, L, periodic, skin, pairs,
                                        (Ule * t) % L[0] if le is not None else 0.0)
            for i in range(N):
                disp[i, 0] = 0.0
                disp[i, 1] = 0.0
                disp[i, 2] = 0.0
                y0[i] = x[i, 1]
            tau = 0.0
            emax = 0.0
            stats[S_REBUILDS] += 1.0
            if pg2.shape[0] < pairs.shape[0]:   # build_pairs grew the list
                pg2 = np.empty(pairs.shape[0])
                pindex = np.empty(2 * pairs.shape[0], np.int64)
                if use_par:
                    cand = np.zeros(pairs.shape[0], np.uint8)
            _pair_table(pairs, npairs, N, pstart, pindex)
            if le is not None:
                pair_g2, kmax = _all_pair_g2_le(x, v, pairs, npairs, pg2, Ly, Ule)
            else:
                pair_g2, kmax = _all_pair_g2(v, pairs, npairs, pg2)
            if track is not None:
                if use_par:
                    gmax = max(math.sqrt(pair_g2), _par.track_bound(x, v, radius, track[0], skin, cv2))
                else:
                    gmax = max(math.sqrt(pair_g2), track_bound(x, v, radius, track[0], skin))
            else:
                gmax = max(math.sqrt(pair_g2), approach_bound(x, v, radius, pairs, 0, walls_on, Y, Z, rod_r, U,
                                                              skin))
            dt = t_stop - t
            if gmax > 0.0 and tol * r_small / gmax < dt:
                dt = tol * r_small / gmax
            while 2.0 * ((vmax + Uabs) * dt + gnorm * dt * dt) + shear * dt * span > 0.5 * skin:
                dt *= 0.5
        if g_varies:
            dt, gpx, gpy, gpz, gx, gy, gz = _gravity_step(gravity, t, dt)
        tau += dt
        off = (Ule * (t + dt)) % L[0] if le is not None else 0.0   # image shift at the end of this step [m]
        # ballistic flight; track the largest speed (for the next dt) and displacement (for the list)
        v2max = 0.0
        e2max = 0.0
        hdt2 = 0.5 * dt * dt
        if le is not None:      # the box's kinetic stress integral (gravity left out)
            for i in range(N):
                add_flight(tally, 1.0, mass[i], v[i, 0], v[i, 1], v[i, 2], x[i, 1] + v[i, 1] * dt, dt, gam)
        if use_par:
            _par.flight(x, v, disp, y0, dt, gpx, gpy, gpz, gx, gy, gz, lo, L, px, py, pz, lim2, ux_ref, tau, cv2, ce2,
                        cbad)
            for c in range(_par.NCHUNK):
                if cbad[c] >= 0:   # the serial loop's failure at the same sphere (the later spheres moved too)
                    i = cbad[c]
                    s2 = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
                    if s2 != s2:
                        return t, vmax, pairs, npairs, FAIL_NONFINITE, i, s2
                    return t, vmax, pairs, npairs, FAIL_SPEED, i, math.sqrt(s2)
                if cv2[c] > v2max:
                    v2max = cv2[c]
                if ce2[c] > e2max:
                    e2max = ce2[c]
        for i in range(N if not use_par else 0):
            x[i, 0] += v[i, 0] * dt + gpx * hdt2
            x[i, 1] += v[i, 1] * dt + gpy * hdt2
            x[i, 2] += v[i, 2] * dt + gpz * hdt2
            disp[i, 0] += v[i, 0] * dt + gpx * hdt2
            disp[i, 1] += v[i, 1] * dt + gpy * hdt2
            disp[i, 2] += v[i, 2] * dt + gpz * hdt2
            v[i, 0] += gx * dt
            v[i, 1] += gy * dt
            v[i, 2] += gz * dt
            if le is not None:
                _le_wrap(i, x, v, disp, y0, lo, L, off, Ule, tau)
            if px:
                if x[i, 0] >= hi0:
                    x[i, 0] -= L[0]
                elif x[i, 0] < lo[0]:
                    x[i, 0] += L[0]
            if py:
                if x[i, 1] >= hi1:
                    x[i, 1] -= L[1]
                elif x[i, 1] < lo[1]:
                    x[i, 1] += L[1]
            if pz:
                if x[i, 2] >= hi2:
                    x[i, 2] -= L[2]
                elif x[i, 2] < lo[2]:
                    x[i, 2] += L[2]
            s2 = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
            if not (s2 <= lim2):  # also catches NaN
                if s2 != s2:
                    return t, vmax, pairs, npairs, FAIL_NONFINITE, i, s2
                return t, vmax, pairs, npairs, FAIL_SPEED, i, math.sqrt(s2)
            if s2 > v2max:
                v2max = s2
            ex = disp[i, 0] - ux_ref * y0[i] * tau
            e2 = ex * ex + disp[i, 1] * disp[i, 1] + disp[i, 2] * disp[i, 2]
            if e2 > e2max:
                e2max = e2
        t += dt
        steps += 1
        vmax = math.sqrt(v2max)
        emax = math.sqrt(e2max)
        stats[S_TAU] = tau
        ncoll = 0
        # sphere-sphere impacts: overlapping and approaching pairs of the list
        if use_par:
            # only overlapping pairs can collide; a later pair whose sphere an impact moves (_shift) is flagged
            # there, so each pair is tested in the same order and state as without the pre-pass
            _par.flag_overlaps(x, radius, pairs, npairs, L, px, py, pz, cand)
        for k in range(npairs):
            if use_par:
                if cand[k] == 0:
                    continue
                cand[k] = 0
            i = pairs[k, 0]
            j = pairs[k, 1]
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            cu = 0.0            # Lees-Edwards: x-velocity of j's image nearest to i, relative to j [m/s]
            if le is not None:
                if d1 > 0.5 * Ly:
                    d1 -= Ly
                    d0 -= off
                    if d0 < -0.5 * L[0]:    # d0 in (-2 Lx, Lx): one period back first
                        d0 += L[0]
                    cu = Ule
                elif d1 < -0.5 * Ly:
                    d1 += Ly
                    d0 += off
                    if d0 > 0.5 * L[0]:
                        d0 -= L[0]
                    cu = -Ule
            if px:
                d0 = min_image(d0, L[0], True)
            if py:
                d1 = min_image(d1, L[1], True)
            if pz:
                d2 = min_image(d2, L[2], True)
            rs = radius[i] + radius[j]
            dd = d0 * d0 + d1 * d1 + d2 * d2
            if dd >= rs * rs:
                continue
            u0 = v[i, 0] - v[j, 0] - cu
            u1 = v[i, 1] - v[j, 1]
            u2 = v[i, 2] - v[j, 2]
            b = u0 * d0 + u1 * d1 + u2 * d2
            if b >= 0.0:                 # not approaching
                continue
            dist = math.sqrt(dd)
            rmin = radius[i] if radius[i] < radius[j] else radius[j]
            ov = (rs - dist) / rmin
            # time s since touch: |d - u s| = r_i + r_j (ballistic flight traced back)
            a = u0 * u0 + u1 * u1 + u2 * u2
            # positive root of a s^2 - 2 b s + c = 0 (c < 0, b < 0), in the form free of cancellation
            s_back = (dd - rs * rs) / (b - math.sqrt(max(b * b - a * (dd - rs * rs), 0.0)))
            if s_back > dt:              # touched before this step: a persistent (multi-body) contact
                s_back = 0.0
                stats[S_PERSIST] += 1.0
            elif not backtrack:
                s_back = 0.0
            else:                        # normal at touch
                d0 -= u0 * s_back
                d1 -= u1 * s_back
                d2 -= u2 * s_back
                dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            si = species[i]
            sj = species[j]
            if le is not None:
                v[j, 0] += cu   # j as its image: the impact sees the true relative velocity
            vi0 = v[i, 0]
            vi1 = v[i, 1]
            vi2 = v[i, 2]
            vj0 = v[j, 0]
            vj1 = v[j, 1]
            vj2 = v[j, 2]
            sl, J0, J1, J2, gn, tx, ty, tz, gt, dE = collide_pair_full(
                i, j, d0 / dist, d1 / dist, d2 / dist, dist, v, w, radius, mass, inertia,
                pair_tab[si, sj, 0], pair_tab[si, sj, 1], pair_tab[si, sj, 2])
            record(tally, si + sj, gn, tx, ty, tz, gt, dE)
            add_virial(tally, d0, d1, d2, J0, J1, J2)
            if le is not None:
                v[j, 0] -= cu
                vj0 -= cu
            if s_back > 0.0:
                if le is not None:
                    # the kinetic integral of the last s_back was taken at the old velocities: redo it
                    _flight_fix(tally, i, vi0, vi1, vi2, v, x, mass, s_back, gam)
                    _flight_fix(tally, j, vj0, vj1, vj2, v, x, mass, s_back, gam)
                # event-driven position: both spheres left the touch point with their new velocities
                _shift(i, (v[i, 0] - vi0) * s_back, (v[i, 1] - vi1) * s_back, (v[i, 2] - vi2) * s_back, x, disp,
                       lo, L, px, py and le is None, pz)
                _shift(j, (v[j, 0] - vj0) * s_back, (v[j, 1] - vj1) * s_back, (v[j, 2] - vj2) * s_back, x, disp,
                       lo, L, px, py and le is None, pz)
                if le is not None:
                    _le_wrap(i, x, v, disp, y0, lo, L, off, Ule, tau)
                    _le_wrap(j, x, v, disp, y0, lo, L, off, Ule, tau)
                if use_par:        # moved spheres: their later pairs must be tested again
                    for q in (i, j):
                        for m in range(pstart[q], pstart[q + 1]):
                            if pindex[m] > k:
                                cand[pindex[m]] = 1
                emax = max(emax, _remainder(i, disp, y0, ux_ref, tau), _remainder(j, disp, y0, ux_ref, tau))
            stats[S_PP] += 1.0
            stats[S_SLIDING] += sl
            stats[S_OVL_SUM] += ov
            if ov > stats[S_OVL_MAX]:
                stats[S_OVL_MAX] = ov
            if ov > overlap_fail:
                return t, vmax, pairs, npairs, FAIL_OVERLAP, i, ov
            ncoll += 1
            for q in (i, j):
                if not hit[q]:
                    hit[q] = True
                    hits[nhit] = q
                    nhit += 1
            # the new speeds enter the bound for the next step's dt
            for q in (i, j):
                s2 = v[q, 0] * v[q, 0] + v[q, 1] * v[q, 1] + v[q, 2] * v[q, 2]
                if s2 > vmax * vmax:
                    vmax = math.sqrt(s2)
        if is_window:
            x0c = (x0_c + U * t) % p_c
            zw = 0.5 * Z
            for i in range(N):
                # cheap pre-filter: most spheres are far from every boundary
                ri = radius[i]
                yi = x[i, 1]
                zi = x[i, 2]
                if yi > ri + rod_r and Y - yi > ri + rod_r and zw - zi > ri and zi + zw > ri:
                    continue
                before = stats[S_WALL]
                if window_walls(i, x, v, w, disp, radius, mass, inertia, species, Y, Z, rod_r, p_s, x0_s, p_c,
                                x0c, U, wall_tab, stats, dt, backtrack, L[0], tally) < 0:
                    return t, vmax, pairs, npairs, FAIL_ESCAPE, i, x[i, 1]
                if stats[S_WALL] > before:
                    ncoll += 1
                    emax, vmax, nhit = _wall_hit(i, v, disp, y0, ux_ref, tau, emax, vmax, hit, hits, nhit)
            if stats[S_OVL_MAX] > overlap_fail:
                return t, vmax, pairs, npairs, FAIL_OVERLAP, -1, stats[S_OVL_MAX]
        elif track is not None:
            tp = track[0]
            t_ls = tp[0]
            t_in = tp[1] + tp[4]
            t_out = tp[2] - tp[4]
            t_zw = 0.5 * tp[3]
            if use_par:   # the spheres touching a boundary, found in parallel (a wall impact moves only its sphere)
                _par.track_touch(x, radius, tp, track[1], track[2], track[3], t, near)
            for i in range(N):
                if use_par and near[i] == 0:   # track_walls would change nothing
                    continue
                # cheap pre-filter on the distance from the spine (most spheres are far from every boundary)
                ri = radius[i]
                qx = min(max(x[i, 0], 0.0), t_ls)
                d0 = x[i, 0] - qx
                rho = math.sqrt(d0 * d0 + x[i, 1] * x[i, 1])
                zi = x[i, 2]
                if rho - t_in > ri and t_out - rho > ri and t_zw - zi > ri and zi + t_zw > ri:
                    continue
                before = stats[S_WALL]
                if track_walls(i, x, v, w, disp, radius, mass, inertia, species, tp, track[1], track[2], track[3],
                               t, wall_tab, stats, dt, backtrack, tally) < 0:
                    return t, vmax, pairs, npairs, FAIL_ESCAPE, i, rho
                if stats[S_WALL] > before:
                    ncoll += 1
                    emax, vmax, nhit = _wall_hit(i, v, disp, y0, ux_ref, tau, emax, vmax, hit, hits, nhit)
            if stats[S_OVL_MAX] > overlap_fail:
                return t, vmax, pairs, npairs, FAIL_OVERLAP, -1, stats[S_OVL_MAX]
        elif th_on:
            for i in range(N):
                if x[i, 1] > radius[i] and Y - x[i, 1] > radius[i]:
                    continue
                before = stats[S_WALL]
                if thermal_walls(i, x, v, w, disp, radius, mass, inertia, species, Y, wall_tab, thermal, stats, dt,
                                 backtrack, L[0], L[2], tally) < 0:
                    return t, vmax, pairs, npairs, FAIL_ESCAPE, i, x[i, 1]
                if stats[S_WALL] > before:
                    ncoll += 1
                    emax, vmax, nhit = _wall_hit(i, v, disp, y0, ux_ref, tau, emax, vmax, hit, hits, nhit)
            if stats[S_OVL_MAX] > overlap_fail:
                return t, vmax, pairs, npairs, FAIL_OVERLAP, -1, stats[S_OVL_MAX]
        # pair term of the next step's bound: only the pairs of spheres whose velocity changed
        if gnorm > 0.0 and le is None:
            pair_g2, kmax = _all_pair_g2(v, pairs, npairs, pg2)
            for h in range(nhit):
                hit[hits[h]] = False
        else:
            rescan = False
            for h in range(nhit):
                q = hits[h]
                hit[q] = False
                for m in range(pstart[q], pstart[q + 1]):
                    k = pindex[m]
                    if le is not None:
                        g2k = _pair_g2_le(x, v, pairs[k, 0], pairs[k, 1], Ly, Ule)
                    else:
                        g2k = _pair_g2(v, pairs[k, 0], pairs[k, 1])
                    if k == kmax and g2k < pg2[k]:
                        rescan = True            # the maximum itself went down
                    pg2[k] = g2k
                    if g2k > pair_g2:
                        pair_g2 = g2k
                        kmax = k
            if rescan:
                pair_g2 = 0.0
                kmax = -1
                for k in range(npairs):
                    if pg2[k] > pair_g2:
                        pair_g2 = pg2[k]
                        kmax = k
        nhit = 0
        stats[S_STEPS] += 1.0
        stats[S_BLK_COLL] += ncoll
        stats[S_BLK_STEPS] += 1.0
        if stats[S_BLK_STEPS] >= _COLLAPSE_BLOCK:
            rate = stats[S_BLK_COLL] / (N * stats[S_BLK_STEPS])
            if rate > collapse_rate:
                return t, vmax, pairs, npairs, FAIL_COLLAPSE, -1, rate
            stats[S_BLK_COLL] = 0.0
            stats[S_BLK_STEPS] = 0.0
    return t, vmax, pairs, npairs, OK, -1, 0.0


# ----------------------------------------------------------------------------------------------------------
# Python API


@dataclass(frozen=True)
class Window:
    """The periodic window of the shear cell (contracts.md): x in [0, Lx) periodic, y in [0, Y], |z| <= Z/2.

    All lengths [m], U [m/s]. Rods of diameter d: stationary at y = 0, x = stationary_x0 + k stationary_pitch;
    chain at y = Y, x = chain_x0 + k chain_pitch + U t. Lx must be a whole multiple of both pitches.
    """
    Lx: float
    Y: float
    Z: float
    d: float
    U: float
    chain_pitch: float
    stationary_pitch: float
    chain_x0: float = None
    stationary_x0: float = None
    #: False: no side walls, z periodic with period Z (the z-averaged theory's "no side walls" limit)
    side_walls: bool = True

    def __post_init__(self):
        for name in ("Lx", "Y", "Z", "d", "chain_pitch", "stationary_pitch"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val > 0):
                raise ValueError(f"Window.{name} = {val!r}: must be a positive length in metres")
        for name in ("chain_pitch", "stationary_pitch"):
            n = self.Lx / getattr(self, name)
            if abs(n - round(n)) > 1e-6:
                raise ValueError(f"Window.Lx = {self.Lx} is not a whole multiple of Window.{name} = "
                                 f"{getattr(self, name)}: choose Lx = n * pitch")
            if getattr(self, name) < self.d * (1 - 1e-9):
                raise ValueError(f"Window.{name} = {getattr(self, name)} is below the rod diameter d = {self.d}: "
                                 "rods would overlap")
        if self.chain_x0 is None:
            object.__setattr__(self, "chain_x0", 0.5 * self.chain_pitch)
        if self.stationary_x0 is None:
            object.__setattr__(self, "stationary_x0", 0.5 * self.stationary_pitch)

    kind = "window"

    @property
    def lo(self):
        return np.array([0.0, 0.0, -0.5 * self.Z])

    @property
    def L(self):
        return np.array([self.Lx, self.Y, self.Z])

    @property
    def periodic(self):
        return np.array([1, 0, 0 if self.side_walls else 1], np.int64)


@dataclass(frozen=True)
class Box:
    """A fully periodic box [0, Lx) x [0, Ly) x [0, Lz) [m], no walls (homogeneous tests).

    shear_rate gamma [1/s] != 0 makes it a Lees-Edwards box (homogeneous simple shear u_x = gamma y): the periodic
    images above and below slide at +-gamma Ly along x, displaced by gamma Ly t (mod Lx); a sphere leaving through
    y = Ly re-enters at y = 0 with x - gamma Ly t and v_x - gamma Ly (its velocity relative to the flow kept).
    """
    Lx: float
    Ly: float
    Lz: float
    shear_rate: float = 0.0
    kind = "box"
    U = 0.0

    def __post_init__(self):
        for name in ("Lx", "Ly", "Lz"):
            val = getattr(self, name)
            if not (np.isfinite(val) and val > 0):
                raise ValueError(f"Box.{name} = {val!r}: must be a positive length in metres")
        if not np.isfinite(self.shear_rate):
            raise ValueError(f"Box.shear_rate = {self.shear_rate!r}: must be a finite rate in 1/s")

    @property
    def lo(self):
        return np.zeros(3)

    @property
    def L(self):
        return np.array([self.Lx, self.Ly, self.Lz])

    @property
    def periodic(self):
        return np.array([1, 1, 1], np.int64)


@dataclass
class Result:
    """Outcome of simulate(): final state (copies), status ('ok', 'interrupted' or a failure name), message, stats."""
    t: float
    x: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    status: str
    message: str
    stats: dict = field(default_factory=dict)
    #: cumulative impact tally (tally.N_TALLY,) at t (reference_dem.tally.unpack reads it)
    tally: np.ndarray = None

    @property
    def ok(self):
        return self.status == "ok"


def kinetic_energy(v, omega, mass, radius):
    """Total translational + rotational kinetic energy [J] of solid spheres; v, omega (N, 3), mass, radius (N,)."""
    inertia = 0.4 * mass * radius ** 2
    return 0.5 * float(np.sum(mass * np.sum(v * v, axis=1)) + np.sum(inertia * np.sum(omega * omega, axis=1)))


def _failure_message(status, culprit, value, knobs, persistent=0.0):
    tol = knobs["overlap_tolerance"]
    # above the default tolerance the steps themselves make overlaps deep and collisions per step frequent, which
    # looks like clustering; a smaller step does help then (Test II fails at 0.3, runs at 0.01)
    coarse = tol > OVERLAP_TOLERANCE * (1 + 1e-9)
    if status == FAIL_OVERLAP and persistent > 0.05 and coarse:
        limit = min(knobs["overlap_fail_factor"] * tol, knobs["overlap_limit"])
        return (f"overlap reached {value:.3g} of the smaller radius, past min(overlap_fail_factor x tolerance, "
                f"overlap_limit) = {limit:.3g} (sphere {culprit}), "
                f"with {100 * persistent:.0f} % of the sphere impacts between spheres already in contact, at "
                f"overlap_tolerance = {tol:g}, above the default {OVERLAP_TOLERANCE:g}: steps this long let spheres "
                "overlap deeply and meet again while still in contact",
                "overlap_tolerance", f"lower it, e.g. to the default {OVERLAP_TOLERANCE:g}: a smaller step does help "
                "here; if the run still fails at the default, the packing is clustering: raise e or lower the volume "
                "fraction of the case")
    if status == FAIL_OVERLAP and persistent > 0.05:
        return (f"overlap reached {value:.3g} of the smaller radius, past min(overlap_fail_factor x tolerance, "
                f"overlap_limit) = {min(knobs['overlap_fail_factor'] * tol, knobs['overlap_limit']):.3g} (sphere {culprit}), "
                f"with {100 * persistent:.0f} % of the sphere impacts between spheres already in contact: the "
                "packing is clustering (inelastic collapse) or jammed, not a time-step error",
                "overlap_tolerance", "it and overlap_fail_factor set the overlap limit; raising either only lets "
                "the overlaps grow further and lowering it does not cure clustering: raise e or lower the volume "
                "fraction of the case")
    if status == FAIL_OVERLAP:
        return (f"overlap reached {value:.3g} of the smaller radius, past min(overlap_fail_factor x tolerance, "
                f"overlap_limit) = {min(knobs['overlap_fail_factor'] * tol, knobs['overlap_limit']):.3g} (sphere {culprit})",
                "overlap_tolerance",
                "lower it so the time step shrinks, or raise overlap_fail_factor if the packing is jammed")
    if status == FAIL_ESCAPE:
        return (f"sphere {culprit} left the domain (centre at y = {value:.6g} m or beyond a side wall or inside "
                "a rod)", "overlap_tolerance", "lower it; an impact was missed")
    if status == FAIL_SPEED and knobs.get("at_start"):
        return (f"sphere {culprit} moves at {value:.3g} m/s from the start, above speed_limit = "
                f"{knobs['speed_limit']:.3g} m/s", "speed_limit", "raise it above the initial speeds")
    if status == FAIL_SPEED:
        return (f"sphere {culprit} reached {value:.3g} m/s, above speed_limit = {knobs['speed_limit']:.3g} m/s: "
                "kinetic energy grew without a source", "overlap_tolerance",
                "lower it; if the speed is physical raise speed_limit")
    if status == FAIL_COLLAPSE and coarse:
        return (f"inelastic collapse: {value:.3g} collisions per sphere per step over {_COLLAPSE_BLOCK} steps "
                f"(limit collapse_rate = {knobs['collapse_rate']:.3g}) at overlap_tolerance = {tol:g}, above the "
                f"default {OVERLAP_TOLERANCE:g}: collisions per step grow with the step", "overlap_tolerance",
                f"lower it, e.g. to the default {OVERLAP_TOLERANCE:g}; if the run still collapses there, raise e or "
                "lower the volume fraction, or raise collapse_rate to continue")
    if status == FAIL_COLLAPSE:
        return (f"inelastic collapse: {value:.3g} collisions per sphere per step over {_COLLAPSE_BLOCK} steps "
                f"(limit collapse_rate = {knobs['collapse_rate']:.3g})", "collapse_rate",
                "the packing is clustering into persistent contacts; raise e or lower the volume fraction, "
                "or raise collapse_rate to continue")
    if status == FAIL_NONFINITE:
        return (f"non-finite velocity of sphere {culprit}", "overlap_tolerance", "lower it; check the input state")
    if status == FAIL_ENERGY:
        return (f"kinetic energy rose by a relative {value:.3g} in a box without gravity or walls",
                "overlap_tolerance", "lower it; e and beta_0 must be <= 1")
    return ("unknown failure", "overlap_tolerance", "")


def _check_table(name, tab, shape):
    tab = np.ascontiguousarray(tab, dtype=np.float64)
    if tab.shape != shape:
        raise ValueError(f"{name} has shape {tab.shape}, expected {shape} (species x partner x (e, mu_f, beta_0))")
    e, mu, b0 = tab[..., 0], tab[..., 1], tab[..., 2]
    if np.any(~np.isfinite(tab)) or np.any(e < 0) or np.any(e > 1) or np.any(mu < 0) or np.any(np.abs(b0) > 1):
        raise ValueError(f"{name}: need 0 <= e <= 1, mu_f >= 0, -1 <= beta_0 <= 1; got {tab.tolist()}")
    return tab


def gravity_table(gravity):
    """The kernel's gravity table (M, 4) float64 of rows (t [s], gx, gy, gz [m/s^2]) from a constant (3,), a table
    (M, 4) (times strictly increasing; piecewise linear, constant outside) or an object with .times (M,) and .g
    (M, 3) (granseg.cases.gravity.GravityHistory)."""
    if hasattr(gravity, "times") and hasattr(gravity, "g"):
        tab = np.column_stack([np.asarray(gravity.times, float), np.asarray(gravity.g, float).reshape(-1, 3)])
    else:
        a = np.asarray(gravity, dtype=np.float64)
        if a.shape == (3,):
            tab = np.concatenate([[0.0], a])[None, :]
        elif a.ndim == 2 and a.shape[1] == 4 and len(a) > 0:
            tab = a
        else:
            raise ValueError(f"gravity has shape {a.shape}: give (3,) [m/s^2] or a table (M, 4) of rows t, gx, gy, gz")
    tab = np.ascontiguousarray(tab, dtype=np.float64)
    if not np.all(np.isfinite(tab)) or np.any(np.diff(tab[:, 0]) <= 0):
        raise ValueError("gravity table: finite values and strictly increasing times are required")
    return tab


def simulate(x, v, omega, radius, mass, species, geometry, pair_impact, wall_impact=None, t_end=0.0,
             output_times=(), callback=None, progress=None, t0=0.0, overlap_tolerance=OVERLAP_TOLERANCE, skin=1.0,
             gravity=(0.0, 0.0, 0.0), overlap_fail_factor=4.0, collapse_rate=0.3, speed_limit=None,
             max_chunk=None, max_steps=None, backtrack=True, overlap_limit=OVERLAP_LIMIT, stop=None,
             checkpoint=None, resume=None, tally=None, parallel=False):
    """Run the hard-sphere simulation from t0 to t_end [s].

    x, v, omega (N, 3) [m, m/s, rad/s] (copied, not modified); radius, mass (N,) [m, kg]; species (N,) int in
    [0, S). geometry: Window or Box. pair_impact (S, S, 3), wall_impact (S, 4, 3) (window only) of
    (e, mu_f, beta_0). overlap_tolerance: largest overlap per step as a fraction of the smallest radius (sets dt).
    skin: Verlet skin as a fraction of the smallest radius. gravity [m/s^2], off by default: a constant (3,), or a
    history (gravity_table: rows t [s], gx, gy, gz, piecewise linear; each step stays within one piece and is
    integrated exactly, x += v dt + g(t + dt/3) dt^2/2, v += g(t + dt/2) dt).
    overlap_fail_factor: fail when an overlap exceeds this multiple of the tolerance (healthy runs peak at 1-2x
    over t-dagger 250), capped at overlap_limit (default 0.1 of the smaller radius: beyond it the hard-sphere
    model no longer holds).
    collapse_rate: fail above this many collisions per sphere per step. speed_limit [m/s]: fail above it (default 20 max(U, v_rms0)).
    output_times [s]: callback(t, x, v, omega, stats) is called at each one (exactly at that time); a truthy
    return stops the run. progress(t, stats) is called after every chunk (at most max_chunk [s] of simulated
    time). backtrack: resolve each impact as at first touch, traced back along the ballistic flight, and move the
    spheres on as an event-driven simulation would (default; binary impacts then follow Walton's operator exactly
    at any tolerance); False resolves it at the detected overlap (line of centres at detection).
    stop(): polled before every chunk (and so after every output); a truthy return ends the run there with status
    "interrupted" (e.g. a flag set by a signal handler: the kernel itself cannot be interrupted). Polling changes
    nothing in the trajectory.
    checkpoint(t, kernel): called with the kernel's private state at each output time, just before `callback`: a
    dict of plain arrays (pairs (M, 2) int32, disp (N, 3) [m], y0 (N,) [m], vmax [m/s], stats (N_STATS,)) that,
    passed back as `resume` with the x, v, omega of the same time and t0 = t, continues the run bit for bit as
    if it had never stopped (the neighbour list and the speed bound decide the step, so they must be restored).
    The dict also holds the cumulative impact tally (tally.py) at that time.
    parallel: run the kernel's read-only passes on numba's threads (numba.set_num_threads sets how many); the
    trajectory is the serial one bit for bit (a Lees-Edwards box always runs serially).
    tally: the impact tally (tally.N_TALLY,) to start from (e.g. a continued run's last one; default zeros, or
    resume's). Result.tally holds the final cumulative tally.
    Returns a Result; a failure is reported in Result.status/message (never raised) with the state at the moment
    of failure.
    """
    x = np.array(x, dtype=np.float64, order="C", copy=True)
    v = np.array(v, dtype=np.float64, order="C", copy=True)
    w = np.array(omega, dtype=np.float64, order="C", copy=True)
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    mass = np.ascontiguousarray(mass, dtype=np.float64)
    species = np.ascontiguousarray(species, dtype=np.int64)
    N = x.shape[0]
    for name, arr, shape in (("x", x, (N, 3)), ("v", v, (N, 3)), ("omega", w, (N, 3)), ("radius", radius, (N,)),
                             ("mass", mass, (N,)), ("species", species, (N,))):
        if arr.shape != shape:
            raise ValueError(f"{name} has shape {arr.shape}, expected {shape}")
    if N == 0:
        raise ValueError("no spheres: x is empty")
    if np.any(radius <= 0) or np.any(mass <= 0):
        raise ValueError("radius and mass must be positive for every sphere")
    S = int(species.max()) + 1
    if species.min() < 0:
        raise ValueError("species indices must be >= 0")
    pair_tab = _check_table("pair_impact", pair_impact, (max(S, np.shape(pair_impact)[0]),) * 2 + (3,))
    S = pair_tab.shape[0]
    if not np.allclose(pair_tab, pair_tab.transpose(1, 0, 2)):
        raise ValueError("pair_impact must be symmetric: pair_impact[a, b] == pair_impact[b, a]")
    is_window = geometry.kind == "window"
    le = None
    if is_window:
        if wall_impact is None:
            raise ValueError("wall_impact (S, 4, 3) is required for a Window")
        wall_tab = _check_table("wall_impact", wall_impact, (S, 4, 3))
        Y, Z, rod_r = geometry.Y, geometry.Z, 0.5 * geometry.d
        if not geometry.side_walls:
            Z = math.inf  # side walls at infinity: the kernels never reach them; z wraps with period geometry.Z
        p_s, x0_s, p_c, x0_c, U = (geometry.stationary_pitch, geometry.stationary_x0, geometry.chain_pitch,
                                   geometry.chain_x0, geometry.U)
    else:
        wall_tab = np.zeros((S, 4, 3))
        # Lees-Edwards needs y periodic: the box only (the thermal box has walls in y and takes the window's kernel)
        le = np.array([float(geometry.shear_rate), 0.0]) if geometry.kind == "box" else None
        Y = Z = rod_r = 0.0
        p_s = p_c = 1.0
        x0_s = x0_c = U = 0.0
    track = None
    U_kern = U
    if geometry.kind == "track":
        # the track's own arrays; the window fields stay unused (is_window = 0) and the kernel's U is 0: the
        # list criterion is the plain displacement one (no mean shear along x on a closed loop)
        if wall_impact is None:
            raise ValueError("wall_impact (S, 4, 3) is required for a Track")
        wall_tab = _check_table("wall_impact", wall_impact, (S, 4, 3))
        track = geometry.kernel_arrays(float(np.max(radius)))
        U = geometry.U
        U_kern = 0.0
        Y, Z = geometry.Y, geometry.Z
    thermal = np.zeros(N_THERMAL)
    if geometry.kind == "thermal_box":
        # wall keys 0 (y = 0) and 1 (y = Ly); the kernel's window fields carry the gap (Y = Ly, no rods, Z = inf)
        if wall_impact is None:
            raise ValueError("wall_impact (S, 2, 3) is required for a ThermalBox (rows: wall y = 0, wall y = Ly)")
        wall_tab[:, :2] = _check_table("wall_impact", wall_impact, (S, 2, 3))
        Y, Z = geometry.Ly, math.inf
        thermal = geometry.parameters() if resume is None or "thermal" not in resume else \
            np.array(resume["thermal"], dtype=np.float64, copy=True).reshape(N_THERMAL)
    if not (0 < overlap_tolerance < 0.5):
        raise ValueError(f"overlap_tolerance = {overlap_tolerance}: must be in (0, 0.5), a fraction of the "
                         f"smallest radius (e.g. the default {OVERLAP_TOLERANCE:g})")
    if not (skin > 0):
        raise ValueError(f"skin = {skin}: must be > 0 (fraction of the smallest radius, e.g. 1.0)")
    lo, L, periodic = geometry.lo, geometry.L, geometry.periodic
    r_small = float(radius.min())
    skin_m = skin * r_small
    for a in range(3):
        if periodic[a] and L[a] <= 2 * (2 * radius.max() + skin_m):
            raise ValueError(f"periodic length along axis {'xyz'[a]} = {L[a]} m is below 2 (2 r_max + skin): "
                             "minimum-image pairs would be ambiguous; use a longer window/box")
    # wrap periodic coordinates; check the state starts inside the domain
    Ule = 0.0 if le is None else le[0] * L[1]
    if Ule:
        if L[1] < 3 * (2 * radius.max() + skin_m):
            raise ValueError(f"Lees-Edwards box: Ly = {L[1]} m is below 3 (2 r_max + skin): the sliding rows of the "
                             "cell list need 3 cells across y; use a taller box")
        k = np.floor((x[:, 1] - lo[1]) / L[1])      # into [0, Ly) as the Lees-Edwards image (x and v_x move too)
        x[:, 1] -= k * L[1]
        x[:, 0] -= k * ((Ule * t0) % L[0])
        v[:, 0] -= k * Ule
    for a in range(3):
        if periodic[a]:
            x[:, a] = lo[a] + np.mod(x[:, a] - lo[a], L[a])
        elif np.any(x[:, a] <= lo[a]) or np.any(x[:, a] >= lo[a] + L[a]):
            raise ValueError(f"initial positions: some centre lies outside the domain along {'xyz'[a]}")
    if track is not None:
        from .track import spine_np
        rho = spine_np(x, geometry.straight)
        bad = (rho - radius <= geometry.Rc) | (rho + radius >= geometry.Ro) | (np.abs(x[:, 2]) + radius > 0.5 * Z)
        if np.any(bad):
            raise ValueError(f"initial positions: sphere {int(np.flatnonzero(bad)[0])} is not inside the track's "
                             "channel (Rc + r < rho < Rc + Y - r, |z| + r <= Z/2)")
    gravity = gravity_table(gravity)
    speeds = np.sqrt(np.sum(v * v, axis=1))
    if speed_limit is None:
        vrms = float(np.sqrt(np.mean(speeds ** 2)))
        if thermal[TH_ON]:   # the walls emit at their temperature: the speed scale of the lighter species
            vrms = max(vrms, math.sqrt(3.0 * max(geometry.T_lo, geometry.T_hi) / float(mass.min())))
        speed_limit = 20.0 * max(abs(U), vrms, 1e-12) + 5.0 * float(np.max(np.linalg.norm(gravity[:, 1:], axis=1))) * max(t_end - t0, 0)
    if not 0 < overlap_limit:
        raise ValueError(f"overlap_limit must be > 0, got {overlap_limit}")
    overlap_fail = min(overlap_fail_factor * overlap_tolerance, overlap_limit)
    knobs = dict(overlap_tolerance=overlap_tolerance, overlap_fail_factor=overlap_fail_factor, overlap_limit=overlap_limit,
                 collapse_rate=collapse_rate, speed_limit=speed_limit)
    inertia = 0.4 * mass * radius ** 2
    if resume is None:
        disp = np.zeros((N, 3))
        y0 = x[:, 1].copy()
        pairs, npairs = build_pairs(x, radius, lo, L, periodic, skin_m, np.empty((8 * N, 2), np.int32),
                                    (Ule * t0) % L[0])
        stats = np.zeros(N_STATS)
        stats[S_REBUILDS] = 1.0
        tally0 = tally
        vmax = float(speeds.max())
    else:
        got = np.asarray(resume["pairs"], np.int32)
        npairs = len(got)
        pairs = np.empty((max(8 * N, npairs), 2), np.int32)
        pairs[:npairs] = got
        disp = np.array(resume["disp"], dtype=np.float64, order="C", copy=True).reshape(N, 3)
        y0 = np.array(resume["y0"], dtype=np.float64, copy=True).reshape(N)
        stats = np.array(resume["stats"], dtype=np.float64, copy=True).reshape(N_STATS)
        vmax = float(resume["vmax"])
        tally0 = resume["tally"] if "tally" in resume else tally
    tally = np.zeros(N_TALLY) if tally0 is None else np.array(tally0, dtype=np.float64, copy=True)
    if tally.shape != (N_TALLY,):
        raise ValueError(f"tally has shape {tally.shape}, expected ({N_TALLY},) (reference_dem.tally)")
    check_energy = geometry.kind == "box" and not np.any(gravity[:, 1:]) and not Ule   # shear feeds energy
    e0 = kinetic_energy(v, w, mass, radius)
    outs = sorted(float(o) for o in output_times if t0 <= o <= t_end)
    t = float(t0)
    status, culprit, value = OK, -1, 0.0
    wall0 = time.perf_counter()
    max_steps = int(max_steps) if max_steps is not None else 2 ** 62
    stopped = False
    interrupted = False
    # Load (or compile) the kernel before stepping: a call with max_steps = 0 only does the entry work and
    # leaves the state untouched. Its time is start-up (numba cache load, ~0.05-0.1 s), counted in wall_time_s
    # but kept out of the loop rates particle_steps_per_s and collisions_per_s.
    advance(x, v, w, radius, mass, inertia, species, lo, L, periodic, is_window, Y, Z, rod_r, p_s, x0_s, p_c, x0_c,
            U_kern, pair_tab, wall_tab, gravity, t, t, overlap_tolerance, r_small, skin_m, disp, y0, pairs, npairs, vmax,
            overlap_fail, collapse_rate, speed_limit, 0, 1 if backtrack else 0, thermal, stats, tally, le,
            track, 1 if parallel else 0)
    startup = time.perf_counter() - wall0
    stats0 = stats.copy()    # counts are cumulative over a resumed run; rates and dt_mean are this call's

    def stats_dict():
        st = stats
        ncol = st[S_PP] + st[S_WALL]
        steps_here = st[S_STEPS] - stats0[S_STEPS]
        ncol_here = ncol - stats0[S_PP] - stats0[S_WALL]
        wall = time.perf_counter() - wall0
        loop = wall - startup
        return dict(steps=int(st[S_STEPS]), collisions=int(ncol), collisions_pp=int(st[S_PP]),
                    collisions_wall=int(st[S_WALL]), sliding_pp=int(st[S_SLIDING]),
                    mean_overlap=float(st[S_OVL_SUM] / ncol) if ncol else 0.0, max_overlap=float(st[S_OVL_MAX]),
                    list_rebuilds=int(st[S_REBUILDS]), wall_time_s=wall, startup_s=startup,
                    persistent_contacts=int(st[S_PERSIST]),
                    particle_steps_per_s=float(steps_here * N / loop) if loop > 0 else 0.0,
                    collisions_per_s=float(ncol_here / loop) if loop > 0 else 0.0, n_spheres=N, t=t,
                    dt_mean=float((t - t0) / steps_here) if steps_here else 0.0)

    base_stats = stats_dict   # the thermal walls add their tally to the common counters

    def stats_dict():
        d = base_stats()
        if thermal[TH_ON]:   # cumulative energy [J] the walls gave the spheres, and their impacts
            d.update(wall_energy_lo_J=float(thermal[TH_E_LO]), wall_energy_hi_J=float(thermal[TH_E_HI]),
                     wall_impacts_lo=int(thermal[TH_N_LO]), wall_impacts_hi=int(thermal[TH_N_HI]))
        return d

    targets = outs if (outs and outs[-1] == t_end) else outs + [t_end]
    if float(speeds.max()) > speed_limit:      # the limit is below the start: no energy grew, say so
        status, culprit, value = FAIL_SPEED, int(np.argmax(speeds)), float(speeds.max())
        knobs["at_start"] = True
    for t_target in targets:
        while t < t_target and status == OK and not stopped:
            if stop is not None and stop():
                interrupted = True
                break
            t_stop = t_target if max_chunk is None else min(t_target, t + max_chunk)
            steps_left = max_steps - int(stats[S_STEPS] - stats0[S_STEPS])
            if steps_left <= 0:
                stopped = True
                break
            t, vmax, pairs, npairs, status, culprit, value = advance(
                x, v, w, radius, mass, inertia, species, lo, L, periodic, is_window, Y, Z, rod_r, p_s, x0_s, p_c,
                x0_c, U_kern, pair_tab, wall_tab, gravity, t, t_stop, overlap_tolerance, r_small, skin_m, disp, y0, pairs,
                npairs, vmax, overlap_fail, collapse_rate, speed_limit, steps_left,
                1 if backtrack else 0, thermal, stats, tally, le, track, 1 if parallel else 0)
            if status == OK and check_energy:
                e1 = kinetic_energy(v, w, mass, radius)
                if e1 > e0 * (1 + 1e-9) + 1e-300:
                    status, value = FAIL_ENERGY, e1 / e0 - 1
            if progress is not None:
                progress(t, stats_dict())
        if status != OK or stopped or interrupted:
            break
        if checkpoint is not None and t_target in outs:
            kern = dict(pairs=pairs[:npairs].copy(), disp=disp.copy(), y0=y0.copy(), vmax=vmax, stats=stats.copy(),
                        tally=tally.copy())
            if thermal[TH_ON]:
                kern["thermal"] = thermal.copy()
            checkpoint(t, kern)
        if callback is not None and t_target in outs:
            if callback(t, x, v, w, stats_dict()):
                break
    st = stats_dict()
    st["kinetic_energy_J"] = kinetic_energy(v, w, mass, radius)
    st["kinetic_energy_initial_J"] = e0
    if status == OK and interrupted:
        return Result(t, x, v, w, "interrupted", f"interrupted at t = {t:.6g} s", st, tally)
    if status == OK:
        return Result(t, x, v, w, "ok", "", st, tally)
    persistent = stats[S_PERSIST] / stats[S_PP] if stats[S_PP] else 0.0
    what, knob, advice = _failure_message(status, culprit, value, knobs, persistent)
    st["failure"] = STATUS_NAMES[status]
    st["failure_knob"] = knob
    st["failure_advice"] = advice
    return Result(t, x, v, w, STATUS_NAMES[status], what, st, tally)
