"""Flow development along the race track (Fig 3): cross-sectional averaged solid volume fraction versus the
abscissa along the cell, for full-track runs.

Track coordinates (docs/contracts.md): sprocket axes at (0, 0) and (L, 0); the lower straight (chain rod axes at
y = -Rc, stationary rod axes at y = -(Rc + Y)) carries the flow along +x; the chain runs counter-clockwise seen
from +z. The abscissa s follows the flow along the mid-line of the channel (radius Rm = Rc + Y/2 around the
sprockets), starting at the upstream sprocket axis of the lower straight (x = 0, the paper's origin of x1 and x2):

    lower straight  s = x                                 0 <= s < L
    right bend      s = L + Rm (theta + pi/2)            theta = atan2(y, x - L) in [-pi/2, pi/2)
    upper straight  s = L + pi Rm + (L - x)
    left bend       s = 2 L + pi Rm + Rm (theta - pi/2)  theta = atan2(y, x) in [pi/2, 3 pi/2)

A bin of length ds along the mid-line holds the volume Y Z ds, exactly also in the bends (annular sector between
Rc and Rc + Y). Volume fractions count whole spheres by their centres (bins are many radii long).
"""

import numpy as np
import pandas as pd

from .profiles import AnalysisError
from .stats import jackknife

SECTIONS = ("lower straight", "right bend", "upper straight", "left bend")


def track_abscissa(x, y, L, Rc, Y):
    """Abscissa s [m] along the channel mid-line and section index (0-3, see SECTIONS) of points (x, y) [m].

    x, y: (N,) track coordinates. Points outside the channel (radially or transversally beyond Y/2 of the
    mid-line by more than Y) get section -1.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    Rm = Rc + 0.5 * Y
    s = np.full(x.shape, np.nan)
    sec = np.full(x.shape, -1, dtype=np.int64)
    straight = (x >= 0) & (x < L)
    lower = straight & (y < 0)
    upper = straight & (y >= 0)
    s[lower], sec[lower] = x[lower], 0
    s[upper], sec[upper] = L + np.pi * Rm + (L - x[upper]), 2
    right = x >= L
    th = np.arctan2(y[right], x[right] - L)
    s[right], sec[right] = L + Rm * (th + 0.5 * np.pi), 1
    left = x < 0
    th = np.mod(np.arctan2(y[left], x[left]), 2 * np.pi)
    s[left], sec[left] = 2 * L + np.pi * Rm + Rm * (th - 0.5 * np.pi), 3
    # distance from the mid-line: reject points far outside the channel (escaped spheres)
    dist = np.where(straight, np.abs(np.abs(y) - Rm),
                    np.where(right, np.hypot(x - L, y) - Rm, np.hypot(x, y) - Rm))
    bad = np.abs(dist) > Y
    sec[bad] = -1
    s[bad] = np.nan
    return s, sec


class FlowDevelopment:
    """Cross-sectional averaged volume fraction along the track, per species and total.

    Parameters: L, Rc, Y, Z [m] (straight length, chain-axis loop radius, gap, depth); bin_width [m] along the
    mid-line (rounded so that bins tile each section); n_blocks: time blocks for the errors.
    Use ``accumulate(x, species, radius)`` per frame, then ``profile`` (DataFrame).
    """

    def __init__(self, L, Rc, Y, Z, bin_width=0.01, n_blocks=10):
        for name, val in (("L", L), ("Rc", Rc), ("Y", Y), ("Z", Z), ("bin_width", bin_width)):
            if not np.isfinite(val) or val <= 0:
                raise AnalysisError(f"track {name} = {val} must be positive -- fix: check the run's track scene")
        self.L, self.Rc, self.Y, self.Z = float(L), float(Rc), float(Y), float(Z)
        Rm = self.Rc + 0.5 * self.Y
        starts = np.cumsum([0.0, self.L, np.pi * Rm, self.L, np.pi * Rm])
        edges = []
        for a, b in zip(starts[:-1], starts[1:]):
            nb = max(1, int(round((b - a) / bin_width)))
            edges.append(np.linspace(a, b, nb + 1)[:-1])
        self.edges = np.r_[np.concatenate(edges), starts[-1]]
        self.section = np.searchsorted(starts, 0.5 * (self.edges[:-1] + self.edges[1:]), side="right") - 1
        self.n_blocks = int(n_blocks)
        self._vol = []
        self.times = []

    @property
    def perimeter(self):
        """Mid-line length of the loop [m]: 2 L + 2 pi (Rc + Y/2)."""
        return self.edges[-1]

    def accumulate(self, x, species, radius, t=None):
        """Add one frame: x (N,3) [m] track coordinates, species (N,) 0/1, radius (N,) [m]."""
        x = np.asarray(x, dtype=float)
        sp = np.asarray(species).astype(np.int64)
        r = np.asarray(radius, dtype=float)
        s, sec = track_abscissa(x[:, 0], x[:, 1], self.L, self.Rc, self.Y)
        ok = sec >= 0
        nb = self.edges.size - 1
        k = np.clip(np.searchsorted(self.edges, s[ok], side="right") - 1, 0, nb - 1)
        vol = np.bincount(k * 2 + sp[ok], weights=4.0 / 3.0 * np.pi * r[ok] ** 3, minlength=2 * nb).reshape(nb, 2)
        self._vol.append(vol)
        self.times.append(np.nan if t is None else float(t))
        return self

    def _q(self, s):
        V = self.Y * self.Z * np.diff(self.edges)[:, None] * s["_nframes"]
        nu = s["vol"] / V
        return {"nu_A": nu[:, 0], "nu_B": nu[:, 1], "nu": nu.sum(1)}

    @property
    def profile(self):
        """DataFrame per bin: s_lo, s_hi, s [m], s_over_L, section, x [m] (track x in the straights, NaN in the
        bends), nu, nu_A, nu_B and their "_se" block-jackknife errors."""
        if not self._vol:
            raise AnalysisError("no frames accumulated -- fix: call accumulate() with track frames first")
        pf = {"vol": np.asarray(self._vol), "_nframes": np.ones(len(self._vol))}
        est, se = jackknife(pf, self._q, self.n_blocks)
        sc = 0.5 * (self.edges[:-1] + self.edges[1:])
        x = np.where(self.section == 0, sc, np.where(self.section == 2, 2 * self.L + np.pi * (self.Rc + self.Y / 2)
                                                      - sc, np.nan))
        d = {"s_lo": self.edges[:-1], "s_hi": self.edges[1:], "s": sc, "s_over_L": sc / self.L,
             "section": [SECTIONS[i] for i in self.section], "x": x}
        for k in ("nu", "nu_A", "nu_B"):
            d[k] = est[k]
            d[k + "_se"] = se[k]
        return pd.DataFrame(d)
