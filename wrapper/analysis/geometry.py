"""Exact overlap of spheres with slabs and of disks with strips, used to resolve wall layering.

A slab is the region y_lo <= y < y_hi, unbounded in x and z; a strip is the same in the image plane (x, y).
All lengths in metres. Functions are vectorised over spheres and edges with numpy broadcasting.
"""

import numpy as np


def sphere_cap_volume(t, r):
    """Volume [m^3] of the part of a sphere of radius r [m] lying below the plane at height t [m] above its centre.

    t, r: arrays broadcastable to each other; t is clipped to [-r, r].
    V(t) = pi (r^2 t - t^3/3 + 2 r^3/3), so V(-r) = 0 and V(r) = 4/3 pi r^3.
    """
    r = np.asarray(r, dtype=float)
    t = np.clip(t, -r, r)
    return np.pi * (r * r * t - t ** 3 / 3.0 + 2.0 * r ** 3 / 3.0)


def disk_segment_area(t, r):
    """Area [m^2] of the part of a disk of radius r [m] lying below the line at height t [m] above its centre.

    t, r: broadcastable arrays; t is clipped to [-r, r]. A(t) = t sqrt(r^2 - t^2) + r^2 asin(t/r) + pi r^2 / 2.
    """
    r = np.asarray(r, dtype=float)
    t = np.clip(t, -r, r)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(r > 0, t / np.where(r > 0, r, 1.0), 0.0)
    return t * np.sqrt(np.maximum(r * r - t * t, 0.0)) + r * r * np.arcsin(np.clip(s, -1.0, 1.0)) + 0.5 * np.pi * r * r


def sphere_slab_volumes(y, r, edges):
    """Volume of each sphere inside each slab between consecutive edges.

    y: (N,) centre ordinates [m]; r: (N,) radii [m]; edges: (M+1,) increasing slab edges [m].
    Returns (N, M) volumes [m^3]. Parts of a sphere outside [edges[0], edges[-1]] are not counted.
    """
    y = np.asarray(y, dtype=float)[:, None]
    r = np.asarray(r, dtype=float)[:, None]
    cum = sphere_cap_volume(np.asarray(edges, dtype=float)[None, :] - y, r)
    return np.diff(cum, axis=1)


def disk_strip_areas(y, r, edges):
    """Area of each disk inside each strip between consecutive edges.

    y: (N,) centre ordinates [m]; r: (N,) radii [m]; edges: (M+1,) increasing strip edges [m].
    Returns (N, M) areas [m^2].
    """
    y = np.asarray(y, dtype=float)[:, None]
    r = np.asarray(r, dtype=float)[:, None]
    cum = disk_segment_area(np.asarray(edges, dtype=float)[None, :] - y, r)
    return np.diff(cum, axis=1)
