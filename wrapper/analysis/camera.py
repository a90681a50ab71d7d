"""Virtual camera: the paper's imaging and strip statistics reproduced on simulated frames (sections 4 and 5).

What the camera sees (section 5): only spheres whose centres lie within a depth of about r_AB of the window
(the camera-side wall at z = +Z/2) are visible. Positions are sampled at the camera frame rate F (Table 2);
the simulated velocities are ignored. A visible sphere's velocity (x and y components) comes from its displacement
between two consecutive camera frames, and a sphere that moved more than its radius is not tracked (section 4).
The observed region (image_width, 25 mm, across y, centred in the gap) is cut into ten strips. Per strip, the area
fraction of each species' projected disks (circles of radius r about the visible centres) intersecting the strip is
substituted for nu in eq 28 to get phi, as the vision software does (section 4).
"""

import numpy as np
import pandas as pd

from .geometry import disk_strip_areas
from .profiles import AnalysisError, SPECIES, relative_number_fraction
from .stats import jackknife, steadiness

CAMERA_QUANTITIES = ("area_fraction", "phi", "u_over_U", "uy_over_U", "ux_rms_over_U", "uy_rms_over_U")


def camera_strip_edges(Y, image_width, n_strips=10):
    """(n_strips+1,) strip edges [m]: the image_width-wide observed band centred in the gap [0, Y]."""
    if not 0 < image_width <= Y:
        raise AnalysisError(f"cell.image_width = {image_width} m must be in (0, Y = {Y} m] -- fix: the case's "
                            "cell.image_width (paper: 25 mm)")
    if int(n_strips) < 1:
        raise AnalysisError(f"n_strips = {n_strips} must be >= 1 -- fix: use 10 as in the paper")
    return np.linspace(0.5 * (Y - image_width), 0.5 * (Y + image_width), int(n_strips) + 1)


class VirtualCamera:
    """Strip statistics of the visible spheres, as the paper's vision software computes them.

    Parameters
    ----------
    edges : (M+1,) strip edges [m] across window y (camera_strip_edges).
    x_range : (x_lo, x_hi) [m] of the imaged region along the flow (window: (0, Lx)); centres outside are not seen.
    wall_z : z [m] of the camera-side wall (+Z/2); depth : visibility depth [m] (paper: about r_AB); a sphere is
        visible when wall_z - depth <= z_centre.
    F : camera frame rate [Hz]; U : boundary speed [m/s]; radii : (r_A, r_B) [m] for eq 28; masses (m_A, m_B) [kg]
        for the mixture velocity (eq 3); Y : gap [m] for y/Y.
    period : x period [m] for displacements of a periodic window (minimum image), None for the track.
    n_blocks : time blocks for the jackknife errors.
    min_count : fewest tracked displacements in a strip for its velocity statistics (else NaN).
    strict : if True, images not 1/F apart raise AnalysisError; if False such a gap only breaks the tracking
        (no velocities across it; counted in ``gaps``).

    Feed frames in time order, exactly 1/F apart, with ``accumulate(t, x, species, radius, ids)``.
    """

    def __init__(self, edges, x_range, wall_z, depth, F, U, radii, masses, Y, period=None, n_blocks=10, strict=True,
                 min_count=10):
        self.edges = np.asarray(edges, dtype=float)
        self.x_lo, self.x_hi = float(x_range[0]), float(x_range[1])
        if self.x_hi <= self.x_lo:
            raise AnalysisError(f"camera x_range {x_range} is empty -- fix: pass (x_lo, x_hi) with x_hi > x_lo")
        for name, val in (("depth", depth), ("F", F), ("U", U), ("Y", Y)):
            if not np.isfinite(val) or val <= 0:
                raise AnalysisError(f"camera {name} = {val} must be positive -- fix: check the case (Table 2)")
        self.wall_z, self.depth, self.F, self.U, self.Y = float(wall_z), float(depth), float(F), float(U), float(Y)
        self.radii = np.asarray(radii, dtype=float)
        self.masses = np.asarray(masses, dtype=float)
        self.period = None if period is None else float(period)
        self.n_blocks = int(n_blocks)
        self.strict = bool(strict)
        self.min_count = int(min_count)
        self.reset()

    @property
    def n_strips(self):
        return self.edges.size - 1

    @property
    def strip_area(self):
        """(M,) image area of each strip [m^2]."""
        return (self.x_hi - self.x_lo) * np.diff(self.edges)

    def reset(self):
        self._frames = {"area": [], "count": [], "sv": [], "sv2": [], "pairs": [], "lost": []}
        self._prev = None
        self.times = []
        self.gaps = 0

    def _visible(self, x):
        return (x[:, 2] >= self.wall_z - self.depth) & (x[:, 0] >= self.x_lo) & (x[:, 0] < self.x_hi)

    def accumulate(self, t, x, species, radius, ids):
        """Add one camera image. t [s]; x (N,3) [m] window coordinates; species, radius [m], ids: (N,)."""
        x = np.asarray(x, dtype=float)
        sp = np.asarray(species).astype(np.int64)
        r = np.asarray(radius, dtype=float)
        ids = np.asarray(ids).astype(np.int64)
        M = self.n_strips
        vis = self._visible(x)
        xv, spv, rv, idv = x[vis], sp[vis], r[vis], ids[vis]
        area = np.zeros((M, 2))
        if len(xv):
            a = disk_strip_areas(xv[:, 1], rv, self.edges)
            for s in (0, 1):
                area[:, s] = a[spv == s].sum(axis=0)
        count = np.zeros((M, 2))
        sv = np.zeros((M, 2, 2))
        sv2 = np.zeros((M, 2, 2))
        pairs = lost = 0
        gap = False
        if self._prev is not None:
            dt = t - self._prev[0]
            if not abs(dt * self.F - 1.0) < 0.02:
                if self.strict:
                    raise AnalysisError(f"camera frames are {dt * 1e3:.4g} ms apart, the camera needs 1/F = "
                                        f"{1e3 / self.F:.4g} ms -- fix: feed frames sampled at the case's F")
                self.gaps += 1
                gap = True
        if self._prev is not None and not gap:
            t0, x0, id0 = self._prev
            dt = t - t0
            common, i0, i1 = np.intersect1d(id0, idv, assume_unique=True, return_indices=True)
            d = xv[i1, :2] - x0[i0, :2]
            if self.period is not None:      # minimum image across the periodic x boundary
                d[:, 0] -= self.period * np.round(d[:, 0] / self.period)
            ok = np.hypot(d[:, 0], d[:, 1]) <= rv[i1]    # moved more than a radius: not tracked (section 4)
            pairs, lost = int(ok.sum()), int((~ok).sum())
            vel = d[ok] / dt
            ymid = 0.5 * (xv[i1[ok], 1] + x0[i0[ok], 1])
            spk = spv[i1[ok]]
            k = np.searchsorted(self.edges, ymid, side="right") - 1
            good = (k >= 0) & (k < M)
            key = k[good] * 2 + spk[good]
            count = np.bincount(key, minlength=2 * M).reshape(M, 2).astype(float)
            for c in range(2):
                sv[:, :, c] = np.bincount(key, weights=vel[good, c], minlength=2 * M).reshape(M, 2)
                sv2[:, :, c] = np.bincount(key, weights=vel[good, c] ** 2, minlength=2 * M).reshape(M, 2)
        self._prev = (float(t), xv, idv)
        for name, val in (("area", area), ("count", count), ("sv", sv), ("sv2", sv2),
                          ("pairs", np.array([pairs], float)), ("lost", np.array([lost], float))):
            self._frames[name].append(val)
        self.times.append(float(t))
        return self

    @property
    def n_frames(self):
        return len(self.times)

    def _per_frame(self):
        if self.n_frames < 2:
            raise AnalysisError(f"the camera has {self.n_frames} image(s); velocities need at least 2 consecutive "
                                "images -- fix: analyse a longer stretch of the run")
        pf = {k: np.asarray(v) for k, v in self._frames.items()}
        pf["_nframes"] = np.ones(self.n_frames)
        return pf

    def _quantities(self, s):
        nf = s["_nframes"]
        c = s["count"]
        with np.errstate(invalid="ignore", divide="ignore"):
            a = s["area"] / (nf * self.strip_area[:, None])        # area fraction of projected disks
            mean = s["sv"] / c[..., None]
            var = np.maximum(s["sv2"] / c[..., None] - mean ** 2, 0.0)
            few = c < self.min_count                                # too few tracks for statistics
            mean[few] = np.nan
            var[few] = np.nan
            ctot = c.sum(1)
            c_ok = c * ~few
            w = c_ok * self.masses[None, :]                         # eq 3 with counts standing for n
            u_mix = (w[..., None] * np.nan_to_num(mean)).sum(1) / w.sum(1)[:, None]
            var_mix = (c_ok[..., None] * np.nan_to_num(var)).sum(1) / c_ok.sum(1)[:, None]
        abar = s["area"].sum(0) / (nf * self.strip_area.sum())
        phi_A, phi_B = relative_number_fraction(a[:, 0], a[:, 1], abar[0], abar[1], *self.radii)

        def cols(p, q, mix):
            return np.stack([p, q, mix], axis=1)

        return {
            "count": cols(c[:, 0], c[:, 1], ctot),
            "area_fraction": cols(a[:, 0], a[:, 1], a.sum(1)),
            "phi": cols(phi_A, phi_B, np.full(self.n_strips, np.nan)),
            "u_over_U": cols(mean[:, 0, 0], mean[:, 1, 0], u_mix[:, 0]) / self.U,
            "uy_over_U": cols(mean[:, 0, 1], mean[:, 1, 1], u_mix[:, 1]) / self.U,
            "ux_rms_over_U": np.sqrt(cols(var[:, 0, 0], var[:, 1, 0], var_mix[:, 0])) / self.U,
            "uy_rms_over_U": np.sqrt(cols(var[:, 0, 1], var[:, 1, 1], var_mix[:, 1])) / self.U,
        }

    @property
    def strips(self):
        """Tidy DataFrame, one row per strip and species ("A", "B", "mixture"): strip, y_lo, y_hi, y [m], y_over_Y,
        count (tracked displacements), area_fraction, phi (eq 28 with area fractions), u_over_U, uy_over_U,
        ux_rms_over_U, uy_rms_over_U (camera-inferred), each with a "_se" block-jackknife error."""
        pf = self._per_frame()
        est, se = jackknife(pf, self._quantities, self.n_blocks)
        yc = 0.5 * (self.edges[:-1] + self.edges[1:])
        out = []
        for j, label in enumerate(SPECIES + ("mixture",)):
            d = {"strip": np.arange(self.n_strips), "species": label, "y_lo": self.edges[:-1],
                 "y_hi": self.edges[1:], "y": yc, "y_over_Y": yc / self.Y,
                 "count": est["count"][:, j].astype(np.int64)}
            for name in CAMERA_QUANTITIES:
                d[name] = est[name][:, j]
                d[name + "_se"] = se[name][:, j]
            out.append(pd.DataFrame(d))
        return pd.concat(out, ignore_index=True)

    @property
    def tracking(self):
        """dict: tracked displacements, lost (moved more than a radius), and the lost share."""
        pairs = float(np.sum(self._frames["pairs"]))
        lost = float(np.sum(self._frames["lost"]))
        return {"tracked": int(pairs), "lost": int(lost),
                "lost_fraction": lost / (pairs + lost) if pairs + lost else float("nan")}

    @property
    def steadiness(self):
        pf = self._per_frame()
        rows = []
        for j, label in enumerate(SPECIES):
            def fj(s, j=j):
                q = self._quantities(s)
                return {k: q[k][:, j] for k in ("phi", "ux_rms_over_U")}
            for k, r in steadiness(pf, fj, self.n_blocks).items():
                if r["n_points"]:
                    rows.append({"quantity": k, "species": label, **r, "steady": bool(r["rms_z"] < 2.0)})
        return pd.DataFrame(rows, columns=["quantity", "species", "max_abs_z", "rms_z", "n_points", "steady"])
