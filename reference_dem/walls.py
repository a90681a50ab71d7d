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
"""
import math

from numba import njit

from .collision import collide_wall

WALL_STATIONARY = 0
WALL_CHAIN = 1
WALL_CAMERA = 2
WALL_FAR = 3
WALL_KEYS = ("stationary", "chain", "camera", "far")


@njit(cache=True)
def _rods(i, x, v, w, radius, mass, inertia, species, y_axis, x_first, pitch, ux, key, rod_r,
          wall_tab, stats):
    """Collide sphere i with the up to three nearest rods of one boundary (axes at y = y_axis).

    Returns 0, or -1 when the sphere's centre is inside a rod (it went through the boundary).
    """
    ri = radius[i]
    k = math.floor((x[i, 0] - x_first) / pitch + 0.5)
    s = species[i]
    for dk in (-1.0, 0.0, 1.0):
        xa = x_first + (k + dk) * pitch
        dx = x[i, 0] - xa
        dy = x[i, 1] - y_axis
        d2 = dx * dx + dy * dy
        rc = ri + rod_r
        if d2 >= rc * rc:
            continue
        dist = math.sqrt(d2)
        if dist < rod_r:
            return -1
        nx = dx / dist
        ny = dy / dist
        # approaching the rod surface, in the rod's frame
        if (v[i, 0] - ux) * nx + v[i, 1] * ny >= 0.0:
            continue
        overlap = rc - dist
        collide_wall(i, nx, ny, 0.0, ux, 0.0, 0.0, v, w, radius, mass, inertia,
                     wall_tab[s, key, 0], wall_tab[s, key, 1], wall_tab[s, key, 2])
        stats_contact(stats, overlap / ri)
    return 0


@njit(cache=True)
def stats_contact(stats, rel_overlap):
    """Accumulate a wall contact into stats: [2] wall collisions, [3] sum and [4] max of overlap / radius."""
    stats[2] += 1.0
    stats[3] += rel_overlap
    if rel_overlap > stats[4]:
        stats[4] = rel_overlap


@njit(cache=True)
def window_walls(i, x, v, w, radius, mass, inertia, species, Y, Z, rod_r, p_s, x0_s, p_c, x0_c_now, U,
                 wall_tab, stats):
    """Resolve every contact of sphere i with the window's boundaries (in place).

    x0_c_now [m] is the chain phase x0_c + U t at the current time. Returns 0, or -1 if the sphere's centre has
    left the gap (behind a base plane or a side wall, or inside a rod), i.e. it escaped the domain.
    """
    ri = radius[i]
    y = x[i, 1]
    z = x[i, 2]
    s = species[i]
    if y <= 0.0 or y >= Y or z <= -0.5 * Z or z >= 0.5 * Z:
        return -1
    reach = ri + rod_r
    if y < reach:
        if _rods(i, x, v, w, radius, mass, inertia, species, 0.0, x0_s, p_s, 0.0, WALL_STATIONARY, rod_r,
                 wall_tab, stats) < 0:
            return -1
        if y < ri and v[i, 1] < 0.0:
            collide_wall(i, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, v, w, radius, mass, inertia,
                         wall_tab[s, 0, 0], wall_tab[s, 0, 1], wall_tab[s, 0, 2])
            stats_contact(stats, (ri - y) / ri)
    if Y - y < reach:
        if _rods(i, x, v, w, radius, mass, inertia, species, Y, x0_c_now, p_c, U, WALL_CHAIN, rod_r,
                 wall_tab, stats) < 0:
            return -1
        if Y - y < ri and v[i, 1] > 0.0:
            collide_wall(i, 0.0, -1.0, 0.0, U, 0.0, 0.0, v, w, radius, mass, inertia,
                         wall_tab[s, 1, 0], wall_tab[s, 1, 1], wall_tab[s, 1, 2])
            stats_contact(stats, (ri - (Y - y)) / ri)
    if 0.5 * Z - z < ri and v[i, 2] > 0.0:
        collide_wall(i, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, v, w, radius, mass, inertia,
                     wall_tab[s, 2, 0], wall_tab[s, 2, 1], wall_tab[s, 2, 2])
        stats_contact(stats, (ri - (0.5 * Z - z)) / ri)
    if z + 0.5 * Z < ri and v[i, 2] < 0.0:
        collide_wall(i, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, v, w, radius, mass, inertia,
                     wall_tab[s, 3, 0], wall_tab[s, 3, 1], wall_tab[s, 3, 2])
        stats_contact(stats, (ri - (z + 0.5 * Z)) / ri)
    return 0
