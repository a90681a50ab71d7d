"""Initial states: non-overlapping binary sphere mixtures at target volume fractions, with a sheared velocity field.

Every engine starts from the same `State` (saved as the run's input/initial.npz), for like-for-like cross-checks.

Method (random placement plus relaxation): all N spheres are dropped at uniformly random centres inside the region
their centres may occupy, then overlaps are removed by repeated Jacobi sweeps that push every overlapping pair apart
by half the overlap each and push spheres out of the walls (base planes or race-track loops, side walls, rod
cylinders) by the full overlap (numba, Verlet lists over cell lists, periodic in x for the window). Spheres carry a margin of half the clearance `gap`, so the final state has every
sphere at least about `gap` from its neighbours and from every wall. This reaches 40 % solid fraction in a fraction
of a second where random sequential insertion (and LIGGGHTS' insert/pack) stalls near 30 %.

Volume fractions are nominal: species volume / scene.volume, with scene.volume = Lx Y Z (window) or the area between
the chain-axis and stationary-axis loops times Z (track), i.e. the volume between the rod-axis surfaces and the side
walls (the rods themselves take a few percent of it). `State.meta` also records the fractions of the free volume.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from .errors import CaseError, GransegError

DEFAULT_FLUCT = 0.1       # std of each velocity fluctuation component, in units of U
DEFAULT_GAP = 0.01        # clearance between spheres and from walls, in units of the smaller radius
MAX_SWEEPS = 20000
SKIN = 0.3              # Verlet skin, in units of the smaller radius
PATIENCE = 400          # sweeps without progress before the packing is declared jammed


@dataclass(eq=False)
class State:
    """Positions x (N, 3) [m], velocities v (N, 3) [m/s], angular velocities omega (N, 3) [rad/s], species (N,) int8
    (0 = A, 1 = B), radius (N,) [m], id (N,) int64 (1..N); meta: JSON-able dict (how the state was made)."""
    x: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    species: np.ndarray
    radius: np.ndarray
    id: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def n(self):
        """Number of spheres."""
        return len(self.radius)

    def save(self, path):
        """Write as npz (arrays plus meta as a JSON string); written to a temporary file then renamed."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, x=self.x, v=self.v, omega=self.omega, species=self.species, radius=self.radius,
                            id=self.id, meta=np.array(json.dumps(self.meta)))
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path):
        """Read a state written by `save`."""
        path = Path(path)
        if not path.is_file():
            raise GransegError(f"initial state file {path} does not exist -- fix: give the path of an initial.npz")
        with np.load(path, allow_pickle=False) as z:
            return cls(x=z["x"], v=z["v"], omega=z["omega"], species=z["species"].astype(np.int8),
                       radius=z["radius"], id=z["id"].astype(np.int64),
                       meta=json.loads(str(z["meta"])) if "meta" in z else {})


# ------------------------------------------------------------------ numba kernels (plain arrays)
@njit(cache=True)
def _counting_sort(cid, nc):
    """Items grouped by cell: cid (n,) cell index of each item in [0, nc) -> (start (nc+1,), order (n,)); the
    items of cell c are order[start[c]:start[c+1]]."""
    n = len(cid)
    start = np.zeros(nc + 1, np.int64)
    for i in range(n):
        start[cid[i] + 1] += 1
    for c in range(nc):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[fill[cid[i]]] = i
        fill[cid[i]] += 1
    return start, order


@njit(cache=True)
def _build_grid(x, lo, h, nx, ny, nz, periodic_x, Lx):
    """Counting sort of sphere centres into cells. Returns (cell_start (nc+1,), order (N,), cell index (N,))."""
    n = x.shape[0]
    nc = nx * ny * nz
    cid = np.empty(n, np.int64)
    for i in range(n):
        xi = x[i, 0]
        if periodic_x:
            xi = xi - Lx * math.floor(xi / Lx)
            cx = int(xi / Lx * nx)
        else:
            cx = int((xi - lo[0]) / h)
        cy = int((x[i, 1] - lo[1]) / h)
        cz = int((x[i, 2] - lo[2]) / h)
        cx = min(max(cx, 0), nx - 1)
        cy = min(max(cy, 0), ny - 1)
        cz = min(max(cz, 0), nz - 1)
        cid[i] = (cx * ny + cy) * nz + cz
    start, order = _counting_sort(cid, nc)
    return start, order, cid


@njit(cache=True)
def _build_rod_grid(rods, lo, h, nx, ny, periodic_x, Lx):
    """Counting sort of rod axes (M, 2) into the x-y columns of the sphere grid."""
    m = rods.shape[0]
    nc = nx * ny
    cid = np.empty(m, np.int64)
    for k in range(m):
        xk = rods[k, 0]
        if periodic_x:
            xk = xk - Lx * math.floor(xk / Lx)
            cx = int(xk / Lx * nx)
        else:
            cx = int((xk - lo[0]) / h)
        cy = int((rods[k, 1] - lo[1]) / h)
        cx = min(max(cx, 0), nx - 1)
        cy = min(max(cy, 0), ny - 1)
        cid[k] = cx * ny + cy
    return _counting_sort(cid, nc)


@njit(cache=True)
def _x_offsets(nx, periodic_x):
    """Distinct neighbour column offsets in x (a periodic grid of 1 or 2 columns must not visit a column twice)."""
    if periodic_x and nx == 1:
        return np.array([0])
    if periodic_x and nx == 2:
        return np.array([0, 1])
    return np.array([-1, 0, 1])


@njit(cache=True)
def _neighbours(x, r, mode, Lx, rods, rod_r, lo, h, nx, ny, nz, skin):
    """Verlet lists: sphere pairs (i < j) closer than r_i + r_j + skin and sphere-rod pairs closer (in x-y) than
    r_i + rod_r + skin [m]. Two passes over the cell lists (count, then fill). Returns (pi, pj, ri, rk)."""
    n = x.shape[0]
    periodic = mode == 0
    start, order, cid = _build_grid(x, lo, h, nx, ny, nz, periodic, Lx)
    rstart, rorder = _build_rod_grid(rods, lo, h, nx, ny, periodic, Lx)
    offs = _x_offsets(nx, periodic)
    counts = np.zeros(2, np.int64)
    pi = np.empty(0, np.int64)
    pj = np.empty(0, np.int64)
    ri = np.empty(0, np.int64)
    rk = np.empty(0, np.int64)
    for fill in range(2):
        if fill == 1:
            pi = np.empty(counts[0], np.int64)
            pj = np.empty(counts[0], np.int64)
            ri = np.empty(counts[1], np.int64)
            rk = np.empty(counts[1], np.int64)
        npair = 0
        nrod = 0
        for i in range(n):
            c = cid[i]
            cz = c % nz
            cy = (c // nz) % ny
            cx = c // (nz * ny)
            for ox in offs:
                jx = cx + ox
                if periodic:
                    jx = jx % nx
                elif jx < 0 or jx >= nx:
                    continue
                for jy in range(cy - 1, cy + 2):
                    if jy < 0 or jy >= ny:
                        continue
                    for jz in range(cz - 1, cz + 2):
                        if jz < 0 or jz >= nz:
                            continue
                        cc = (jx * ny + jy) * nz + jz
                        for q in range(start[cc], start[cc + 1]):
                            j = order[q]
                            if j <= i:
                                continue
                            dx = x[j, 0] - x[i, 0]
                            if periodic:
                                dx -= Lx * round(dx / Lx)
                            dy = x[j, 1] - x[i, 1]
                            dz = x[j, 2] - x[i, 2]
                            cut = r[i] + r[j] + skin
                            if dx * dx + dy * dy + dz * dz < cut * cut:
                                if fill == 1:
                                    pi[npair] = i
                                    pj[npair] = j
                                npair += 1
                    cc = jx * ny + jy
                    for q in range(rstart[cc], rstart[cc + 1]):
                        k = rorder[q]
                        dx = x[i, 0] - rods[k, 0]
                        if periodic:
                            dx -= Lx * round(dx / Lx)
                        dy = x[i, 1] - rods[k, 1]
                        cut = r[i] + rod_r + skin
                        if dx * dx + dy * dy < cut * cut:
                            if fill == 1:
                                ri[nrod] = i
                                rk[nrod] = k
                            nrod += 1
        counts[0] = npair
        counts[1] = nrod
    return pi, pj, ri, rk


@njit(cache=True)
def _sweep(x, r, mode, Lx, geo, rods, rod_r, pi, pj, ri, rk, disp):
    """One Jacobi sweep over the Verlet lists: fill disp (N, 3) with the displacements that remove overlaps (half
    the overlap to each sphere of a pair, the full overlap against a wall or rod); return the largest overlap [m].

    mode 0 (window): periodic x of length Lx; walls y >= geo[0], y <= geo[1] (base planes), |z| <= geo[2].
    mode 1 (track): distance rho from the spine segment (0,0)-(geo[3],0) within [geo[0], geo[1]], |z| <= geo[2].
    Rods: cylinders of radius rod_r along z with axes rods (M, 2); behind the base the sphere is already excluded,
    so the full cylinder acts like the exposed half. r: (N,) effective radii [m]."""
    n = x.shape[0]
    periodic = mode == 0
    worst = 0.0
    disp[:, :] = 0.0
    for p in range(pi.shape[0]):
        i = pi[p]
        j = pj[p]
        dx = x[j, 0] - x[i, 0]
        if periodic:
            dx -= Lx * round(dx / Lx)
        dy = x[j, 1] - x[i, 1]
        dz = x[j, 2] - x[i, 2]
        dd = dx * dx + dy * dy + dz * dz
        rs = r[i] + r[j]
        if dd < rs * rs:
            dist = math.sqrt(dd)
            o = rs - dist
            if o > worst:
                worst = o
            if dist > 1e-300:
                f = 0.5 * o / dist
                disp[i, 0] -= f * dx
                disp[i, 1] -= f * dy
                disp[i, 2] -= f * dz
                disp[j, 0] += f * dx
                disp[j, 1] += f * dy
                disp[j, 2] += f * dz
            else:
                disp[j, 0] += 0.5 * o
    for p in range(ri.shape[0]):
        i = ri[p]
        k = rk[p]
        dx = x[i, 0] - rods[k, 0]
        if periodic:
            dx -= Lx * round(dx / Lx)
        dy = x[i, 1] - rods[k, 1]
        rs = r[i] + rod_r
        dd = dx * dx + dy * dy
        if dd < rs * rs and dd > 1e-300:
            dist = math.sqrt(dd)
            o = rs - dist
            disp[i, 0] += o * dx / dist
            disp[i, 1] += o * dy / dist
            worst = max(worst, o)
    for i in range(n):
        # side walls
        o = x[i, 2] + r[i] - geo[2]
        if o > 0:
            disp[i, 2] -= o
            worst = max(worst, o)
        o = -geo[2] - (x[i, 2] - r[i])
        if o > 0:
            disp[i, 2] += o
            worst = max(worst, o)
        # base planes (window) or race-track loops (track)
        if mode == 0:
            o = geo[0] - (x[i, 1] - r[i])
            if o > 0:
                disp[i, 1] += o
                worst = max(worst, o)
            o = x[i, 1] + r[i] - geo[1]
            if o > 0:
                disp[i, 1] -= o
                worst = max(worst, o)
        else:
            qx = min(max(x[i, 0], 0.0), geo[3])
            vx = x[i, 0] - qx
            vy = x[i, 1]
            rho = math.sqrt(vx * vx + vy * vy)
            ex, ey = 0.0, -1.0
            if rho > 1e-300:
                ex, ey = vx / rho, vy / rho
            o = geo[0] - (rho - r[i])
            if o > 0:
                disp[i, 0] += o * ex
                disp[i, 1] += o * ey
                worst = max(worst, o)
            o = rho + r[i] - geo[1]
            if o > 0:
                disp[i, 0] -= o * ex
                disp[i, 1] -= o * ey
                worst = max(worst, o)
    return worst


@njit(cache=True)
def _relax(x, r, mode, Lx, geo, rods, rod_r, lo, h, nx, ny, nz, tol, max_sweeps, patience, skin):
    """Repeat Jacobi sweeps until the largest overlap is below tol [m]. Moves x in place.

    Verlet lists with a skin [m] are rebuilt when the sum of the two largest displacements since the last build
    could exceed it. Stops early when the largest overlap has not dropped below 0.9 of its best value for
    `patience` sweeps (the packing is jammed: the target is not reachable).
    Returns (sweeps done, largest overlap of the last sweep, list builds)."""
    n = x.shape[0]
    disp = np.zeros((n, 3))
    moved = np.zeros(n)
    worst = 0.0
    best = 1e300
    since = 0
    builds = 1
    pi, pj, ri, rk = _neighbours(x, r, mode, Lx, rods, rod_r, lo, h, nx, ny, nz, skin)
    for it in range(max_sweeps):
        worst = _sweep(x, r, mode, Lx, geo, rods, rod_r, pi, pj, ri, rk, disp)
        if worst < tol:
            return it, worst, builds
        if worst < 0.9 * best:
            best = worst
            since = 0
        else:
            since += 1
            if since > patience:
                return it, worst, builds
        m1 = 0.0
        m2 = 0.0
        for i in range(n):
            x[i, 0] += disp[i, 0]
            x[i, 1] += disp[i, 1]
            x[i, 2] += disp[i, 2]
            if mode == 0:
                x[i, 0] -= Lx * math.floor(x[i, 0] / Lx)
            moved[i] += math.sqrt(disp[i, 0] ** 2 + disp[i, 1] ** 2 + disp[i, 2] ** 2)
            if moved[i] > m1:
                m2 = m1
                m1 = moved[i]
            elif moved[i] > m2:
                m2 = moved[i]
        if m1 + m2 > skin:
            pi, pj, ri, rk = _neighbours(x, r, mode, Lx, rods, rod_r, lo, h, nx, ny, nz, skin)
            moved[:] = 0.0
            builds += 1
    return max_sweeps, worst, builds


# ------------------------------------------------------------------ geometry of the region
def _region(scene, t=0.0):
    """(mode, Lx, geo (4,), rods (M, 2), lo (3,), hi (3,)) describing where sphere centres may go [m]."""
    Z = scene.Z
    if scene.kind == "window":
        rods = np.concatenate([np.stack([scene.chain_x(t), np.full(scene.n_chain, scene.Y)], 1),
                               np.stack([scene.stationary_x, np.zeros(scene.n_stationary)], 1)])
        geo = np.array([0.0, scene.Y, 0.5 * Z, 0.0])
        lo = np.array([0.0, -scene.d, -0.5 * Z])
        hi = np.array([scene.Lx, scene.Y + scene.d, 0.5 * Z])
        return 0, scene.Lx, geo, rods, lo, hi
    if scene.kind == "track":
        rods = np.concatenate([scene.chain_rods(t)[0], scene.stationary_xy])
        Ro = scene.R_outer
        geo = np.array([scene.Rc, Ro, 0.5 * Z, scene.L])
        m = scene.d
        lo = np.array([-Ro - m, -Ro - m, -0.5 * Z])
        hi = np.array([scene.L + Ro + m, Ro + m, 0.5 * Z])
        return 1, 0.0, geo, rods, lo, hi
    raise GransegError(f"scene kind '{scene.kind}' is unknown -- fix: use window_scene or track_scene")


def _random_centres(rng, scene, r):
    """Uniform random centres (N, 3) [m] inside the region each sphere's centre may occupy (walls only, not rods).

    r: (N,) radii [m]. Window: direct draws; track: rejection from the bounding box of the loops."""
    N = len(r)
    out = np.empty((N, 3))
    Z = scene.Z
    if scene.kind == "window":
        out[:, 0] = rng.uniform(0.0, scene.Lx, N)
        out[:, 1] = rng.uniform(r, scene.Y - r)
    else:
        from .geometry.track import spine_distance
        Ro, Rc, L = scene.R_outer, scene.Rc, scene.L
        todo = np.arange(N)
        while len(todo):
            xy = np.stack([rng.uniform(-Ro, L + Ro, len(todo)), rng.uniform(-Ro, Ro, len(todo))], 1)
            rho, _ = spine_distance(xy, L)
            ok = (rho >= Rc + r[todo]) & (rho <= Ro - r[todo])
            out[todo[ok], :2] = xy[ok]
            todo = todo[~ok]
    out[:, 2] = rng.uniform(-0.5 * Z + r, 0.5 * Z - r)
    return out


def free_volume(scene):
    """Volume [m^3] of scene.volume not taken by the rods' half cylinders (pi d^2 / 8 per rod and unit depth)."""
    n_rods = scene.n_chain + scene.n_stationary
    return scene.volume - n_rods * math.pi * scene.d ** 2 / 8.0 * scene.Z


def target_counts(case, scene, nu=None):
    """Sphere counts (N_A, N_B) for volume fractions nu = (nu_A, nu_B) of scene.volume (default: the window's
    fully developed fractions for a window, the cell means for the track). Returns ((N_A, N_B), (nu_A, nu_B))."""
    sp = case.species
    if nu is None:
        nu = tuple(s.nu_window for s in sp) if scene.kind == "window" else tuple(s.nu for s in sp)
    try:
        nu = tuple(float(v) for v in nu)
    except (TypeError, ValueError):
        raise CaseError("nu", f"needs two volume fractions (A, B), got {nu!r}", "pass nu=(0.10, 0.30)") from None
    if len(nu) != 2 or any(not math.isfinite(v) or v < 0 for v in nu):
        raise CaseError("nu", f"needs two volume fractions >= 0 (A, B), got {nu}", "pass nu=(0.10, 0.30)")
    if sum(nu) <= 0:
        raise CaseError("nu", "the total volume fraction is zero", "give at least one positive volume fraction")
    counts = tuple(int(round(v * scene.volume / s.volume)) for v, s in zip(nu, sp))
    return counts, nu


def make_initial_state(case, scene, seed=12345, nu=None, fluct=DEFAULT_FLUCT, gap=DEFAULT_GAP,
                       max_sweeps=MAX_SWEEPS, patience=PATIENCE):
    """Non-overlapping binary mixture in `scene` (WindowScene or TrackScene) with a sheared velocity field.

    nu: (nu_A, nu_B) nominal volume fractions (see module doc); default case.species[i].nu_window for a window,
    case.species[i].nu for the track. seed: integer, the state is a pure function of (case, scene, seed, nu, ...).
    fluct: std of every velocity fluctuation component / U (Maxwellian, same for both species).
    gap: clearance between spheres and from walls / smaller radius. max_sweeps, patience: relaxation limits (stop
    after patience sweeps without progress).
    Velocity: the mean flow runs along the chain, linear from 0 at the stationary rod axes to U at the chain rod
    axes (window: u_x = U y / Y; track: along the loop tangent, U (R_outer - rho) / Y); zero spin.
    Raises CaseError (field 'nu') if the spheres cannot be placed without overlap.
    """
    t_start = time.perf_counter()
    (nA, nB), nu = target_counts(case, scene, nu)
    if not (fluct >= 0):
        raise CaseError("fluct", f"must be >= 0, got {fluct}", "use e.g. 0.1 (fraction of U)")
    rA, rB = case.species[0].radius, case.species[1].radius
    g = gap * min(rA, rB)
    if not (g >= 0):
        raise CaseError("gap", f"must be >= 0, got {gap}", "use e.g. 0.01 (fraction of the smaller radius)")
    rng = np.random.default_rng(int(seed))
    species = np.concatenate([np.zeros(nA, np.int8), np.ones(nB, np.int8)])
    rng.shuffle(species)
    radius = np.where(species == 0, rA, rB).astype(float)
    N = len(radius)
    mode, Lx, geo, rods, lo, hi = _region(scene)
    rod_r = 0.5 * scene.d
    # effective radii carry half the clearance; walls and rods are then at >= gap from the true surface
    r_eff = radius + 0.5 * g
    x = _random_centres(rng, scene, r_eff)
    skin = SKIN * min(rA, rB)
    h = (max(2.0 * r_eff.max(), r_eff.max() + rod_r + 0.5 * g) + skin) * 1.0001
    if mode == 0:
        nx = max(1, int(Lx // h))
    else:
        nx = max(1, int(math.ceil((hi[0] - lo[0]) / h)))
    ny = max(1, int(math.ceil((hi[1] - lo[1]) / h)))
    nz = max(1, int(math.ceil((hi[2] - lo[2]) / h)))
    # walls keep the full clearance: shift them inward by g/2 on top of the g/2 already in r_eff
    walls_eff = geo + np.array([0.5 * g, -0.5 * g, -0.5 * g, 0.0])
    tol = 0.1 * g if g > 0 else 1e-9 * min(rA, rB)
    sweeps, worst, builds = _relax(x, r_eff, mode, Lx, walls_eff, rods, rod_r + 0.5 * g, lo, h, nx, ny, nz, tol,
                                   int(max_sweeps), int(patience), skin)
    if worst >= tol:
        nu_tot = sum(nu)
        # name what the user can change: the case fields (max_sweeps is an argument of this function, no setting)
        field = "nu_window" if scene.kind == "window" else "nu"
        raise CaseError("nu", f"could not place {nA} + {nB} spheres without overlap at nu = {nu_tot:.3f} "
                        f"(after {sweeps} sweeps the largest overlap is {worst * 1e6:.1f} um)",
                        f"lower the case's volume fractions (species.A.{field} and species.B.{field}; the rods and "
                        "walls leave less room than random close packing of the nominal volume)"
                        + ("" if max_sweeps == MAX_SWEEPS else f", or pass a larger max_sweeps than {max_sweeps}"))
    # velocities: linear shear along the chain plus Maxwellian fluctuations
    U = case.U
    v = rng.normal(0.0, fluct * U, size=(N, 3))
    if scene.kind == "window":
        v[:, 0] += U * np.clip(x[:, 1] / scene.Y, 0.0, 1.0)
    else:
        from .geometry.track import spine_distance
        rho, e = spine_distance(x[:, :2], scene.L)
        speed = U * np.clip((scene.R_outer - rho) / scene.Y, 0.0, 1.0)
        v[:, 0] += -e[:, 1] * speed
        v[:, 1] += e[:, 0] * speed
    omega = np.zeros((N, 3))
    vol = np.array([case.species[0].volume, case.species[1].volume])
    achieved = [float(np.sum(species == k) * vol[k] / scene.volume) for k in (0, 1)]
    vfree = free_volume(scene)
    meta = {
        "scene": scene.kind, "seed": int(seed), "method": "random placement + Jacobi overlap relaxation",
        "n": [int(nA), int(nB)], "nu_target": list(nu), "nu_achieved": achieved,
        "nu_total": float(sum(achieved)),
        "nu_free_volume": [float(a * scene.volume / vfree) for a in achieved],
        "volume_m3": float(scene.volume), "free_volume_m3": float(vfree),
        "gap_m": float(g), "sweeps": int(sweeps), "list_builds": int(builds), "max_residual_overlap_m": float(worst),
        "fluct_over_U": float(fluct), "seconds": time.perf_counter() - t_start,
    }
    return State(x=x, v=v, omega=omega, species=species, radius=radius, id=np.arange(1, N + 1, dtype=np.int64),
                 meta=meta)


def clearances(state, scene, t=0.0):
    """Smallest clearances [m] of a state: dict with 'pairs' (min over pairs of distance - r_i - r_j, periodic in x
    for a window), 'walls' (base planes or loops and side walls) and 'rods' (distance to a rod axis - d/2 - r)."""
    from scipy.spatial import cKDTree
    x, r = state.x, state.radius
    mode, Lx, geo, rods, lo, hi = _region(scene, t)
    if mode == 0:
        xx = x.copy()
        xx[:, 0] = np.mod(xx[:, 0], Lx)
        span = hi - lo
        box = np.array([Lx, 10 * span[1] + 1.0, 10 * span[2] + 1.0])
        tree = cKDTree(xx - [0.0, lo[1], lo[2]], boxsize=box)
    else:
        tree = cKDTree(x)
    pairs = tree.query_pairs(2.0 * r.max() + 1e-6, output_type="ndarray")
    if len(pairs):
        dv = x[pairs[:, 1]] - x[pairs[:, 0]]
        if mode == 0:
            dv[:, 0] -= Lx * np.round(dv[:, 0] / Lx)
        pair_gap = float(np.min(np.linalg.norm(dv, axis=1) - r[pairs[:, 0]] - r[pairs[:, 1]]))
    else:
        pair_gap = math.inf
    side = np.minimum(0.5 * scene.Z - (x[:, 2] + r), (x[:, 2] - r) + 0.5 * scene.Z)
    if mode == 0:
        base = np.minimum(x[:, 1] - r, scene.Y - (x[:, 1] + r))
    else:
        from .geometry.track import spine_distance
        rho, _ = spine_distance(x[:, :2], scene.L)
        base = np.minimum(rho - r - scene.Rc, scene.R_outer - rho - r)
    rtree = cKDTree(rods)
    dist, _ = rtree.query(np.column_stack([np.mod(x[:, 0], Lx) if mode == 0 else x[:, 0], x[:, 1]]))
    rod_gap = dist - r - 0.5 * scene.d
    if mode == 0:   # periodic images of the rods
        for shift in (-Lx, Lx):
            dd, _ = rtree.query(np.column_stack([np.mod(x[:, 0], Lx) + shift, x[:, 1]]))
            rod_gap = np.minimum(rod_gap, dd - r - 0.5 * scene.d)
    return {"pairs": pair_gap, "walls": float(min(side.min(), base.min())), "rods": float(rod_gap.min())}
