"""Boundaries of the periodic window (contracts.md, "Window coordinates") as numba kernels.

* Stationary rods: cylinders of radius rod_r with axes along z at y = 0, x = x0_s + k p_s (k integer, mod Lx).
* Chain rods: axes along z at y = Y, x = x0_c + U t + k p_c (mod Lx); surface velocity (U, 0, 0).
  The rods are hemi-cylinders protruding into the gap; a sphere whose centre lies inside the gap (0 < y < Y) can
  only touch their exposed half, so the full-cylinder distance is exact.
* Base planes behind the rods at y = 0 (at rest) and y = Y (moving with the chain); they share the impact
  parameters of their rods.
* Flat side walls at z = +Z/2 (camera side) and z = -Z/2 (far side), at rest.

Because Lx is a whole multiple of both pitches, the nearest rod to a sphere is found from its x alone and the
periodic images of the rods coincide with rods. Wall keys (second index of the wall impact table):
0 stationary rods and base, 1 chain rods and base, 2 camera wall (z = +Z/2), 3 far wall (z = -Z/2).

Contact point (backtrack = 1, default): an impact detected at a small overlap is resolved as at the moment of
first touch, found by tracing the ballistic flight back (in the rod's frame for the chain): the normal is the one
at touch and the sphere is then moved on by dv s_back, s_back being the time since touch, exactly as an
event-driven simulation would have it. Touches older than the current step (persistent multi-body contacts) are
resolved at the detected configuration instead. backtrack = 0 always uses the detected configuration.
"""
import math

from numba import njit

from .collision import collide_wall_full
from .tally import KIND_WALL0, add_wall_impulse, record

WALL_STATIONARY = 0
WALL_CHAIN = 1
WALL_CAMERA = 2
WALL_FAR = 3
WALL_KEYS = ("stationary", "chain", "camera", "far")


@njit(cache=True, error_model="numpy")
def impact(i, nx, ny, nz, ux, uy, s_back, x, v, w, disp, radius, mass, inertia, e, mu, beta0, Lx, stats, overlap,
           tally, key):
    """Walton impact of sphere i with wall `key` of surface velocity (ux, uy, 0) [m/s] and normal n (wall -> sphere),
    then the event-driven position correction dv * s_back [m] (s_back [s] since touch; 0 for none), wrapped in x
    with period Lx [m] (0: no wrap); tallied. Used by the window's and the track's boundaries."""
    v0 = v[i, 0]
    v1 = v[i, 1]
    v2 = v[i, 2]
    sl, J0, J1, J2, gn, tx, ty, tz, gt, dE = collide_wall_full(i, nx, ny, nz, ux, uy, 0.0, v, w, radius, mass,
                                                               inertia, e, mu, beta0)
    record(tally, KIND_WALL0 + key, gn, tx, ty, tz, gt, dE)
    add_wall_impulse(tally, key, J0, J1, J2)
    move_on(i, v0, v1, v2, s_back, x, v, disp, Lx, 0.0)
    stats_contact(stats, overlap / radius[i])


@njit(cache=True, error_model="numpy")
def move_on(i, v0, v1, v2, s_back, x, v, disp, Lx, Lz):
    """Event-driven position correction after an impact resolved as at first touch: sphere i left the touch point
    s_back [s] ago with its new velocity instead of (v0, v1, v2) [m/s], so it moves on by dv s_back [m] (position and
    list displacement); wrapped in x with period Lx and in z with period Lz [m] (0: no wrap). s_back 0: nothing."""
    if s_back > 0.0:
        c0 = (v[i, 0] - v0) * s_back
        c1 = (v[i, 1] - v1) * s_back
        c2 = (v[i, 2] - v2) * s_back
        x[i, 0] += c0
        x[i, 1] += c1
        x[i, 2] += c2
        disp[i, 0] += c0
        disp[i, 1] += c1
        disp[i, 2] += c2
        if Lx > 0.0:          # x periodic with period Lx (the window, the gradient box); 0: no wrap (the track)
            if x[i, 0] >= Lx:
                x[i, 0] -= Lx
            elif x[i, 0] < 0.0:
                x[i, 0] += Lx
        if Lz > 0.0:          # z periodic (the gradient box)
            if x[i, 2] >= Lz:
                x[i, 2] -= Lz
            elif x[i, 2] < 0.0:
                x[i, 2] += Lz


@njit(cache=True, error_model="numpy")
def _rods(i, x, v, w, disp, radius, mass, inertia, species, y_axis, x_first, pitch, ux, key, rod_r, wall_tab,
          stats, dt, backtrack, Lx, tally):
    """Collide sphere i with the up to three nearest rods of one boundary (axes at y = y_axis, moving at ux).

    Returns 0, or -1 when the sphere's centre is inside a rod (it went through the boundary).
    """
    ri = radius[i]
    k = math.floor((x[i, 0] - x_first) / pitch + 0.5)
    s = species[i]
    rc = ri + rod_r
    for dk in (-1.0, 0.0, 1.0):
        xa = x_first + (k + dk) * pitch
        dx = x[i, 0] - xa
        dy = x[i, 1] - y_axis
        d2 = dx * dx + dy * dy
        if d2 >= rc * rc:
            continue
        dist = math.sqrt(d2)
        if dist < rod_r:
            return -1
        qx = v[i, 0] - ux            # velocity in the rod's frame (xy plane)
        qy = v[i, 1]
        if qx * dx + qy * dy >= 0.0:  # not approaching
            continue
        s_back = 0.0
        if backtrack:
            # |p - q s|^2 = rc^2 for the time s >= 0 since touch (p = (dx, dy) now)
            a = qx * qx + qy * qy
            b = qx * dx + qy * dy
            c = d2 - rc * rc
            s_back = c / (b - math.sqrt(max(b * b - a * c, 0.0)))   # positive root, no cancellation
            if s_back > dt:
                s_back = 0.0
            else:
                dx -= qx * s_back
                dy -= qy * s_back
                dist = math.sqrt(dx * dx + dy * dy)
        impact(i, dx / dist, dy / dist, 0.0, ux, 0.0, s_back, x, v, w, disp, radius, mass, inertia,
                wall_tab[s, key, 0], wall_tab[s, key, 1], wall_tab[s, key, 2], Lx, stats, rc - math.sqrt(d2), tally,
                key)
    return 0


@njit(cache=True, error_model="numpy")
def stats_contact(stats, rel_overlap):
    """Accumulate a wall contact into stats: [2] wall collisions, [3] sum and [4] max of overlap / radius."""
    stats[2] += 1.0
    stats[3] += rel_overlap
    if rel_overlap > stats[4]:
        stats[4] = rel_overlap


@njit(cache=True, error_model="numpy")
def _plane_back(overlap, vn, dt, backtrack):
    """Time [s] since a sphere approaching a plane at normal speed vn [m/s] touched it (0 if older than dt)."""
    if not backtrack:
        return 0.0
    s_back = overlap / abs(vn)
    return s_back if s_back <= dt else 0.0


@njit(cache=True, error_model="numpy")
def window_walls(i, x, v, w, disp, radius, mass, inertia, species, Y, Z, rod_r, p_s, x0_s, p_c, x0_c_now, U,
                 wall_tab, stats, dt, backtrack, Lx, tally):
    """Resolve every contact of sphere i with the window's boundaries (in place: x, v, w, disp).

    x0_c_now [m] is the chain phase x0_c + U t at the current time, dt [s] the step just taken, Lx [m] the
    period; every impact is added to tally (tally.py). Returns 0, or -1 if the sphere's centre has left the
    gap (behind a base plane or a side wall, or inside a rod), i.e. it escaped the domain.
    """
    ri = radius[i]
    y = x[i, 1]
    z = x[i, 2]
    s = species[i]
    if y <= 0.0 or y >= Y or z <= -0.5 * Z or z >= 0.5 * Z:
        return -1
    reach = ri + rod_r
    if y < reach:
        if _rods(i, x, v, w, disp, radius, mass, inertia, species, 0.0, x0_s, p_s, 0.0, WALL_STATIONARY, rod_r,
                 wall_tab, stats, dt, backtrack, Lx, tally) < 0:
            return -1
        y = x[i, 1]
        if y < ri and v[i, 1] < 0.0:
            impact(i, 0.0, 1.0, 0.0, 0.0, 0.0, _plane_back(ri - y, v[i, 1], dt, backtrack), x, v, w, disp, radius,
                    mass, inertia, wall_tab[s, 0, 0], wall_tab[s, 0, 1], wall_tab[s, 0, 2], Lx, stats, ri - y,
                    tally, 0)
    if Y - y < reach:
        if _rods(i, x, v, w, disp, radius, mass, inertia, species, Y, x0_c_now, p_c, U, WALL_CHAIN, rod_r,
                 wall_tab, stats, dt, backtrack, Lx, tally) < 0:
            return -1
        y = x[i, 1]
        if Y - y < ri and v[i, 1] > 0.0:
            impact(i, 0.0, -1.0, 0.0, U, 0.0, _plane_back(ri - (Y - y), v[i, 1], dt, backtrack), x, v, w, disp,
                    radius, mass, inertia, wall_tab[s, 1, 0], wall_tab[s, 1, 1], wall_tab[s, 1, 2], Lx, stats,
                    ri - (Y - y), tally, 1)
    z = x[i, 2]
    if 0.5 * Z - z < ri and v[i, 2] > 0.0:
        ov = ri - (0.5 * Z - z)
        impact(i, 0.0, 0.0, -1.0, 0.0, 0.0, _plane_back(ov, v[i, 2], dt, backtrack), x, v, w, disp, radius, mass,
                inertia, wall_tab[s, 2, 0], wall_tab[s, 2, 1], wall_tab[s, 2, 2], Lx, stats, ov, tally, 2)
    z = x[i, 2]
    if z + 0.5 * Z < ri and v[i, 2] < 0.0:
        ov = ri - (z + 0.5 * Z)
        impact(i, 0.0, 0.0, 1.0, 0.0, 0.0, _plane_back(ov, v[i, 2], dt, backtrack), x, v, w, disp, radius, mass,
                inertia, wall_tab[s, 3, 0], wall_tab[s, 3, 1], wall_tab[s, 3, 2], Lx, stats, ov, tally, 3)
    return 0
