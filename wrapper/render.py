"""Off-screen pictures and movies of run directories with pyvista (no display, no X server).

Every engine writes the same run directory (docs/contracts.md), so one renderer serves them all: spheres are
drawn as glyphs with their own radii from `frames/frame_NNNNNN.npz`; the boundaries are what the run's scene object
(`RunDir.scene`, a granseg.geometry.Scene) lists in `scene.picture(t)`, built from its boundary meshes:

* window: stationary hemi-cylindrical rods (axes at y = 0) and chain rods (axes at y = Y, moving along +x at U,
  x = x0 + U t mod Lx), the flat base planes behind them, the far aluminium side wall at z = -Z/2 and the outline of
  the camera-side glass wall at z = +Z/2;
* track: the triangulated boundaries (inner base loop, outer bumpy band, side plates), half-disc caps on every rod
  (chain rods advanced by U t along the loop), and the observation window x1..x2 of the lower straight outlined;
* box: the outline of the periodic cell.

In a periodic frame (the scene's observation.period) spheres and rods cut by x = 0 / x = period show on both sides.

The camera looks through the glass wall at z = +Z/2 towards -z, with +x (the flow) to the right and +y up, so in
the window the stationary boundary is at the bottom and the chain at the top.

Head-less rendering: VTK >= 9.4 wheels pick their OpenGL window at run time (X, EGL or OSMesa). Without a
display, `configure_offscreen` selects EGL through Mesa (Debian 12: libegl1 + libegl-mesa0 + libgl1-mesa-dri,
software rasteriser llvmpipe), else OSMesa (libosmesa6), so no X server or Xvfb is needed. Movies: GIF through
Pillow (a matplotlib dependency); MP4 through an `ffmpeg` executable (Debian's ffmpeg on PATH, or the one the
PyPI package imageio-ffmpeg ships), fed raw RGB frames on a pipe.

All lengths are metres, times seconds; images are (height, width, 3) uint8 RGB arrays.
"""
from __future__ import annotations

import ctypes.util
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from .errors import GransegError, RunDirError
from .rundir import RunDir

COLOR_MODES = ("species", "speed")

# Species colours (0 = A, 1 = B): hues far apart and far from the greys of the walls, so both are recognisable in
# print, on screen and by the pixel test (tests/test_render.py).
SPECIES_COLORS = ((0.90, 0.33, 0.05), (0.13, 0.44, 0.80))     # orange, blue (RGB in [0, 1])
ROD_COLOR = (0.62, 0.64, 0.67)          # stainless steel rods and base strips
WALL_COLOR = (0.80, 0.80, 0.80)         # far aluminium side wall
GLASS_COLOR = (0.35, 0.55, 0.60)        # outline of the glass wall
WINDOW_BOX_COLOR = (0.85, 0.10, 0.55)   # observation window x1..x2 drawn on the track
BACKGROUND = (1.0, 1.0, 1.0)
SPEED_CMAP = "viridis"

# Facets per sphere glyph (default; pictures choose it from the sphere size on screen) and per rod half-turn.
SPHERE_RESOLUTION = 16
ROD_RESOLUTION = 12

_VTK_WINDOW_ENV = "VTK_DEFAULT_OPENGL_WINDOW"
_TITLE_PX = 80          # picture rows kept for the title and subtitle
_LEGEND_PX = 70         # picture rows kept for the species legend or the speed scalar bar


class RenderError(GransegError):
    """Rendering is impossible here (no OpenGL back end, no movie encoder) or a render option is invalid."""


# ----------------------------------------------------------------------------------------------------------------
# head-less set-up
# ----------------------------------------------------------------------------------------------------------------
def configure_offscreen():
    """Make pyvista render off-screen without a display and return the VTK window class chosen.

    With a DISPLAY (or WAYLAND_DISPLAY) or an explicit VTK_DEFAULT_OPENGL_WINDOW, VTK's own choice is kept.
    Otherwise EGL is selected when libEGL is installed, else OSMesa; with neither, RenderError names the packages.
    """
    import pyvista as pv
    pv.OFF_SCREEN = True
    if os.environ.get(_VTK_WINDOW_ENV):
        return os.environ[_VTK_WINDOW_ENV]
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return "vtkXOpenGLRenderWindow"
    from vtkmodules.vtkCommonCore import vtkVersion
    if (vtkVersion.GetVTKMajorVersion(), vtkVersion.GetVTKMinorVersion()) < (9, 4):
        raise RenderError(f"VTK {vtkVersion.GetVTKVersion()} cannot choose a head-less OpenGL window at run time and "
                          "there is no display; fix: pip install 'vtk>=9.4' (its wheels fall back to EGL/OSMesa), or "
                          "run under a display (e.g. xvfb-run)")
    if ctypes.util.find_library("EGL"):
        choice = "vtkEGLRenderWindow"
    elif ctypes.util.find_library("OSMesa"):
        choice = "vtkOSOpenGLRenderWindow"
    else:
        raise RenderError("no display and no head-less OpenGL library (libEGL or libOSMesa) was found; fix: install "
                          "Debian's `libegl1 libegl-mesa0 libgl1-mesa-dri` (or `libosmesa6`), or run under a display")
    # Read by VTK when the render window is created, so setting it here (after import) is enough.
    os.environ[_VTK_WINDOW_ENV] = choice
    return choice


# ----------------------------------------------------------------------------------------------------------------
# frame selection
# ----------------------------------------------------------------------------------------------------------------
def _open(run):
    return run if isinstance(run, RunDir) else RunDir.open(run)


def _require_frames(run):
    n = run.n_frames
    if n == 0:
        raise RunDirError(f"{run.path} has no frames to render (status: {run.status}); wait until the engine has "
                          f"written frames/frame_000000.npz, or rerun `granseg run`")
    return n


def resolve_frame_index(run, spec):
    """Frame index in [0, n_frames) from `spec`: an int (negative counts from the end), a digit string, or "last".

    Raises RunDirError for an empty run directory and RenderError for an index out of range."""
    run = _open(run)
    n = _require_frames(run)
    if isinstance(spec, str):
        s = spec.strip().lower()
        if s == "last":
            return n - 1
        try:
            spec = int(s)
        except ValueError:
            raise RenderError(f"--frame must be an integer or 'last', got {spec!r}; give e.g. --frame 0 or "
                              "--frame last") from None
    if isinstance(spec, (bool, float)) or not isinstance(spec, (int, np.integer)):
        raise RenderError(f"frame index must be an integer or 'last', got {spec!r}")
    i = int(spec)
    if not -n <= i < n:
        raise RenderError(f"--frame {i} is out of range: {run.path} has {n} frame(s), 0..{n - 1}; "
                          "use an index in that range or 'last'")
    return i % n


def parse_frame_range(spec, n_frames):
    """Frame indices from a Python-style slice string "A:B" or "A:B:STEP" (B exclusive, negatives from the end,
    empty parts = the ends) or None (all frames). Returns a list of ints; RenderError when it selects nothing."""
    if spec is None:
        idx = list(range(n_frames))
    else:
        parts = str(spec).split(":")
        if len(parts) not in (2, 3):
            raise RenderError(f"--frames expects A:B or A:B:STEP, got {spec!r}")
        try:
            vals = [int(p) if p.strip() else None for p in parts]
        except ValueError:
            raise RenderError(f"--frames expects integers in A:B[:STEP], got {spec!r}") from None
        if len(vals) == 3 and vals[2] is not None and vals[2] <= 0:
            raise RenderError(f"--frames step must be a positive integer, got {vals[2]}")
        idx = list(range(n_frames))[slice(*vals)]
    if not idx:
        raise RenderError(f"--frames {spec!r} selects no frame out of {n_frames} (0..{n_frames - 1})")
    return idx


# ----------------------------------------------------------------------------------------------------------------
# meshes
# ----------------------------------------------------------------------------------------------------------------
def sphere_glyphs(x, radius, resolution=SPHERE_RESOLUTION, **point_arrays):
    """Triangulated spheres: x (N, 3) centres [m], radius (N,) [m]; extra (N,) arrays are copied to every glyph
    vertex (for colouring). Returns a pyvista PolyData (empty for N = 0)."""
    import pyvista as pv
    x = np.asarray(x, dtype=float).reshape(-1, 3)
    if len(x) == 0:
        return pv.PolyData()
    cloud = pv.PolyData(x)
    cloud["radius"] = np.asarray(radius, dtype=float).reshape(-1)
    for k, v in point_arrays.items():
        cloud[k] = np.asarray(v).reshape(-1)
    # A unit-radius template scaled by each sphere's radius gives the true radii.
    geom = pv.Sphere(radius=1.0, theta_resolution=resolution, phi_resolution=resolution)
    return cloud.glyph(scale="radius", factor=1.0, geom=geom, orient=False)


def periodic_spheres(x, radius, Lx, *arrays):
    """Spheres of a periodic window as the camera sees them: centres x (N, 3) [m] wrapped into [0, Lx), plus an image
    shifted by -+Lx of every sphere (radius (N,) [m]) that crosses x = Lx or x = 0, so that after clipping the glyphs
    to [0, Lx] a sphere cut by the periodic boundary shows on both sides. `arrays` ((N, ...) each) follow along.
    Returns (x, radius, *arrays) with the images appended."""
    x = np.array(x, dtype=float).reshape(-1, 3)
    x[:, 0] = np.mod(x[:, 0], Lx)
    radius = np.asarray(radius, float).reshape(-1)
    hi = np.flatnonzero(x[:, 0] + radius > Lx)
    lo = np.flatnonzero(x[:, 0] - radius < 0.0)
    idx = np.concatenate([np.arange(len(x)), hi, lo])
    xo = x[idx]
    xo[len(x): len(x) + len(hi), 0] -= Lx
    xo[len(x) + len(hi):, 0] += Lx
    return (xo, radius[idx], *(np.asarray(a)[idx] for a in arrays))


def hemicylinders(axes, tangents, normals, d, Z, resolution=ROD_RESOLUTION):
    """Half-cylinders of diameter d [m] with axes along z through `axes`, z in [-Z/2, Z/2], closed by half-disc
    caps at z = +-Z/2 (the caps are what the camera sees: looking along the axes, the curved surface is edge-on).

    axes (n, 2) [m]; tangents, normals (n, 2) unit vectors, normal pointing to the grains (the side the rod bulges
    to). Returns a PolyData of n * resolution quads and 2 n caps."""
    import pyvista as pv
    ax = np.asarray(axes, dtype=float).reshape(-1, 2)
    tg = np.broadcast_to(np.asarray(tangents, dtype=float).reshape(-1, 2), ax.shape)
    nm = np.broadcast_to(np.asarray(normals, dtype=float).reshape(-1, 2), ax.shape)
    n = len(ax)
    if n == 0:
        return pv.PolyData()
    m = resolution
    phi = np.linspace(0.0, np.pi, m + 1)[None, :, None]                  # around the half-turn
    ring = (ax[:, None, :] - 0.5 * d * np.cos(phi) * tg[:, None, :]
            + 0.5 * d * np.sin(phi) * nm[:, None, :]).reshape(-1, 2)      # (n (m+1), 2)
    nr = len(ring)
    pts = np.concatenate([np.column_stack([ring, np.full(nr, -Z / 2)]),
                          np.column_stack([ring, np.full(nr, Z / 2)])])
    k = (np.arange(n)[:, None] * (m + 1) + np.arange(m)[None, :]).reshape(-1)
    quads = np.column_stack([np.full(len(k), 4), k, k + 1, k + 1 + nr, k + nr]).reshape(-1)
    # Caps: the arc's m+1 points close into a convex half-disc polygon. They get their own copies of the points so
    # that shading does not mix the flat cap normals with those of the curved surface.
    arc = 2 * nr + np.arange(n)[:, None] * (m + 1) + np.arange(m + 1)[None, :]     # (n, m+1)
    caps = np.concatenate([np.column_stack([np.full(n, m + 1), arc]).reshape(-1),
                           np.column_stack([np.full(n, m + 1), arc[:, ::-1] + nr]).reshape(-1)])
    return pv.PolyData(np.concatenate([pts, pts]), faces=np.concatenate([quads, caps]))


def _box(x0, x1, y0, y1, z0, z1):
    """Axis-aligned box surface [m]."""
    import pyvista as pv
    return pv.Box(bounds=(x0, x1, y0, y1, z0, z1))


def _rect(origin, u, v):
    """A single quad from corner `origin` spanned by vectors u, v (3,) [m]."""
    import pyvista as pv
    o, u, v = (np.asarray(a, float) for a in (origin, u, v))
    return pv.PolyData(np.array([o, o + u, o + u + v, o + v]), faces=[4, 0, 1, 2, 3])


def _periodic_rods(axes, tangents, normals, half_width, period):
    """Rod axes (n, 2) [m] in [0, period) plus the images shifted by -+period of those within half_width of an end,
    so that a rod straddling the periodic boundary shows on both sides; the frames follow along."""
    ax = np.asarray(axes, float).reshape(-1, 2)
    tg = np.broadcast_to(np.asarray(tangents, float).reshape(-1, 2), ax.shape)
    nm = np.broadcast_to(np.asarray(normals, float).reshape(-1, 2), ax.shape)
    hi = ax[:, 0] > period - half_width
    lo = ax[:, 0] < half_width
    shift = np.array([period, 0.0])
    return (np.concatenate([ax, ax[hi] - shift, ax[lo] + shift]), np.concatenate([tg, tg[hi], tg[lo]]),
            np.concatenate([nm, nm[hi], nm[lo]]))


def _clip_x(mesh, x0, x1):
    """Keep the part of `mesh` with x0 <= x <= x1."""
    if mesh.n_points == 0:
        return mesh
    return mesh.clip(normal=(-1, 0, 0), origin=(x0, 0, 0)).clip(normal=(1, 0, 0), origin=(x1, 0, 0))


def _poly(V, F):
    """pyvista PolyData from vertices (n, 3) [m] and triangles (m, 3)."""
    import pyvista as pv
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    return pv.PolyData(np.asarray(V, float), np.column_stack([np.full(len(F), 3), F]).reshape(-1))


def _outline(poly):
    """The free (boundary) edges of a surface, as lines."""
    return poly.extract_feature_edges(boundary_edges=True, feature_edges=False, manifold_edges=False,
                                      non_manifold_edges=False)


#: how each role of a picture piece (granseg.geometry.Piece) is drawn
STYLES = {
    "rod": dict(color=ROD_COLOR),            # flat shading: the rod caps, which the camera sees, are planar
    "wall": dict(color=WALL_COLOR),
    "glass": dict(color=GLASS_COLOR, style="wireframe", line_width=2),   # outline only: neither hides nor tints
    "line": dict(color=(0.3, 0.3, 0.3), line_width=2),
    "marker": dict(color=WINDOW_BOX_COLOR, style="wireframe", line_width=3),
}


def piece_mesh(piece, period=None):
    """PolyData of one picture piece. Rods are half cylinders with half-disc caps (hemicylinders); with a period
    [m] they get their periodic images and are clipped to [0, period]."""
    shape, data = piece.shape, piece.data
    if shape == "rods":
        axes, tangents, normals, d, Z = data
        if period is None:
            return hemicylinders(axes, tangents, normals, d, Z)
        return _clip_x(hemicylinders(*_periodic_rods(axes, tangents, normals, d / 2, period), d, Z), 0.0, period)
    if shape == "mesh":
        return _poly(*data)
    if shape == "outline":
        return _outline(_poly(*data))
    if shape == "box":
        return _box(*data)
    if shape == "rect":
        return _rect(*data)
    raise RenderError(f"picture piece {piece.name!r} has an unknown shape {shape!r}")


def scene_meshes(scene, t, names=None):
    """What a picture of `scene` (a granseg.geometry.Scene) draws at time t [s]: {name: (PolyData, style dict)}
    from scene.picture(t) (names: only these pieces)."""
    period = scene.observation.period
    return {p.name: (piece_mesh(p, period), STYLES[p.role]) for p in scene.picture(t)
            if names is None or p.name in names}


# ----------------------------------------------------------------------------------------------------------------
# the renderer
# ----------------------------------------------------------------------------------------------------------------
def _species_label(case, k):
    s = case.species[k]
    return f"{s.name}: {s.material}, r = {s.radius * 1e3:.2f} mm"


def _bounds(run, frames):
    """(xmin, xmax, ymin, ymax, zmin, zmax) [m] of what the picture must show: the scene's, or the frames' extent
    for a run without scene geometry."""
    if run.scene is not None:
        return run.scene.bounds
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for f in frames:
        ok = np.isfinite(f.x).all(axis=1) & np.isfinite(f.radius)
        if ok.any():
            lo = np.minimum(lo, (f.x[ok] - f.radius[ok, None]).min(0))
            hi = np.maximum(hi, (f.x[ok] + f.radius[ok, None]).max(0))
    if not np.all(np.isfinite(lo)):
        lo, hi = np.full(3, -0.01), np.full(3, 0.01)
    return lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]


def default_window_size(run, frames=(), width=None):
    """(width, height) [px] fitting the scene's x-y extent plus room for the title and legend; both even (MP4).
    Default width: the scene's picture_width (1200 px for a window, 2000 px for the track: about 3 px per
    millimetre)."""
    if width is None:
        width = run.scene.picture_width if run.scene is not None else 1200
    b = _bounds(run, frames)
    w, h = b[1] - b[0], b[3] - b[2]
    height = int(np.clip(width * h / max(w, 1e-12) * 1.04 + _TITLE_PX + _LEGEND_PX, 240, 1600))
    return width - width % 2, height - height % 2


class _Scene:
    """One off-screen plotter reused for every frame of a run (pictures and movies)."""

    def __init__(self, run, color, window_size, frames_for_bounds):
        import pyvista as pv
        configure_offscreen()
        if color not in COLOR_MODES:
            raise RenderError(f"--color must be one of {', '.join(COLOR_MODES)}, got {color!r}")
        self.run, self.color = run, color
        self.scene = run.scene
        self.period = self.scene.observation.period if self.scene is not None else None
        self.case = run.case
        self.bounds = _bounds(run, frames_for_bounds)
        if window_size is None:
            window_size = default_window_size(run, frames_for_bounds)
        self.window_size = tuple(int(v) for v in window_size)
        h_min = _TITLE_PX + _LEGEND_PX + 60          # title band + legend band + some scene
        if len(self.window_size) != 2 or self.window_size[0] < 120 or self.window_size[1] < h_min:
            raise RenderError(f"--size / window_size must be WIDTHxHEIGHT with width >= 120 and height >= {h_min} "
                              f"pixels (room for title and legend), got {window_size!r}")
        self.pl = pv.Plotter(off_screen=True, window_size=list(self.window_size))
        self.pl.set_background(BACKGROUND)
        if self._want_ssaa():
            self.pl.enable_anti_aliasing("ssaa")
        self._legend_done = False
        self._static_done = False
        # Facets per sphere from its size on screen (about one facet per 5 px of diameter, 8..24): round in a
        # close-up of the window, cheap for the ~10^4 spheres of the whole track.
        px_per_m = self.window_size[0] / max(self.bounds[1] - self.bounds[0], 1e-12)
        radii = [f.radius[np.isfinite(f.radius)] for f in frames_for_bounds]
        r_max = max((float(r.max()) for r in radii if r.size), default=1e-3)
        self.sphere_resolution = int(np.clip(round(2 * r_max * px_per_m / 5), 8, 24))
        self._set_camera()

    @staticmethod
    def _want_ssaa():
        # Supersampling (SSAA) multiplies the pixel work; worth it for pictures people look at, not for checks.
        return os.environ.get("GRANSEG_RENDER_FAST", "") == ""

    def _set_camera(self):
        """Parallel projection from the +z side looking along -z, +y up (x, the flow, to the right), framing the
        x-y extent of the scene. Parallel, because the cell is as deep (Z) as it is wide: a perspective view would
        show the far wall as a small inner rectangle; this one shows each rod as the half-disc of its cross-section,
        as in the paper's Fig 1."""
        x0, x1, y0, y1, z0, z1 = self.bounds
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        w, h = x1 - x0, y1 - y0
        W, H = self.window_size
        # Vertical fractions kept free for the title (top) and the legend or scalar bar (bottom).
        top, bottom = _TITLE_PX / H, _LEGEND_PX / H
        usable = 0.97 - top - bottom
        half_h = max(h / 2 / usable, w / 2 * H / W / 0.96)
        # Shift the focal point so the scene sits in the band between title and legend.
        shift = (top - bottom) / 2 * 2 * half_h
        cam = self.pl.camera
        cam.parallel_projection = True
        cam.focal_point = (cx, cy + shift, 0.0)
        cam.position = (cx, cy + shift, z1 + 4 * max(w, h, z1 - z0))
        cam.up = (0.0, 1.0, 0.0)
        cam.parallel_scale = half_h

    def _scalar_bar_args(self):
        """Horizontal speed bar centred in the bottom band kept free by the camera."""
        W, H = self.window_size
        band = _LEGEND_PX / H
        w = min(0.6, 360 / W)
        return dict(title="speed / U", color="black", vertical=False, position_x=0.5 - w / 2,
                    position_y=0.08 * band, width=w, height=0.8 * band, fmt="%.1f", n_labels=4,
                    title_font_size=14, label_font_size=12, unconstrained_font_size=True)

    def _boundaries(self, t, names=None):
        return {} if self.scene is None else scene_meshes(self.scene, t, names)

    def draw(self, frame, index, n_frames):
        """Draw `frame` (a rundir.Frame, number `index` of n_frames) and return the image (H, W, 3) uint8."""
        pl = self.pl
        if not self._static_done:
            for name, (mesh, style) in self._boundaries(frame.t).items():
                if mesh.n_points:
                    pl.add_mesh(mesh, name=f"boundary:{name}", render=False, **style)
            self._static_done = True
        elif self.scene is not None and self.scene.moving_pieces:
            # Later frames: only the chain moved (the actors of the same names are replaced).
            for name, (mesh, style) in self._boundaries(frame.t, self.scene.moving_pieces).items():
                if mesh.n_points:
                    pl.add_mesh(mesh, name=f"boundary:{name}", render=False, **style)
        U = float(self.case.U)
        x, radius, species, v = frame.x, frame.radius, frame.species, frame.v
        bad_sp = np.setdiff1d(np.unique(species), (0, 1))
        if bad_sp.size:
            raise RunDirError(f"{self.run.path} frame {index} has species values {bad_sp.tolist()}; run directories "
                              "store 0 = A and 1 = B (fix the engine adapter's collect)")
        # A failed (unstable) run may have left non-finite positions: draw the others and say how many are missing.
        ok = np.isfinite(x).all(axis=1) & np.isfinite(radius) & (radius > 0)
        n_bad = int((~ok).sum())
        if n_bad:
            x, radius, species, v = x[ok], radius[ok], species[ok], v[ok]
        Lx = self.period
        if Lx is not None:
            x, radius, species, v = periodic_spheres(x, radius, Lx, species, v)
        if self.color == "species":
            for k in (0, 1):
                sel = species == k
                name = f"species{k}"
                if not np.any(sel):
                    pl.remove_actor(name, render=False)
                    continue
                g = sphere_glyphs(x[sel], radius[sel], resolution=self.sphere_resolution)
                if Lx is not None:
                    g = _clip_x(g, 0.0, Lx)
                pl.add_mesh(g, name=name, color=SPECIES_COLORS[k], smooth_shading=True, specular=0.0, render=False)
            if not self._legend_done:
                W, H = self.window_size
                leg = pl.add_legend([(_species_label(self.case, k), SPECIES_COLORS[k]) for k in (0, 1)],
                                    bcolor="white", border=False, face="circle")
                # Centred in the bottom band kept free by the camera (normalised viewport coordinates).
                w, h = min(0.9, 420 / W), 0.8 * _LEGEND_PX / H
                leg.SetPosition(0.5 - w / 2, 0.1 * _LEGEND_PX / H)
                leg.SetPosition2(w, h)
                self._legend_done = True
        else:
            speed = np.nan_to_num(np.linalg.norm(v, axis=1) / U, nan=0.0) if len(v) else np.zeros(0)
            g = sphere_glyphs(x, radius, resolution=self.sphere_resolution, speed=speed)
            if Lx is not None:
                g = _clip_x(g, 0.0, Lx)
            if g.n_points:
                # Fixed range [0, 1.2] U so that colours mean the same speed in every frame of a movie.
                pl.add_mesh(g, name="spheres", scalars="speed", cmap=SPEED_CMAP, clim=(0.0, 1.2), render=False,
                            smooth_shading=True, specular=0.0, show_scalar_bar=not self._legend_done,
                            scalar_bar_args=self._scalar_bar_args())
                self._legend_done = True
            else:
                pl.remove_actor("spheres", render=False)
        rec = self.run.record
        t_dag = frame.t / float(self.case.time_scale)
        title = f"{self.case.name} · {rec.get('engine', '?')} · t† = {t_dag:.2f}"
        pl.add_text(title, position="upper_edge", font_size=14, color="black", name="title", render=False)
        where = self.scene.caption if self.scene is not None else "no scene geometry"
        parts = [where, f"frame {index} of {n_frames}", f"t = {frame.t:.4g} s", f"{frame.n} spheres",
                 self.scene.view if self.scene is not None else "seen from +z, +x to the right"]
        if n_bad:
            parts.insert(4, f"{n_bad} spheres with non-finite position or radius not drawn")
        lines = _wrap(parts, max_chars=int(self.window_size[0] / 7.5))
        # Lower-left corner just above the scene band (the text grows upwards), so it never overlaps the scene.
        pl.add_text("\n".join(lines[:2]), position=(10, self.window_size[1] - _TITLE_PX + 4),
                    font_size=8, color=(0.25, 0.25, 0.25), name="subtitle", render=False)
        pl.renderer.reset_camera_clipping_range()
        # screenshot() renders only the first time; every later frame needs its own render pass.
        pl.render()
        return pl.screenshot(return_img=True)

    def close(self):
        self.pl.close()


def _wrap(parts, max_chars):
    """Join text parts with " · " into lines of at most max_chars characters (a part is never split)."""
    lines, cur = [], ""
    for p in parts:
        cand = f"{cur}  ·  {p}" if cur else p
        if cur and len(cand) > max_chars:
            lines.append(cur)
            cur = p
        else:
            cur = cand
    return lines + [cur] if cur else lines


def _load_frame(run, i):
    return run.frame(i)


def render_frame(run, index="last", color="species", out=None, window_size=None):
    """Render one frame of a run directory to a PNG and return its path.

    run: RunDir or path; index: int (negative from the end) or "last"; color: "species" (two colours with a legend)
    or "speed" (|v| / U with a scalar bar); out: PNG path (default RUN_DIR/render/frame_NNNNNN_<color>.png);
    window_size: (width, height) [px], default from the scene's aspect ratio."""
    run = _open(run)
    i = resolve_frame_index(run, index)
    frame = _load_frame(run, i)
    out = Path(out) if out is not None else run.path / "render" / f"frame_{i:06d}_{color}.png"
    if out.suffix.lower() != ".png":
        raise RenderError(f"--out must end in .png, got {out}")
    _writable_dir(out)
    sc = _Scene(run, color, window_size, [frame])
    try:
        img = sc.draw(frame, i, run.n_frames)
    finally:
        sc.close()
    _write_png(out, img)
    return out


def _writable_dir(out):
    """Create out's folder; RenderError (naming --out / --movie) when that is impossible."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RenderError(f"cannot create the folder of {out} ({exc.strerror}); fix: pass --out / --movie with a "
                          "writable path") from None
    if not os.access(out.parent, os.W_OK):
        raise RenderError(f"cannot write into {out.parent}; fix: pass --out / --movie with a writable path")


def _write_png(path, img):
    from PIL import Image
    tmp = path.with_name(f".{path.name}.tmp.png")
    Image.fromarray(np.ascontiguousarray(img)).save(tmp)
    os.replace(tmp, path)


def find_ffmpeg():
    """Path of an ffmpeg executable (PATH first, then the one bundled by imageio-ffmpeg), or None."""
    exe = shutil.which("ffmpeg")
    if exe:
        return exe
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:            # not installed, or its binary is missing on this platform
        return None


def render_movie(run, out, frames=None, color="species", fps=10, window_size=None, progress=None):
    """Render a range of frames into an animated GIF or an MP4 and return its path.

    run: RunDir or path; out: path ending in .gif (Pillow) or .mp4 (H.264 through ffmpeg); frames: None (all), a
    slice string "A:B[:STEP]" or a sequence of indices; fps: frames per second of the movie; window_size: (width,
    height) [px]; progress: optional callable(done, total)."""
    run = _open(run)
    n = _require_frames(run)
    out = Path(out)
    fmt = out.suffix.lower()
    if fmt not in (".gif", ".mp4"):
        raise RenderError(f"--movie must end in .gif or .mp4, got {out}")
    if not (isinstance(fps, (int, float)) and 0 < fps <= 100):
        raise RenderError(f"fps must be in (0, 100], got {fps!r}")
    if frames is None or isinstance(frames, str):
        idx = parse_frame_range(frames, n)
    else:
        idx = [resolve_frame_index(run, int(i)) for i in frames]
        if not idx:
            raise RenderError("frames selects no frame")
    ffmpeg = None
    if fmt == ".mp4":
        ffmpeg = find_ffmpeg()
        if ffmpeg is None:
            raise RenderError("--movie .mp4 needs an ffmpeg executable and none was found; fix: write a .gif "
                              "instead, or install Debian's `ffmpeg` or the PyPI package `imageio-ffmpeg`")
    _writable_dir(out)
    first = _load_frame(run, idx[0])
    last = _load_frame(run, idx[-1]) if len(idx) > 1 else first
    sc = _Scene(run, color, window_size, [first, last])
    W, H = sc.window_size
    tmp = out.with_name(f".{out.name}.tmp{fmt}")
    try:
        if fmt == ".gif":
            _write_gif(sc, run, idx, n, tmp, fps, progress)
        else:
            _write_mp4(sc, run, idx, n, tmp, fps, ffmpeg, (W, H), progress)
        os.replace(tmp, out)
    finally:
        sc.close()
        if tmp.exists():
            tmp.unlink()
    return out


def _write_gif(sc, run, idx, n, path, fps, progress):
    from PIL import Image
    images = []
    for j, i in enumerate(idx):
        img = sc.draw(_load_frame(run, i), i, n)
        # Quantise at once (1 byte per pixel) so a long movie does not hold full RGB frames in memory.
        images.append(Image.fromarray(img).convert("P", palette=Image.Palette.ADAPTIVE, colors=255))
        if progress:
            progress(j + 1, len(idx))
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=int(round(1000 / fps)),
                   loop=0, disposal=1)


def _write_mp4(sc, run, idx, n, path, fps, ffmpeg, size, progress):
    W, H = size
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{W}x{H}",
           "-r", f"{fps}", "-i", "-", "-an", "-c:v", "libx264", "-pix_fmt", "yuv420p",
           "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-f", "mp4", str(path)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        for j, i in enumerate(idx):
            img = sc.draw(_load_frame(run, i), i, n)
            if img.shape[:2] != (H, W):        # VTK may round odd sizes; keep the stream geometry fixed
                img = _fit(img, H, W)
            proc.stdin.write(np.ascontiguousarray(img[:, :, :3]).tobytes())
            if progress:
                progress(j + 1, len(idx))
        proc.stdin.close()
        err = proc.stderr.read().decode(errors="replace")
        if proc.wait() != 0:
            raise RenderError(f"ffmpeg ({ffmpeg}) failed writing {path}: {err.strip()[-400:]}; fix: write a .gif, "
                              "or install an ffmpeg built with libx264")
    except BrokenPipeError:
        err = proc.stderr.read().decode(errors="replace")
        proc.wait()
        raise RenderError(f"ffmpeg ({ffmpeg}) stopped early: {err.strip()[-400:]}; fix: write a .gif instead") from None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _fit(img, H, W):
    """Crop or pad (white) an image to (H, W, 3)."""
    out = np.full((H, W, 3), 255, np.uint8)
    h, w = min(H, img.shape[0]), min(W, img.shape[1])
    out[:h, :w] = img[:h, :w, :3]
    return out
