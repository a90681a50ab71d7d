"""Neighbour search: a cell list that builds a Verlet pair list with a skin (numba kernels).

The pair list holds every pair (i < j) whose centre distance is below r_i + r_j + skin. It stays valid until some
sphere has moved more than skin/2 since the build (then two spheres may have closed the skin between them), so
the stepping loop rebuilds it only then (hard_sphere_facts.md: about every 40 steps at skin = 0.2 r_small, and
3-6x faster than a cell list rebuilt every step).

Domain: lo (3,) [m] lower corner, L (3,) [m] edge lengths, periodic (3,) int64 flags (1 = periodic). Positions of
periodic coordinates are kept wrapped into [lo, lo + L); distances use the minimum image.
"""
import math

import numpy as np
from numba import njit


@njit(cache=True)
def min_image(d, L, periodic):
    """Minimum-image component of a separation d [m] along an axis of length L (unchanged if not periodic)."""
    if periodic:
        if d > 0.5 * L:
            d -= L
        elif d < -0.5 * L:
            d += L
    return d


@njit(cache=True)
def _neighbour_cells(c, n, periodic, out):
    """Distinct neighbour cell indices (c-1, c, c+1) along one axis of n cells into out (3,); returns the count."""
    k = 0
    for o in (-1, 0, 1):
        cc = c + o
        if periodic:
            cc = cc % n
        elif cc < 0 or cc >= n:
            continue
        dup = False
        for q in range(k):
            if out[q] == cc:
                dup = True
        if not dup:
            out[k] = cc
            k += 1
    return k


@njit(cache=True)
def build_pairs(x, radius, lo, L, periodic, skin, pairs):
    """Build the Verlet pair list.

    x (N, 3) [m], radius (N,) [m], skin [m]; pairs (P, 2) int32 is a work array, replaced by a larger one if full.
    Returns (pairs, npairs): rows 0..npairs-1 hold (i, j), i < j, with |x_i - x_j| < r_i + r_j + skin.
    The cell edge is at least 2 r_max + skin, so only the 27 (or fewer, if an axis has < 3 cells) neighbouring
    cells need to be searched.
    """
    N = x.shape[0]
    rmax = 0.0
    for i in range(N):
        if radius[i] > rmax:
            rmax = radius[i]
    cut = 2.0 * rmax + skin
    nc = np.empty(3, np.int64)
    for a in range(3):
        nc[a] = max(1, int(math.floor(L[a] / cut)))
    ncell = nc[0] * nc[1] * nc[2]
    head = -np.ones(ncell, np.int64)
    nxt = np.empty(N, np.int64)
    cell = np.empty((N, 3), np.int64)
    for i in range(N):
        for a in range(3):
            c = int(math.floor((x[i, a] - lo[a]) / L[a] * nc[a]))
            if c < 0:
                c = 0 if not periodic[a] else c % nc[a]
            elif c >= nc[a]:
                c = nc[a] - 1 if not periodic[a] else c % nc[a]
            cell[i, a] = c
        ci = (cell[i, 0] * nc[1] + cell[i, 1]) * nc[2] + cell[i, 2]
        nxt[i] = head[ci]
        head[ci] = i
    nb0 = np.empty(3, np.int64)
    nb1 = np.empty(3, np.int64)
    nb2 = np.empty(3, np.int64)
    npairs = 0
    cap = pairs.shape[0]
    for i in range(N):
        k0 = _neighbour_cells(cell[i, 0], nc[0], periodic[0], nb0)
        k1 = _neighbour_cells(cell[i, 1], nc[1], periodic[1], nb1)
        k2 = _neighbour_cells(cell[i, 2], nc[2], periodic[2], nb2)
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2]
        ri = radius[i]
        for a0 in range(k0):
            for a1 in range(k1):
                for a2 in range(k2):
                    j = head[(nb0[a0] * nc[1] + nb1[a1]) * nc[2] + nb2[a2]]
                    while j >= 0:
                        if j > i:
                            d0 = min_image(xi0 - x[j, 0], L[0], periodic[0])
                            d1 = min_image(xi1 - x[j, 1], L[1], periodic[1])
                            d2 = min_image(xi2 - x[j, 2], L[2], periodic[2])
                            rc = ri + radius[j] + skin
                            if d0 * d0 + d1 * d1 + d2 * d2 < rc * rc:
                                if npairs == cap:
                                    cap = 2 * cap + 16
                                    bigger = np.empty((cap, 2), np.int32)
                                    bigger[:npairs] = pairs[:npairs]
                                    pairs = bigger
                                pairs[npairs, 0] = i
                                pairs[npairs, 1] = j
                                npairs += 1
                        j = nxt[j]
    return pairs, npairs
