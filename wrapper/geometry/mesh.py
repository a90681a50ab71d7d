"""Triangulated boundaries of the window and the race track, written as binary STL (numpy + meshio).

`Scene.boundary_meshes` (and `scene_meshes`) is the one named set of pieces, like a pyvista MultiBlock: STL files,
the run directory's VTK meshes and the pictures are all made from it. A scene without walls (the periodic box)
has none.

Every piece is returned as raw arrays (vertices (V, 3) float64 [m], faces (F, 3) int64, counter-clockwise seen from
the grains, so the right-hand normal of each triangle faces the grains) so that engine adapters can reuse them
(LIGGGHTS section meshes, YADE facets); `write_scene_meshes` writes them as binary STL in metres.

Pieces
- window: "chain" (hemi-cylindrical rods of diameter d at y = Y, plus base strips if s_chain > 0), "stationary"
  (rods at y = 0 with the base strips between them), "side_camera" (z = +Z/2), "side_far" (z = -Z/2).
- track: "chain_rods" (the chain rods at t = 0), "inner_wall" (the chain's base loop of radius Rc, behind the rods;
  invariant under the chain motion, so it can stay static), "stationary" (the outer rods and base strips, one closed
  band round the loop), "side_camera", "side_far" (flat race-track plates covering Rc - d/2 .. Rc + Y + d/2).

A bumpy boundary (rods + strips) is one extruded profile: every interior edge is shared by exactly two triangles
with opposite orientation (a crack-free, consistently oriented sheet); its free edges lie in the side-wall planes
(and, for the window, on the periodic planes x = 0 and x = Lx), so that together with the side walls no gap is left
through which a grain could leave.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import GransegError
from .loop import loop_frame

DEFAULT_N_ARC = 8          # facets per half circle of a rod (8: sagitta 2 % of the radius)
DEFAULT_N_Z = 1            # facets along a rod's axis (the rods are straight)
DEFAULT_MAX_EDGE = 4e-3    # largest edge of the flat side-wall panels [m]


class MeshError(GransegError):
    """Invalid mesh settings (names the setting and the fix)."""


def _check_knobs(n_arc, n_z, max_edge):
    if int(n_arc) != n_arc or n_arc < 2:
        raise MeshError(f"mesh setting n_arc = {n_arc!r}: must be a whole number >= 2 -- fix: use e.g. --n-arc 8")
    if int(n_z) != n_z or n_z < 1:
        raise MeshError(f"mesh setting n_z = {n_z!r}: must be a whole number >= 1 -- fix: use e.g. --n-z 1")
    if not (max_edge > 0):
        raise MeshError(f"mesh setting max_edge = {max_edge!r} m: must be > 0 -- fix: use e.g. --max-edge 0.004")


# ------------------------------------------------------------------ profiles (in the x-y plane)
def rod_arc(axis, tangent, normal, r, n_arc):
    """Half circle of radius r [m] about `axis` (2,), from axis - r t to axis + r t through axis + r n.

    tangent, normal: unit vectors (2,); normal points to the grains. Returns (n_arc + 1, 2) points [m]."""
    a = np.linspace(0.0, math.pi, n_arc + 1)
    return (np.asarray(axis)[None, :] - r * np.cos(a)[:, None] * np.asarray(tangent)[None, :]
            + r * np.sin(a)[:, None] * np.asarray(normal)[None, :])


def bumpy_profile(axes, tangents, normals, r, n_arc, start=None, end=None):
    """Profile polyline of a bumpy boundary: the rods' half circles in order, joined by straight base strips.

    axes, tangents, normals: (n, 2) rod axes [m] and unit frames, ordered along the boundary (tangent = direction of
    traversal, normal towards the grains). start / end: optional (2,) points prepended / appended (open profiles).
    Coincident consecutive points (rods touching) are merged. Returns (P, 2) [m]."""
    pts = [] if start is None else [np.asarray(start, dtype=float)[None, :]]
    for a, t, n in zip(axes, tangents, normals):
        pts.append(rod_arc(a, t, n, r, n_arc))
    if end is not None:
        pts.append(np.asarray(end, dtype=float)[None, :])
    p = np.concatenate(pts, axis=0)
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-12
    return p[keep]


def extrude(profile, z0, z1, n_z=1, closed=False, flip=False):
    """Extrude a profile polyline (P, 2) [m] along z from z0 to z1 [m] into a sheet of triangles.

    Triangle normals point to the right of the direction of traversal (seen from +z, z0 < z1); flip=True points them
    to the left. closed=True joins the last profile point to the first. Returns (V (P (n_z+1), 3), F (., 3))."""
    profile = np.asarray(profile, dtype=float)
    P = len(profile)
    zs = np.linspace(z0, z1, n_z + 1)
    V = np.empty((P * (n_z + 1), 3))
    for j, z in enumerate(zs):
        V[j * P:(j + 1) * P, :2] = profile
        V[j * P:(j + 1) * P, 2] = z
    i = np.arange(P if closed else P - 1)
    i1 = (i + 1) % P
    faces = []
    for j in range(n_z):
        a, b, c, d = j * P + i, j * P + i1, (j + 1) * P + i1, (j + 1) * P + i
        faces.append(np.stack([a, b, c], axis=1))
        faces.append(np.stack([a, c, d], axis=1))
    F = np.concatenate(faces, axis=0).astype(np.int64)
    if flip:
        F = F[:, ::-1].copy()
    return V, F


def _grains_left(tangent, normal):
    """True if the grain-side normal lies to the left of the traversal direction (then extrude must flip)."""
    return tangent[0] * normal[1] - tangent[1] * normal[0] > 0


def merge(*meshes):
    """Concatenate (V, F) pairs into one (V, F)."""
    Vs, Fs, off = [], [], 0
    for V, F in meshes:
        Vs.append(V)
        Fs.append(F + off)
        off += len(V)
    return np.concatenate(Vs, axis=0), np.concatenate(Fs, axis=0)


def rods_mesh(axes, tangents, normals, d, Z, n_arc=DEFAULT_N_ARC, n_z=DEFAULT_N_Z):
    """Separate hemi-cylindrical rod surfaces (open half tubes, axes along z from -Z/2 to Z/2).

    axes, tangents, normals: (n, 2) [m] and unit frames; normal points to the grains. Returns (V, F) with normals
    facing the grains."""
    parts = []
    for a, t, n in zip(np.asarray(axes), np.asarray(tangents), np.asarray(normals)):
        prof = rod_arc(a, t, n, 0.5 * d, n_arc)
        parts.append(extrude(prof, -0.5 * Z, 0.5 * Z, n_z, closed=False, flip=_grains_left(t, n)))
    if not parts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return merge(*parts)


def flat_panel(x0, x1, y0, y1, z, facing, max_edge=DEFAULT_MAX_EDGE):
    """Rectangle [x0, x1] x [y0, y1] at height z [m], split into panels no longer than max_edge [m].

    facing: +1 (normals along +z) or -1 (along -z). Returns (V, F)."""
    nx = max(1, int(math.ceil((x1 - x0) / max_edge - 1e-9)))
    ny = max(1, int(math.ceil((y1 - y0) / max_edge - 1e-9)))
    X, Yg = np.meshgrid(np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1), indexing="ij")
    V = np.stack([X.ravel(), Yg.ravel(), np.full(X.size, z)], axis=1)
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)   # normals +z
    if facing < 0:
        F = F[:, ::-1].copy()
    return V, F


def _loop_samples(L, R, max_edge):
    """Arclengths [m] sampling the race-track loop of radius R with every straight and arc split into pieces no
    longer than max_edge (measured at radius R); both straights and arcs start at a sample."""
    seg = [L, math.pi * R, L, math.pi * R]
    out, s0 = [], 0.0
    for length in seg:
        n = max(1, int(math.ceil(length / max_edge - 1e-9)))
        out.append(s0 + np.arange(n) * length / n)
        s0 += length
    return np.concatenate(out)


def loop_plate(L, R_in, R_out, z, facing, max_edge=DEFAULT_MAX_EDGE):
    """Flat race-track annulus between the loops of radius R_in and R_out [m] at height z [m].

    Vertices on a common loop parameter (so the plate is a clean strip of quads); facing = +1 / -1 for normals
    along +z / -z. Returns (V, F)."""
    s_out = _loop_samples(L, R_out, max_edge)
    # the same loop positions on every radius: map the outer sampling to the loop's (segment, fraction)
    seg_out = [L, math.pi * R_out, L, math.pi * R_out]
    bounds = np.concatenate([[0.0], np.cumsum(seg_out)])
    k = np.clip(np.searchsorted(bounds, s_out, side="right") - 1, 0, 3)
    frac = (s_out - bounds[k]) / np.asarray(seg_out)[k]
    n_r = max(1, int(math.ceil((R_out - R_in) / max_edge - 1e-9)))
    radii = np.linspace(R_in, R_out, n_r + 1)
    M = len(s_out)
    V = np.empty(((n_r + 1) * M, 3))
    for j, R in enumerate(radii):
        seg = np.array([L, math.pi * R, L, math.pi * R])
        s = np.concatenate([[0.0], np.cumsum(seg)])[k] + frac * seg[k]
        p = loop_frame(s, L, R)[0]
        V[j * M:(j + 1) * M, :2] = p
        V[j * M:(j + 1) * M, 2] = z
    i = np.arange(M)
    i1 = (i + 1) % M
    faces = []
    for j in range(n_r):
        a, b, c, d = j * M + i, j * M + i1, (j + 1) * M + i1, (j + 1) * M + i
        # loop runs counter-clockwise and j grows outward: (a, b, c) is clockwise seen from +z -> normal -z
        faces.append(np.stack([a, b, c], 1))
        faces.append(np.stack([a, c, d], 1))
    F = np.concatenate(faces).astype(np.int64)
    if facing > 0:
        F = F[:, ::-1].copy()
    return V, F


# ------------------------------------------------------------------ scenes
def window_meshes(scene, n_arc=DEFAULT_N_ARC, n_z=DEFAULT_N_Z, max_edge=DEFAULT_MAX_EDGE, t=0.0):
    """Boundaries of a WindowScene at time t [s] (chain advanced by U t): dict name -> (V, F)."""
    _check_knobs(n_arc, n_z, max_edge)
    r, Lx, Y, Z = 0.5 * scene.d, scene.Lx, scene.Y, scene.Z
    out = {}
    # chain at y = Y, grains below (normal -y), traversed +x; rods crossing x = Lx are split by wrapping the
    # profile: build it over one period starting at the first rod edge at or after x = 0
    xc = np.sort(scene.chain_x(t))
    ax = np.stack([xc, np.full_like(xc, Y)], 1)
    tx = np.tile([1.0, 0.0], (len(xc), 1))
    nc = np.tile([0.0, -1.0], (len(xc), 1))
    out["chain"] = _periodic_sheet(ax, tx, nc, r, n_arc, n_z, Lx, Y, Z)
    xs = np.sort(scene.stationary_x)
    ax = np.stack([xs, np.zeros_like(xs)], 1)
    ns = np.tile([0.0, 1.0], (len(xs), 1))
    out["stationary"] = _periodic_sheet(ax, np.tile([1.0, 0.0], (len(xs), 1)), ns, r, n_arc, n_z, Lx, 0.0, Z)
    out["side_camera"] = flat_panel(0.0, Lx, 0.0, Y, 0.5 * Z, -1, max_edge)
    out["side_far"] = flat_panel(0.0, Lx, 0.0, Y, -0.5 * Z, +1, max_edge)
    return out


def _periodic_sheet(axes, tangents, normals, r, n_arc, n_z, Lx, y_base, Z):
    """One period [0, Lx] of a bumpy sheet along x; a rod cut by x = 0 / Lx is clipped there (its two parts
    meet across the periodic boundary)."""
    # rods with images so every part inside [0, Lx] is present
    ax = np.concatenate([axes - [Lx, 0.0], axes, axes + [Lx, 0.0]])
    tg = np.concatenate([tangents] * 3)
    nm = np.concatenate([normals] * 3)
    keep = (ax[:, 0] + r > 0.0) & (ax[:, 0] - r < Lx)
    prof = bumpy_profile(ax[keep], tg[keep], nm[keep], r, n_arc)
    prof = _clip_x(prof, 0.0, Lx)
    if prof[0, 0] > 1e-12:
        prof = np.concatenate([[[0.0, y_base]], prof])
    if prof[-1, 0] < Lx - 1e-12:
        prof = np.concatenate([prof, [[Lx, y_base]]])
    return extrude(prof, -0.5 * Z, 0.5 * Z, n_z, closed=False, flip=_grains_left(tangents[0], normals[0]))


def _clip_x(p, x0, x1):
    """Clip a polyline that is a graph over x (monotone in x) to [x0, x1], inserting the cut points."""
    out = []
    for i in range(len(p)):
        a = p[i]
        if x0 - 1e-15 <= a[0] <= x1 + 1e-15:
            out.append(a)
        if i + 1 < len(p):
            b = p[i + 1]
            for xc in (x0, x1):
                if (a[0] - xc) * (b[0] - xc) < 0:
                    w = (xc - a[0]) / (b[0] - a[0])
                    out.append(a + w * (b - a))
    q = np.array(out)
    q[:, 0] = np.clip(q[:, 0], x0, x1)
    keep = np.ones(len(q), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(q, axis=0), axis=1) > 1e-12
    return q[keep]


def track_meshes(scene, n_arc=DEFAULT_N_ARC, n_z=DEFAULT_N_Z, max_edge=DEFAULT_MAX_EDGE, t=0.0):
    """Boundaries of a TrackScene with the chain at time t [s]: dict name -> (V, F)."""
    _check_knobs(n_arc, n_z, max_edge)
    r, Z = 0.5 * scene.d, scene.Z
    out = {}
    xy, tg, nm, _ = scene.chain_rods(t)
    out["chain_rods"] = rods_mesh(xy, tg, nm, scene.d, Z, n_arc, n_z)
    s = _loop_samples(scene.L, scene.Rc, max_edge)
    base = loop_frame(s, scene.L, scene.Rc)[0]
    out["inner_wall"] = extrude(base, -0.5 * Z, 0.5 * Z, n_z, closed=True, flip=False)   # CCW loop, grains right
    sxy, stg, snm, _ = scene.stationary_frames()
    prof = bumpy_profile(sxy, stg, snm, r, n_arc)
    out["stationary"] = extrude(prof, -0.5 * Z, 0.5 * Z, n_z, closed=True, flip=True)      # grains inside (left)
    R_in, R_out = scene.Rc - r, scene.R_outer + r
    out["side_camera"] = loop_plate(scene.L, R_in, R_out, 0.5 * Z, -1, max_edge)
    out["side_far"] = loop_plate(scene.L, R_in, R_out, -0.5 * Z, +1, max_edge)
    return out


def chain_section_meshes(scene, t=0.0, n_arc=DEFAULT_N_ARC, n_z=DEFAULT_N_Z):
    """The chain rods at time t [s] split by the region (I..IV) holding each rod's axis: dict region -> (V, F).

    For engines that move the chain as four rigid sections (two straights translated, two arcs rotated about the
    sprocket axes) and re-place them every pitch (docs/geometry.md)."""
    from .loop import REGIONS
    _check_knobs(n_arc, n_z, 1.0)
    xy, tg, nm, reg = scene.chain_rods(t)
    return {name: rods_mesh(xy[reg == k], tg[reg == k], nm[reg == k], scene.d, scene.Z, n_arc, n_z)
            for k, name in enumerate(REGIONS)}


def chain_rods_mesh(scene, t=0.0, n_seg=DEFAULT_N_ARC, rods=None, n_z=DEFAULT_N_Z):
    """Track chain rods at time t [s] as separate half tubes (no base): (V, F), normals facing the grains.

    rods: optional indices (k,) into the chain rods (e.g. one section); n_seg: facets per half circle."""
    _check_knobs(n_seg, n_z, 1.0)
    xy, tg, nm, _ = scene.chain_rods(t)
    if rods is not None:
        rods = np.asarray(rods, dtype=np.int64)
        xy, tg, nm = xy[rods], tg[rods], nm[rods]
    return rods_mesh(xy, tg, nm, scene.d, scene.Z, n_seg, n_z)


def stationary_rods_mesh(scene, n_seg=DEFAULT_N_ARC, n_z=DEFAULT_N_Z):
    """Track stationary rods alone (half tubes, no base strips): (V, F), normals facing the grains.

    Pair it with `loop_wall_mesh(scene, scene.R_outer, "in")` for the base; the "stationary" piece of
    `track_meshes` is the same boundary as one crack-free sheet (rods + strips): do not use both, coincident
    surfaces would double the contact forces."""
    _check_knobs(n_seg, n_z, 1.0)
    xy, tg, nm, _ = scene.stationary_frames()
    return rods_mesh(xy, tg, nm, scene.d, scene.Z, n_seg, n_z)


def loop_wall_mesh(scene, R, facing="out", max_edge=DEFAULT_MAX_EDGE, n_z=DEFAULT_N_Z):
    """Smooth race-track wall through the loop of radius R [m] (straights at y = +-R, semicircles about the
    sprocket axes), height Z: (V, F). facing "out": normals away from the spine (the chain base, R = Rc);
    "in": towards it (the outer base, R = Rc + Y)."""
    if facing not in ("in", "out"):
        raise MeshError(f"loop wall facing = {facing!r}: must be 'in' or 'out' -- fix: 'out' for the chain base")
    _check_knobs(2, n_z, max_edge)
    s = _loop_samples(scene.L, R, max_edge)
    base = loop_frame(s, scene.L, R)[0]
    return extrude(base, -0.5 * scene.Z, 0.5 * scene.Z, n_z, closed=True, flip=(facing == "in"))


def scene_meshes(scene, n_arc=DEFAULT_N_ARC, n_z=DEFAULT_N_Z, max_edge=DEFAULT_MAX_EDGE, t=0.0):
    """The named set of boundary meshes of any scene (scene.boundary_meshes): dict name -> (V (n, 3) [m],
    F (m, 3) int64). The one set that STL files, VTK output and pictures are made from."""
    _check_knobs(n_arc, n_z, max_edge)
    return scene.boundary_meshes(t=t, n_arc=n_arc, n_z=n_z, max_edge=max_edge)


def write_stl(path, V, F):
    """Write one (V, F) mesh as binary STL [m] (normals from the right-hand rule, i.e. facing the grains)."""
    import meshio
    meshio.write(str(path), meshio.Mesh(np.asarray(V, dtype=float), [("triangle", np.asarray(F))]),
                 file_format="stl", binary=True)


def read_stl(path):
    """Read an STL file: (V (n, 3), F (m, 3)) [m] (meshio merges duplicate vertices)."""
    import meshio
    m = meshio.read(str(path))
    return np.asarray(m.points, dtype=float), np.asarray(m.get_cells_type("triangle"), dtype=np.int64)


def write_scene_meshes(case, scene, out_dir, n_arc=DEFAULT_N_ARC, n_z=DEFAULT_N_Z, max_edge=DEFAULT_MAX_EDGE,
                       prefix=None):
    """Write every boundary piece of `scene` as `<prefix>_<piece>.stl` in out_dir (created).

    prefix defaults to '<case.name>_<scene.kind>'. Returns dict piece name -> Path."""
    from ..outdir import note_written
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    prefix = prefix or f"{case.name}_{scene.kind}"
    paths = {}
    for name, (V, F) in scene_meshes(scene, n_arc, n_z, max_edge).items():   # nothing for a scene without walls
        p = out_dir / f"{prefix}_{name}.stl"
        write_stl(p, V, F)
        note_written(p)
        paths[name] = p
    return paths


def write_vtk_boundaries(path, scene, t=0.0, n_arc=DEFAULT_N_ARC):
    """Write the scene's boundary meshes at time t [s] as one triangle .vtu (atomically), with a 'part' id per
    cell: the index of the piece in scene.boundary_meshes order (window: 0 chain, 1 stationary, 2 camera side,
    3 far side). Returns the path, or None for a scene without boundaries."""
    import os
    import meshio
    parts = scene_meshes(scene, n_arc=n_arc, t=t)
    if not parts:
        return None
    Vs, Fs, tags, off = [], [], [], 0
    for k, (V, F) in enumerate(parts.values()):
        Vs.append(V)
        Fs.append(F + off)
        tags.append(np.full(len(F), k, np.int32))
        off += len(V)
    path = Path(path)
    mesh = meshio.Mesh(np.concatenate(Vs), [("triangle", np.concatenate(Fs))],
                       cell_data={"part": [np.concatenate(tags)]})
    tmp = path.with_name(f".{path.name}.tmp.vtu")
    meshio.write(tmp, mesh, binary=True)
    os.replace(tmp, path)
    return path


# ------------------------------------------------------------------ checks
def triangle_normals(V, F):
    """Unit right-hand normals (m, 3) of the triangles."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def triangle_areas(V, F):
    """Areas (m,) [m^2] of the triangles."""
    return 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)


def edge_report(F):
    """Topology of a triangle sheet: dict with the number of boundary edges (used once), interior edges (twice),
    non-manifold edges (more), and 'consistent' (every interior edge used once in each direction)."""
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = np.sort(e, axis=1)
    uniq, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    forward = (e[:, 0] < e[:, 1]).astype(int)
    fw = np.bincount(inv.ravel(), weights=forward, minlength=len(uniq))
    interior = counts == 2
    return {"boundary_edges": int(np.sum(counts == 1)), "interior_edges": int(np.sum(interior)),
            "nonmanifold_edges": int(np.sum(counts > 2)), "consistent": bool(np.all(fw[interior] == 1))}
