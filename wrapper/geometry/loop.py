"""The race-track loop as pure geometry (paper Fig 1, section 4): points, tangents and normals along a loop of two
straights of length L and two semicircles of radius R about (0, 0) and (L, 0), and the distance from its spine.

Loop arclength s starts at (0, -R) (upstream end of region I, the lower straight) and increases in the direction of
the flow (counter-clockwise seen from +z). Used by the track scene, its meshes, the chain loop and the initial state;
it imports nothing of granseg. Lengths in metres.
"""
from __future__ import annotations

import math

import numpy as np

REGIONS = ("I", "II", "III", "IV")   # lower straight, curve about (L, 0), upper straight, curve about (0, 0)


def loop_frame(s, L, R):
    """Point, unit tangent (direction of the flow) and unit outward normal of the race-track loop of radius R.

    s: arclength [m] (any shape; wrapped modulo the perimeter 2 L + 2 pi R); L: straight length [m]; R: radius of
    the semicircles about (0, 0) and (L, 0) [m]. Returns (p, t, n, region): arrays of shape s.shape + (2,) and an
    int array of region indices 0..3 (REGIONS). The outward normal points away from the segment (0,0)-(L,0).
    """
    s = np.asarray(s, dtype=float)
    P = 2.0 * L + 2.0 * math.pi * R
    s = np.mod(s, P)
    S1, S2, S3 = L, L + math.pi * R, 2.0 * L + math.pi * R
    region = np.select([s < S1, s < S2, s < S3], [0, 1, 2], 3).astype(np.int8)
    # angle on the semicircles (regions II and IV); unused elsewhere
    phi = np.where(region == 1, -0.5 * math.pi + (s - S1) / R, 0.5 * math.pi + (s - S3) / R)
    cx = np.where(region == 1, L, 0.0)
    px = np.select([region == 0, region == 2], [s, L - (s - S2)], cx + R * np.cos(phi))
    py = np.select([region == 0, region == 2], [np.full_like(s, -R), np.full_like(s, R)], R * np.sin(phi))
    nx = np.select([region == 0, region == 2], [0.0, 0.0], np.cos(phi))
    ny = np.select([region == 0, region == 2], [-1.0, 1.0], np.sin(phi))
    p = np.stack([px, py], axis=-1)
    n = np.stack([nx, ny], axis=-1)
    t = np.stack([-ny, nx], axis=-1)      # counter-clockwise: t = z x n
    return p, t, n, region


def spine_distance(xy, L):
    """Distance [m] of points xy (..., 2) from the spine segment (0,0)-(L,0), and the unit vector from the nearest
    spine point to the point (..., 2). The loops of the track are the level sets of this distance."""
    xy = np.asarray(xy, dtype=float)
    q = np.stack([np.clip(xy[..., 0], 0.0, L), np.zeros(xy.shape[:-1])], axis=-1)
    v = xy - q
    rho = np.linalg.norm(v, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        e = np.where(rho[..., None] > 0, v / np.where(rho > 0, rho, 1.0)[..., None], 0.0)
    return rho, e


def loop_arclength(xy, region, L, R):
    """Arclength s [m] of points xy (n, 2) [m] on the race-track loop of radius R, in the regions given (n,)
    (0..3, REGIONS): the inverse of `loop_frame`."""
    xy = np.asarray(xy, dtype=float)
    region = np.asarray(region)
    S1, S2, S3 = L, L + math.pi * R, 2.0 * L + math.pi * R
    phi1 = np.arctan2(xy[:, 1], xy[:, 0] - L)
    phi3 = np.mod(np.arctan2(xy[:, 1], xy[:, 0]), 2.0 * math.pi)
    return np.select([region == 0, region == 1, region == 2],
                     [xy[:, 0], S1 + (phi1 + 0.5 * math.pi) * R, S2 + (L - xy[:, 0])],
                     S3 + (phi3 - 0.5 * math.pi) * R)
