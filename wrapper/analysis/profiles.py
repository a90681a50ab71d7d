"""Center-averaged transverse profiles across the gap (paper section 3), as a freud-style compute object.

Slices cut the gap across y (window coordinates: y = 0 at the stationary rod axes, y = Y at the chain rod axes).
For every slice and species, over N_j frames and the N_k sphere centres found in the slice ("center averaging",
section 3), the object gives number density, volume fraction (from the exact volume of every sphere inside the
slab, so that layering at the walls is resolved), mean velocities, fluctuation velocities, the species temperature
T_alpha (eq 4's definition), the mixture velocity (eq 3) and temperature (eq 4), and the relative number fraction
phi_alpha (eq 28). Velocities are made dimensionless by U, energies by U^2 m_AB / 2 (dagger quantities).
Standard errors are block-jackknife errors over time (see stats.py).
"""

import numpy as np
import pandas as pd

from ..errors import GransegError
from .geometry import sphere_slab_volumes
from .stats import jackknife, steadiness

SPECIES = ("A", "B")

# quantities written for every row; each also gets a "<name>_se" column
QUANTITIES = (
    "n", "nu", "f", "phi",
    "u_over_U", "uy_over_U", "uz_over_U",
    "ux_rms_over_U", "uy_rms_over_U", "uz_rms_over_U",
    "T_dagger", "sqrtT_over_U",
)


class AnalysisError(GransegError):
    """Invalid analysis settings or input arrays (names the setting and the fix)."""


def slice_edges(y_lo, y_hi, n_slices=None, slice_width=None):
    """Edges (M+1,) [m] of equal slices covering [y_lo, y_hi]: either n_slices, or a width [m] (rounded so the
    slices tile the range exactly)."""
    if y_hi <= y_lo:
        raise AnalysisError(f"slice range: y_hi = {y_hi} m must exceed y_lo = {y_lo} m -- fix: pass y_range=(lo, hi)")
    if slice_width is not None:
        if slice_width <= 0:
            raise AnalysisError(f"slice_width = {slice_width} m must be positive -- fix: pass a width such as 1e-3")
        n_slices = max(1, int(round((y_hi - y_lo) / slice_width)))
    if n_slices is None:
        n_slices = 20
    if int(n_slices) < 1:
        raise AnalysisError(f"n_slices = {n_slices} must be >= 1 -- fix: pass --slices 20 or similar")
    return np.linspace(y_lo, y_hi, int(n_slices) + 1)


def relative_number_fraction(nu_A, nu_B, nubar_A, nubar_B, r_A, r_B):
    """Relative number fractions (phi_A, phi_B) of eq 28 from local and mean volume fractions.

    phi_A = [(r_B/r_A)^3 + nubar_B/nubar_A] / [(r_B/r_A)^3 + nu_B/nu_A] = f_A / fbar_A, and the same with A <-> B.
    nu_A, nu_B: arrays (any shape) of local volume (or, for the camera, area) fractions; nubar_*: scalars.
    Written in the multiplied-out form so that slices empty of one species give phi = 0 rather than a division error.
    """
    nu_A = np.asarray(nu_A, dtype=float)
    nu_B = np.asarray(nu_B, dtype=float)
    nubar_A, nubar_B = np.float64(nubar_A), np.float64(nubar_B)   # numpy scalars: 0/0 -> nan, not an exception
    q = (r_B / r_A) ** 3
    with np.errstate(invalid="ignore", divide="ignore"):
        phi_A = nu_A * (q + nubar_B / nubar_A) / (q * nu_A + nu_B)
        phi_B = nu_B * (1.0 / q + nubar_A / nubar_B) / (nu_B / q + nu_A)
    return phi_A, phi_B


class TransverseProfiles:
    """Center-averaged profiles across y, per species and for the mixture.

    Parameters
    ----------
    edges : (M+1,) slice edges [m] in window y (see slice_edges).
    cross_section : area [m^2] of the slab face, i.e. the length in x times the depth in z of the averaged
        region (Lx * Z for a periodic window). Slab volume = cross_section * slice width.
    U : boundary speed [m/s] (scales velocities).
    masses : (m_A, m_B) [kg]; radii : (r_A, r_B) [m] (eq 28 and the energy scale m_AB/2).
    Y : gap width [m] between rod axes (for y/Y); y_theory_offset : (d + r_AB)/2 [m], so y_th = y - offset.
    n_blocks : contiguous time blocks for the jackknife errors.
    nubar : optional (nubar_A, nubar_B) for eq 28; default the mean of this profile over all slices.
    min_count : fewest centre samples (over all frames) for a slice's velocity statistics and temperature; below
        it they are NaN (a single sample would give a zero spread). The mixture (eqs 3, 4) then uses the sampled
        species only, and is NaN if the slice holds fewer than min_count centres in all.
    y_period : period [m] of a frame periodic across y (the fully periodic box), None otherwise: a sphere cut by
        y = 0 or y = y_period then adds its volume on both sides (centres are expected in [0, y_period)).

    Use ``accumulate(x, v, species, radius)`` once per frame (or ``compute(frames)``), then read ``profiles``
    (tidy DataFrame) and ``steadiness``.
    """

    def __init__(self, edges, cross_section, U, masses, radii, Y, y_theory_offset=0.0, n_blocks=10, nubar=None,
                 min_count=10, y_period=None):
        self.edges = np.asarray(edges, dtype=float)
        if self.edges.ndim != 1 or self.edges.size < 2 or np.any(np.diff(self.edges) <= 0):
            raise AnalysisError("edges must be an increasing 1-D array of at least 2 values -- fix: use slice_edges()")
        for name, val in (("cross_section", cross_section), ("U", U), ("Y", Y)):
            if not np.isfinite(val) or val <= 0:
                raise AnalysisError(f"{name} = {val} must be a positive number -- fix: check the case/scene")
        self.cross_section = float(cross_section)
        self.U = float(U)
        self.masses = np.asarray(masses, dtype=float)
        self.radii = np.asarray(radii, dtype=float)
        self.Y = float(Y)
        self.y_theory_offset = float(y_theory_offset)
        self.n_blocks = int(n_blocks)
        self.nubar = nubar
        self.min_count = int(min_count)
        self.y_period = None if y_period is None else float(y_period)
        self.reset()

    @property
    def n_slices(self):
        return self.edges.size - 1

    @property
    def slab_volume(self):
        """(M,) slab volumes [m^3]."""
        return self.cross_section * np.diff(self.edges)

    def reset(self):
        self._frames = {"count": [], "vol": [], "sv": [], "sv2": []}
        self.times = []

    def accumulate(self, x, v, species, radius, t=None):
        """Add one frame. x, v: (N,3) [m, m/s] in window coordinates (only the spheres of the averaged region);
        species: (N,) 0 = A, 1 = B; radius: (N,) [m]; t: frame time [s] (recorded only)."""
        x = np.asarray(x, dtype=float)
        v = np.asarray(v, dtype=float)
        sp = np.asarray(species).astype(np.int64)
        r = np.asarray(radius, dtype=float)
        n = x.shape[0]
        if x.shape != (n, 3) or v.shape != (n, 3) or sp.shape != (n,) or r.shape != (n,):
            raise AnalysisError(f"frame arrays have inconsistent shapes x{x.shape} v{v.shape} species{sp.shape} "
                                f"radius{r.shape} -- fix: pass x, v as (N,3) and species, radius as (N,)")
        if n and (sp.min() < 0 or sp.max() > 1):
            raise AnalysisError("species must be 0 (A) or 1 (B) -- fix: map species labels to 0/1")
        M = self.n_slices
        y = x[:, 1]
        inside = (y >= self.edges[0]) & (y < self.edges[-1])
        idx = np.where(inside, np.clip(np.searchsorted(self.edges, y, side="right") - 1, 0, M - 1), -1)
        key = idx[inside] * 2 + sp[inside]
        count = np.bincount(key, minlength=2 * M).reshape(M, 2).astype(float)
        sv = np.stack([np.bincount(key, weights=v[inside, c], minlength=2 * M).reshape(M, 2) for c in range(3)], -1)
        sv2 = np.stack([np.bincount(key, weights=v[inside, c] ** 2, minlength=2 * M).reshape(M, 2)
                        for c in range(3)], -1)
        vol = np.zeros((M, 2))
        shifts = (0.0,) if self.y_period is None else (0.0, -self.y_period, self.y_period)
        for shift in shifts:          # periodic across y: the images one period away fill the cut caps
            ys = y + shift
            near = (ys + r > self.edges[0]) & (ys - r < self.edges[-1])
            if np.any(near):
                vs = sphere_slab_volumes(ys[near], r[near], self.edges)
                for s in (0, 1):
                    vol[:, s] += vs[sp[near] == s].sum(axis=0)
        self._frames["count"].append(count)
        self._frames["vol"].append(vol)
        self._frames["sv"].append(sv)
        self._frames["sv2"].append(sv2)
        self.times.append(np.nan if t is None else float(t))
        return self

    def compute(self, frames):
        """Reset, then accumulate an iterable of frames (objects with .x .v .species .radius and optional .t)."""
        self.reset()
        for fr in frames:
            self.accumulate(fr.x, fr.v, fr.species, fr.radius, getattr(fr, "t", None))
        return self

    @property
    def n_frames(self):
        return len(self._frames["count"])

    def _per_frame(self):
        if self.n_frames == 0:
            raise AnalysisError("no frames accumulated -- fix: call accumulate() or compute() with frames first")
        return {k: np.asarray(v) for k, v in self._frames.items()}

    def _nubar(self, sums):
        if self.nubar is not None:
            return float(self.nubar[0]), float(self.nubar[1])
        nf = sums["_nframes"]
        tot = sums["vol"].sum(axis=0) / (nf * self.slab_volume.sum())
        return float(tot[0]), float(tot[1])

    def _quantities(self, sums):
        """All profile quantities from summed per-frame accumulators; arrays (M, 3): columns A, B, mixture."""
        nf = sums["_nframes"]
        c = sums["count"]                                # (M, 2) samples
        V = self.slab_volume[:, None]
        m = self.masses[None, :]
        with np.errstate(invalid="ignore", divide="ignore"):
            n = c / (nf * V)                             # number density [1/m^3]
            nu = sums["vol"] / (nf * V)                  # volume fraction from sphere-slab overlap
            mean = sums["sv"] / c[..., None]             # (M, 2, 3) mean velocities [m/s]
            var = np.maximum(sums["sv2"] / c[..., None] - mean ** 2, 0.0)   # <u'^2> about the slice mean
            T = m / 3.0 * var.sum(-1)                    # T_alpha = (2/3)(1/2) m <|u'|^2>  [J]
            ntot = n.sum(1)
            # velocity statistics of a slice need samples: fewer than min_count centres -> NaN (not 0 spread)
            few = c < self.min_count
            mean[few] = np.nan
            var[few] = np.nan
            T[few] = np.nan
            ok = ~few
            # eq 3: rho_a nu_a = n_a m_a (centre counts, consistent with the centre-averaged velocities)
            rho_nu = n * m * ok
            u_mix = (rho_nu[..., None] * np.nan_to_num(mean)).sum(1) / rho_nu.sum(1)[:, None]
            n_ok = n * ok
            T_mix = (n_ok * np.nan_to_num(T)).sum(1) / n_ok.sum(1)    # eq 4
            var_mix = (n_ok[..., None] * np.nan_to_num(var)).sum(1) / n_ok.sum(1)[:, None]
            f = n / ntot[:, None]
        nubar_A, nubar_B = self._nubar(sums)
        phi_A, phi_B = relative_number_fraction(nu[:, 0], nu[:, 1], nubar_A, nubar_B, *self.radii)
        eps = 0.5 * (self.masses.sum()) * self.U ** 2    # energy scale m_AB U^2 / 2
        empty = ntot == 0
        unsampled = c.sum(1) < self.min_count
        u_mix[unsampled] = np.nan
        T_mix[unsampled] = np.nan
        var_mix[unsampled] = np.nan

        def cols(a, b, mix):
            return np.stack([a, b, mix], axis=1)

        q = {
            "count": cols(c[:, 0], c[:, 1], c.sum(1)),
            "n": cols(n[:, 0], n[:, 1], ntot),
            "nu": cols(nu[:, 0], nu[:, 1], nu.sum(1)),
            "f": cols(f[:, 0], f[:, 1], np.where(empty, np.nan, 1.0)),
            "phi": cols(phi_A, phi_B, np.full(self.n_slices, np.nan)),
            "T_dagger": cols(T[:, 0] / eps, T[:, 1] / eps, T_mix / eps),
        }
        q["sqrtT_over_U"] = np.sqrt(q["T_dagger"])
        for i, name in enumerate(("u_over_U", "uy_over_U", "uz_over_U")):
            q[name] = cols(mean[:, 0, i], mean[:, 1, i], u_mix[:, i]) / self.U
        for i, name in enumerate(("ux_rms_over_U", "uy_rms_over_U", "uz_rms_over_U")):
            q[name] = np.sqrt(cols(var[:, 0, i], var[:, 1, i], var_mix[:, i])) / self.U
        return q

    def _q_with_frames(self, per_frame):
        def fn(sums):
            return self._quantities(sums)
        pf = dict(per_frame)
        pf["_nframes"] = np.ones(len(pf["count"]))
        return pf, fn

    @property
    def profiles(self):
        """Tidy DataFrame: one row per slice and species ("A", "B", "mixture"); columns slice, y_lo, y_hi, y [m],
        y_over_Y, y_th [m] (theory coordinate), count (centre samples), then every name in QUANTITIES and its
        "_se" (block-jackknife standard error): n [1/m^3], nu, f (number fraction), phi (eq 28; NaN for the
        mixture), u_over_U, uy_over_U, uz_over_U (mean velocities / U; mixture by eq 3), ux/uy/uz_rms_over_U
        (sqrt<u'^2>/U), T_dagger = T / (m_AB U^2 / 2) (mixture by eq 4), sqrtT_over_U = sqrt(T_dagger)."""
        pf, fn = self._q_with_frames(self._per_frame())
        est, se = jackknife(pf, fn, self.n_blocks)
        yc = 0.5 * (self.edges[:-1] + self.edges[1:])
        rows = []
        for j, label in enumerate(SPECIES + ("mixture",)):
            d = {
                "slice": np.arange(self.n_slices), "species": label,
                "y_lo": self.edges[:-1], "y_hi": self.edges[1:], "y": yc,
                "y_over_Y": yc / self.Y, "y_th": yc - self.y_theory_offset,
                "count": est["count"][:, j].astype(np.int64),
            }
            for name in QUANTITIES:
                d[name] = est[name][:, j]
                d[name + "_se"] = se[name][:, j]
            rows.append(pd.DataFrame(d))
        return pd.concat(rows, ignore_index=True)

    @property
    def steadiness(self):
        """DataFrame, one row per checked quantity and species: max_abs_z, rms_z, n_points of the drift between the
        first and second half of the frames (z = difference / its standard error), and steady = rms_z < 2
        (pure noise gives rms_z near 1)."""
        pf, fn = self._q_with_frames(self._per_frame())
        names = ("nu", "u_over_U", "sqrtT_over_U", "phi")
        rows = []
        for j, label in enumerate(SPECIES + ("mixture",)):
            def fj(sums, j=j):
                q = fn(sums)
                return {k: q[k][:, j] for k in names}
            res = steadiness(pf, fj, self.n_blocks, names)
            for k, r in res.items():
                if r["n_points"]:
                    rows.append({"quantity": k, "species": label, **r, "steady": bool(r["rms_z"] < 2.0)})
        return pd.DataFrame(rows, columns=["quantity", "species", "max_abs_z", "rms_z", "n_points", "steady"])

    @property
    def mean_volume_fractions(self):
        """(nubar_A, nubar_B) over the whole sliced region (total sphere volume inside / total volume)."""
        pf = self._per_frame()
        sums = {k: v.sum(0) for k, v in pf.items()}
        sums["_nframes"] = float(self.n_frames)
        return self._nubar(sums)
