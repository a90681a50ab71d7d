"""The closed chain path of the race track and its rods, as pure geometry: the loop of whole pitches, rod arc
lengths and positions at any time, the four sections (two straights, two arcs) a rigid mover can carry and which
rod slot each section drives during a pitch, plus two facts about rods modelled for an engine (a rod as a column of
spheres; whether a grain reaches the base behind a row of rods).

Track coordinates (docs/contracts.md): sprocket axes at (0, 0) and (L, 0), chain rod axes on the stadium of radius
Rc around them, counter-clockwise seen from +z; arc length s = 0 at (0, -Rc), the lower straight is s in [0, L).
Chain rod k sits at s_k(t) = (k + 1/2) p + U t (mod n p).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import GransegError
from .loop import loop_frame
from .track import track_scene

__all__ = ["ChainLoop", "chain_loop", "sphere_column_ridge", "base_reachable"]


@dataclass(frozen=True)
class ChainLoop:
    """The closed chain path and its rods.

    L: straight length = distance between sprocket axes [m]; Rc: chain-axis radius [m]; pitch: p = d + s_chain [m];
    n_rods: number of rods, n p = 2 L + 2 pi Rc exactly; U: chain speed [m/s].
    """
    L: float
    Rc: float
    pitch: float
    n_rods: int
    U: float

    @property
    def perimeter(self):
        """Loop length n p [m]."""
        return self.n_rods * self.pitch

    @property
    def tau(self):
        """Pitch time p / U [s]."""
        return self.pitch / self.U

    @property
    def bounds(self):
        """Arc lengths (5,) [m] of the section boundaries: lower straight, right arc, upper straight, left arc."""
        L, a = self.L, math.pi * self.Rc
        return np.array([0.0, L, L + a, 2 * L + a, 2 * L + 2 * a])

    def s0(self):
        """Rod arc lengths at t = 0, (n,) [m]: (k + 1/2) p."""
        return (np.arange(self.n_rods) + 0.5) * self.pitch

    def s_at(self, t):
        """Rod arc lengths at time t [s], (n,) [m], in [0, perimeter)."""
        return np.mod(self.s0() + self.U * t, self.perimeter)

    def section_of(self, s):
        """Section index 0..3 of arc lengths s (any shape) [m]."""
        s = np.mod(np.asarray(s, float), self.perimeter)
        return np.clip(np.searchsorted(self.bounds, s, side="right") - 1, 0, 3)

    def xy(self, s):
        """Points on the path at arc lengths s, shape s.shape + (2,) [m] (exact stadium, geometry.loop_frame)."""
        return loop_frame(s, self.L, self.Rc)[0]

    def outward(self, s):
        """Unit outward normals (towards the grains) at arc lengths s, shape s.shape + (2,)."""
        return loop_frame(s, self.L, self.Rc)[2]

    def positions(self, t):
        """Exact rod axis positions at time t [s], (n, 2) [m]."""
        return self.xy(self.s_at(t))

    def slot_sections(self):
        """Section index driving each rod slot i in 0..n-1 during a pitch, (n,) int."""
        return self.section_of((np.arange(self.n_rods) + 1.0) * self.pitch)

    def slot_ranges(self):
        """Cyclic slot range of each section: (4, 2) int rows (lo_j, len_j); section j drives the slots
        lo_j, lo_j + 1, ..., lo_j + len_j - 1 (mod n). Slot i holds the rod at s = (i + 1/2) p at a pitch start and
        goes to the section holding s + p/2, where the rod is half-way through the pitch."""
        sec = self.slot_sections()
        out = np.zeros((4, 2), dtype=int)
        for j in range(4):
            idx = np.flatnonzero(sec == j)
            if idx.size == 0:
                raise GransegError(f"chain section {j} holds no rod; fix: a longer straight or larger radius")
            starts = [i for i in idx if sec[(i - 1) % self.n_rods] != j]
            if len(starts) != 1:
                raise GransegError("chain sections are not contiguous along the loop (internal error)")
            out[j] = (starts[0], idx.size)
        return out

    def driven_positions(self, t):
        """Rod positions produced by the section movers at time t [s] (rigid motion of each rod with the section it
        was assigned at the last renewal), (n, 2) [m]: the design's path, exact except for junction rods. At a whole
        number of pitches t = c tau (c >= 1) it returns the state just before that renewal, which is what a dump
        written at the last step of a pitch run shows; the renewal then snaps every rod to `positions(t)`."""
        c = max(0, math.ceil(t / self.tau - 1e-9) - 1)
        dt = t - c * self.tau
        s_start = np.mod(self.s0() + c * self.pitch, self.perimeter)
        sec = self.section_of(s_start + 0.5 * self.pitch)
        p0 = self.xy(s_start)
        out = p0.copy()
        d = self.U * dt
        L, R = self.L, self.Rc
        out[sec == 0, 0] += d
        out[sec == 2, 0] -= d
        for j, cx in ((1, L), (3, 0.0)):
            m = sec == j
            ang = d / R
            dx, dy = p0[m, 0] - cx, p0[m, 1]
            out[m, 0] = cx + dx * math.cos(ang) - dy * math.sin(ang)
            out[m, 1] = dx * math.sin(ang) + dy * math.cos(ang)
        return out


def chain_loop(case, scene=None):
    """The ChainLoop of a track scene (`granseg.geometry.track_scene(case)` if scene is None): its Rc already makes
    the loop a whole number of pitches, which is checked here because every renewal relies on it."""
    scene = track_scene(case) if scene is None else scene
    L, Rc, p, n = float(scene.L), float(scene.Rc), float(scene.chain_pitch), int(scene.n_chain)
    if abs(n * p - (2 * L + 2 * math.pi * Rc)) > 1e-9 * n * p:
        raise GransegError(f"track scene: the loop 2L + 2 pi Rc = {2 * L + 2 * math.pi * Rc:.9g} m is not a whole "
                           f"number of chain pitches ({n} x {p} m); fix: build the scene with "
                           "granseg.geometry.track_scene, which adjusts Rc")
    s0 = np.asarray(scene.chain_s0, float)
    if s0.shape != (n,) or np.max(np.abs(s0 - (np.arange(n) + 0.5) * p)) > 1e-9 * p:
        raise GransegError("track scene: chain rods are not at s_k = (k + 1/2) p, which the chain renewal assumes; "
                           "fix: build the scene with granseg.geometry.track_scene")
    return ChainLoop(L=L, Rc=Rc, pitch=p, n_rods=n, U=float(scene.U))


def sphere_column_ridge(d, spacing, r):
    """Ridges of a rod modelled as a column of spheres of diameter d [m] spaced `spacing` [m] on its axis, as felt
    by a grain of radius r [m]: the grain centre touching the column moves on spheres of radius d/2 + r, so over the
    saddle between two spheres it dips by h = (d/2 + r) - sqrt((d/2 + r)^2 - (spacing/2)^2) [m] below the cylinder
    of radius d/2 + r, and the contact normal tilts out of the rod's cross-section plane by up to
    asin((spacing/2) / (d/2 + r)) [rad]. Returns (h, tilt)."""
    a = 0.5 * d + r
    half = 0.5 * spacing
    return a - math.sqrt(max(0.0, a * a - half * half)), math.asin(min(1.0, half / a))


def base_reachable(d, s, r):
    """True if a grain of radius r [m] can touch the base plane behind a row of rods of diameter d [m] with edge
    gap s [m]: resting on two neighbouring rods its centre is sqrt((d/2 + r)^2 - ((d + s)/2)^2) above the axes."""
    h2 = (0.5 * d + r) ** 2 - (0.5 * (d + s)) ** 2
    return h2 < r * r
