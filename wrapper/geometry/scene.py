"""Scenes as typed, rebuildable values: one object per geometry that every consumer asks instead of switching on
its kind (initial states, meshes, renders, analysis, engines).

`Scene` is the base class and the registry: each subclass names its `kind` (the record's "kind" field) and is
found by `Scene.build(kind, case)` and `Scene.from_dict(record)`. A scene answers, in metres and seconds:

* what it is: `to_dict()` / `Scene.from_dict(d)` (exact round trip), `volume`, `free_volume`, `impact_keys`
  (the wall keys of the case its boundaries use), `default_nu(case)`;
* where grains go: `packing(t)` (the region an initial state is relaxed in), `sample_centres(rng, r)`,
  `shear_velocity(x)` (the reference flow through the gap);
* what is observed: `observation` (an `Observation`) and `to_observation(x)`;
* what it looks like: `boundary_meshes(t)` (the one named set of boundary meshes), `bounds`, `period` and
  `picture(t)` (what a picture draws, as plain arrays).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GransegError, RunDirError

# wall codes of a Packing: what confines the centres across y
WALLS_NONE = 0        # nothing (periodic in y)
WALLS_PLANES = 1      # base planes y = geo[0] and y = geo[1]
WALLS_LOOPS = 2       # race-track loops: distance from the spine (0,0)-(geo[3],0) within [geo[0], geo[1]]


@dataclass(frozen=True)
class Observation:
    """The observation frame: x along the flow in [x_lo, x_hi) [m], y across the gap from the stationary rod axes
    (0) to the chain rod axes (Y) [m], z in [-Z/2, Z/2] with +Z/2 the camera side; period: Lx [m] of a frame
    periodic along x, None otherwise; y_period: Y [m] of a frame periodic across y too (the box), None otherwise."""
    x_lo: float
    x_hi: float
    Y: float
    Z: float
    period: float | None
    y_period: float | None = None

    @property
    def x_range(self):
        return (self.x_lo, self.x_hi)

    @property
    def cross_section(self):
        """Area [m^2] of a slab face of the averaged region: its length in x times the depth Z."""
        return (self.x_hi - self.x_lo) * self.Z


@dataclass(frozen=True, eq=False)
class Packing:
    """Region an initial state is relaxed in (numba kernels of granseg.initial take its arrays).

    periodic (3,) int64: 1 for a periodic axis, of period L[axis] [m] (lo = 0 on that axis); lo, hi (3,) [m]: the
    box the cell lists cover; walls: WALLS_NONE / WALLS_PLANES / WALLS_LOOPS with geo (4,) [m] (see the codes);
    side_walls: |z| <= geo[2]; rods (M, 2) [m]: rod axes along z, diameter rod_d [m]."""
    periodic: np.ndarray
    L: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    walls: int
    side_walls: bool
    geo: np.ndarray
    rods: np.ndarray
    rod_d: float


@dataclass(frozen=True, eq=False)
class Piece:
    """One thing a picture draws. role: "rod", "wall", "glass", "line" or "marker" (the renderer's colours);
    shape and data: "rods" (axes (n,2), tangents (n,2), normals (n,2), d, Z) half cylinders of diameter d [m] along
    z in [-Z/2, Z/2] bulging along the normals;
    "mesh" (V, F) a surface; "outline" (V, F) the free edges of a surface; "box" (x0, x1, y0, y1, z0, z1) [m]; "rect" (origin, u, v) (3,) each [m], a quad outline."""
    name: str
    role: str
    shape: str
    data: tuple


class Scene:
    """Base class and registry of scenes (see the module doc). Subclasses are frozen dataclasses that set `kind`."""
    kind = None
    #: wall keys (granseg.cases.WALL_KEYS order) of the boundaries this scene has
    impact_keys = ()
    #: names of the pieces of `picture` that move with the chain (redrawn every frame)
    moving_pieces = ()
    #: one-line description shown under pictures
    caption = ""
    #: where pictures look from (the camera looks towards -z)
    view = "seen through the glass wall z = +Z/2, +x to the right"
    #: default picture width [px]
    picture_width = 1200
    _kinds = {}

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.__dict__.get("kind"):
            Scene._kinds[cls.kind] = cls

    # ---- registry ----
    @staticmethod
    def kinds():
        """The scene kinds known, in registration order."""
        return tuple(Scene._kinds)

    @staticmethod
    def build(kind, case, n_periods=None):
        """The scene of kind `kind` ("window", "track", "box") for `case`; n_periods: window length in common rod
        periods where the kind uses it. Unknown kind: GransegError naming the kinds."""
        cls = Scene._kinds.get(kind)
        if cls is None:
            raise GransegError(f"unknown scene '{kind}'; choose {', '.join(repr(k) for k in Scene.kinds())}")
        return cls.from_case(case, n_periods=n_periods)

    @classmethod
    def from_case(cls, case, n_periods=None):
        raise NotImplementedError

    @staticmethod
    def from_dict(d):
        """The scene object recorded as `d` (a dict written by `to_dict`). RunDirError naming the fix when the
        record is not a scene this granseg can rebuild."""
        if not isinstance(d, dict) or not d:
            raise RunDirError("the run record holds no scene geometry -- fix: rerun the case with `granseg run`")
        kind = d.get("kind")
        if kind is None and {"Lx", "chain_x0", "stationary_x"} <= set(d):
            kind = "window"         # records written before the kind was stored
        cls = Scene._kinds.get(kind)
        if cls is None:
            raise RunDirError(f"the run record's scene kind {kind!r} is unknown (this granseg knows "
                              f"{', '.join(Scene.kinds())}) -- fix: open the run with the granseg that wrote it")
        try:
            return cls._from_record(d)
        except (KeyError, TypeError, ValueError) as exc:
            raise RunDirError(f"the run record's {kind} scene lacks a valid field ({exc!r}); it was written by an "
                              "incompatible granseg -- fix: rerun the case") from None

    @classmethod
    def _from_record(cls, d):
        raise NotImplementedError

    def to_dict(self):
        raise NotImplementedError

    # ---- volumes and fractions ----
    @property
    def n_rods(self):
        """Number of rods on the boundaries."""
        return 0

    @property
    def free_volume(self):
        """Volume [m^3] of scene.volume not taken by the rods' half cylinders (pi d^2 / 8 per rod and unit depth)."""
        if not self.n_rods:
            return self.volume
        import math
        return self.volume - self.n_rods * math.pi * self.d ** 2 / 8.0 * self.Z

    def default_nu(self, case):
        """Default volume fractions of an initial state and the species field they come from:
        ((nu_A, nu_B), field name). The window's fully developed fractions unless a scene says otherwise."""
        return tuple(s.nu_window for s in case.species), "nu_window"

    # ---- initial states ----
    def packing(self, t=0.0):
        raise NotImplementedError

    def sample_centres(self, rng, r):
        raise NotImplementedError

    def shear_velocity(self, x):
        """Reference flow [m/s] at positions x (N, 3) [m]: (N, 3); zero unless a boundary moves."""
        return np.zeros((len(x), 3))

    # ---- observation ----
    @property
    def observation(self):
        raise NotImplementedError

    def to_observation(self, x):
        """Positions x (N, 3) [m] in the observation frame and the mask (N,) of the spheres in the averaged
        region: (x_obs (M, 3), mask (N,)), x_obs = the mapped positions of the masked spheres."""
        raise NotImplementedError

    def loop_geometry(self):
        """(L, Rc, Y, Z) [m] of the scene's race-track loop, for the flow development along it (Fig 3); only
        scenes with a loop have one."""
        raise RunDirError(f"this is a '{self.kind}' run; flow development needs a full-track run "
                          "-- fix: granseg run CASE --scene track")

    # ---- pictures and meshes ----
    def boundary_meshes(self, t=0.0, n_arc=None, n_z=None, max_edge=None):
        """The boundaries at time t [s]: dict name -> (V (k, 3) [m], F (m, 3) int64), normals facing the grains."""
        return {}

    @property
    def bounds(self):
        """(x0, x1, y0, y1, z0, z1) [m] of what a picture of the scene shows."""
        raise NotImplementedError

    def picture(self, t=0.0):
        """What a picture of the scene draws at time t [s]: a list of Piece."""
        return []

    def describe(self):
        """Lines (str) describing the scene's rods and bumpiness for the user (after its notes)."""
        return []


def bumpiness_lines(items):
    """'bumpiness theta (eq 21)' lines for (name, theta [rad]) pairs."""
    return [f"  bumpiness theta (eq 21) {key:24s} {th * 57.29577951308232:7.3f} deg" for key, th in items]


def mesh_knobs(n_arc, n_z, max_edge):
    """Mesh settings with the defaults of granseg.geometry.mesh filled in."""
    from . import mesh
    return (mesh.DEFAULT_N_ARC if n_arc is None else n_arc, mesh.DEFAULT_N_Z if n_z is None else n_z,
            mesh.DEFAULT_MAX_EDGE if max_edge is None else max_edge)
