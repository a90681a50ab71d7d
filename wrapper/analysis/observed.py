"""Species volume fractions of a track run's observation region, averaged over its developed part, with errors;
against the Fig 6 caption (the fractions of the paper's sample of that region, the case's nu_window).

Definition (docs/track.md "Fractions of the observation region"): a sphere counts, whole, in the region holding
its centre (the lower straight, x1 <= x < x2, between the rod-axis planes: 0 < y_win < Y); the fraction of species
k is its spheres' volume over the region's box (x2 - x1) Y Z, the same nominal basis as the window's
nu = N V / (Lx Y Z) and the case's nu_window. The free-volume fraction divides by the box less the rods' share: the
half cylinders (pi d^2 / 8 each, per unit depth) of the stationary rods (one per p_s) and the chain rods (one per
p_c) protruding into it, averaged per unit length. Errors are block-jackknife standard errors over contiguous
blocks of frames (granseg.analysis.stats), which allow for the frames' correlation in time but not for the run
being one realisation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import RunDirError
from .stats import jackknife, split_blocks


@dataclass
class ObservedFractions:
    """nu (2,) box-basis fractions (A, B) and their standard errors se (2,); nu_free, se_free (2,) on the free
    volume; caption (2,): the case's nu_window; z (2,) = (nu - caption) / se; rod_share: the rods' fraction of the
    box; x_range [m]; t_from_dagger, t_to_dagger; n_frames; n_blocks; drift (2,): second half minus first half of
    the averaging span, in units of its error; series: (times [t-dagger], nu_A, nu_B) per frame; notes: strings."""
    run: str
    case: str
    engine: str
    nu: np.ndarray
    se: np.ndarray
    nu_free: np.ndarray
    se_free: np.ndarray
    caption: np.ndarray
    z: np.ndarray
    rod_share: float
    x_range: tuple
    t_from_dagger: float
    t_to_dagger: float
    n_frames: int
    n_blocks: int
    drift: np.ndarray
    series: tuple
    notes: list
    source: str = "frames"     # what was read: "frames" or "observed series" (then n_frames counts images)

    def table(self):
        """Lines (str) of a plain-text table."""
        out = [f"{self.run} ({self.engine}, {self.case}): observation region x {self.x_range[0] * 1e3:.4g}.."
               f"{self.x_range[1] * 1e3:.4g} mm, t-dagger {self.t_from_dagger:.4g}..{self.t_to_dagger:.4g} "
               f"({self.n_frames} {'images' if self.source == 'observed series' else 'frames'}, "
               f"{self.n_blocks} blocks)",
               "species  nu (box)          nu (free volume)   Fig 6 caption  (nu - caption)/se  drift/se"]
        for k, name in enumerate(("A", "B")):
            out.append(f"{name:7s}  {self.nu[k]:.4f} +- {self.se[k]:.4f}  {self.nu_free[k]:.4f} +- "
                       f"{self.se_free[k]:.4f}   {self.caption[k]:.4f}         {self.z[k]:+8.2f}        "
                       f"{self.drift[k]:+6.2f}")
        out.append(f"total    {self.nu.sum():.4f}            {self.nu_free.sum():.4f}             "
                   f"{self.caption.sum():.4f}   (rods take {self.rod_share * 100:.2f} % of the box)")
        return out + [f"note: {n}" for n in self.notes]

    def to_dict(self):
        return {"run": self.run, "case": self.case, "engine": self.engine, "nu": self.nu.tolist(),
                "se": self.se.tolist(), "nu_free": self.nu_free.tolist(), "se_free": self.se_free.tolist(),
                "caption": self.caption.tolist(), "z": self.z.tolist(), "rod_share": self.rod_share,
                "x_range_m": list(self.x_range), "t_from_dagger": self.t_from_dagger,
                "t_to_dagger": self.t_to_dagger, "n_frames": self.n_frames, "n_blocks": self.n_blocks,
                "drift_z": self.drift.tolist(), "notes": list(self.notes), "source": self.source}


def rod_share(scene):
    """Fraction of the observation box taken by the rods' half cylinders, per unit length of the straight."""
    per_len = (1.0 / scene.stationary_pitch + 1.0 / scene.chain_pitch) * math.pi * scene.d ** 2 / 8.0
    return per_len / scene.Y


def observed_fractions(path, t_from_dagger=None, t_to_dagger=None, n_blocks=10, source="auto"):
    """ObservedFractions of the track run at `path` over t-dagger t_from..t_to (default: its second half, as the
    profiles), from its observed series (the region at the camera rate) when it has one, else its frames (source:
    "auto", "observed" or "frames"; the notes say which). RunDirError for a run that is not a track run or has
    too few frames."""
    from ..geometry.seed import open_track_run
    from .single import _frames_at, averaging_times, pick_source
    run = open_track_run(path, option="track run")
    scene, case = run.scene, run.case
    if run.n_frames < 2:
        raise RunDirError(f"track run {run.path} holds {run.n_frames} frame(s) (status '{run.status}'); the average "
                          "needs at least 2 -- fix: let the run finish (LIGGGHTS writes its frames at the end)")
    notes = []
    if run.status != "complete":
        notes.append(f"run status '{run.status}': averaged over the frames written so far")
    series, source_name = pick_source(run, source)
    times, _ = averaging_times(run, t_from_dagger, min_frames=2, t_to_dagger=t_to_dagger,
                               times=None if series is None else series.times)
    notes.append(f"read the {source_name}" + ("" if series is None else
                                              f" ({len(times)} images in the span)"))
    vol = np.array([s.volume for s in case.species])
    box = (scene.x2 - scene.x1) * scene.Y * scene.Z
    rows = []
    for fr in (_frames_at(run, times) if series is None else series.images(times)):
        _, m = scene.to_observation(fr.x)
        yw = scene.to_window_y(fr.x[:, 1])
        m &= (yw > 0) & (yw < scene.Y)
        sp = fr.species[m]
        rows.append((fr.t, np.sum(sp == 0) * vol[0], np.sum(sp == 1) * vol[1]))
    if len(rows) < 2:
        raise RunDirError(f"{run.path}: fewer than 2 frames in the averaging span; fix: pass a smaller --from")
    rows = np.array(rows)
    share = rod_share(scene)
    per = {"vA": rows[:, 1], "vB": rows[:, 2], "n": np.ones(len(rows))}

    def q(s, basis):
        return {"nu": np.array([s["vA"], s["vB"]]) / (s["n"] * basis)}

    nb = min(n_blocks, len(rows))
    est, se = jackknife(per, lambda s: q(s, box), nb)
    est_f, se_f = jackknife(per, lambda s: q(s, box * (1.0 - share)), nb)
    nu, err = est["nu"], se["nu"]
    caption = np.array([s.nu_window for s in case.species])
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (nu - caption) / err
    # drift: second half of the span against the first, each with its own block error
    h = len(rows) // 2
    if h >= 2:
        halves = [jackknife({k: v[a:b] for k, v in per.items()}, lambda s: q(s, box), max(2, nb // 2))
                  for a, b in ((0, h), (h, len(rows)))]
        with np.errstate(divide="ignore", invalid="ignore"):
            drift = (halves[1][0]["nu"] - halves[0][0]["nu"]) / np.hypot(halves[0][1]["nu"], halves[1][1]["nu"])
    else:
        drift = np.full(2, np.nan)
    ts = case.time_scale
    if len(split_blocks(len(rows), nb)) < 2:
        notes.append("too few frames for a block error")
    return ObservedFractions(run=str(run.path), case=case.name, engine=str(run.record.get("engine")), nu=nu,
                             se=err, nu_free=est_f["nu"], se_free=se_f["nu"], caption=caption, z=z,
                             rod_share=share, x_range=(scene.x1, scene.x2), t_from_dagger=float(rows[0, 0] / ts),
                             t_to_dagger=float(rows[-1, 0] / ts), n_frames=len(rows), n_blocks=nb, drift=drift,
                             series=(rows[:, 0] / ts, rows[:, 1] / box, rows[:, 2] / box), notes=notes,
                             source=source_name)
