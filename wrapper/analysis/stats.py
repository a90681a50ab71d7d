"""Time statistics on accumulated sums: block jackknife standard errors and a steadiness check.

Every compute object in this package accumulates, per frame, plain sums (counts, sums of velocities, ...) in a
dict name -> array of shape (n_frames, ...). Derived quantities are functions of the *summed* dict. Frames of a
granular flow are correlated in time, so errors come from contiguous blocks of frames: the jackknife over blocks
(leave one block out) is used because most quantities are ratios of sums (means, variances, eq 28), for which
the plain spread of per-block values is biased when blocks hold few samples.
"""

import warnings

import numpy as np


def split_blocks(n_frames, n_blocks):
    """Contiguous, near-equal blocks of frame indices: list of (start, stop). n_blocks is capped at n_frames."""
    n_blocks = max(1, min(int(n_blocks), int(n_frames)))
    bounds = np.linspace(0, n_frames, n_blocks + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def sum_frames(per_frame, start=0, stop=None):
    """Sum every array of per_frame (name -> (n_frames, ...)) over frames start:stop."""
    return {k: np.asarray(v[start:stop]).sum(axis=0) for k, v in per_frame.items()}


def jackknife(per_frame, quantities, n_blocks):
    """Estimate and block-jackknife standard error of derived quantities.

    per_frame: dict name -> (n_frames, ...) per-frame sums. quantities: callable(dict of summed arrays) -> dict
    name -> array. n_blocks: number of contiguous time blocks (>= 2 for an error; with fewer the errors are NaN).
    Returns (estimate, stderr): two dicts name -> array, estimate from all frames.
    """
    n_frames = len(next(iter(per_frame.values())))
    total = sum_frames(per_frame)
    est = quantities(total)
    blocks = split_blocks(n_frames, n_blocks)
    if len(blocks) < 2:
        return est, {k: np.full_like(np.asarray(v, dtype=float), np.nan) for k, v in est.items()}
    loo = []
    for a, b in blocks:
        part = sum_frames(per_frame, a, b)
        loo.append(quantities({k: total[k] - part[k] for k in total}))
    nb = len(blocks)
    se = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for k in est:
            stack = np.stack([np.asarray(q[k], dtype=float) for q in loo])
            # a block leaving a slice empty makes its leave-one-out value NaN only if the slice is empty elsewhere
            dev = stack - np.nanmean(stack, axis=0)
            se[k] = np.sqrt((nb - 1) / nb * np.nansum(dev ** 2, axis=0))
            se[k] = np.where(np.isfinite(np.asarray(est[k], dtype=float)), se[k], np.nan)
    return est, se


def steadiness(per_frame, quantities, n_blocks, names=None):
    """Drift between the first and second half of the frames, in units of its standard error.

    Returns a dict name -> dict(max_abs_z, rms_z, n_points) where z = (q_2nd - q_1st) / sqrt(se_1st^2 + se_2nd^2)
    over all finite entries; names restricts the quantities checked. Needs at least 4 frames.
    """
    n_frames = len(next(iter(per_frame.values())))
    if n_frames < 4:
        return {}
    half = n_frames // 2
    first = {k: v[:half] for k, v in per_frame.items()}
    second = {k: v[half:] for k, v in per_frame.items()}
    nb = max(2, n_blocks // 2)
    e1, s1 = jackknife(first, quantities, nb)
    e2, s2 = jackknife(second, quantities, nb)
    out = {}
    for k in names or e1.keys():
        with np.errstate(invalid="ignore", divide="ignore"):
            z = (np.asarray(e2[k]) - np.asarray(e1[k])) / np.sqrt(np.asarray(s1[k]) ** 2 + np.asarray(s2[k]) ** 2)
        z = z[np.isfinite(z)]
        out[k] = {
            "max_abs_z": float(np.max(np.abs(z))) if z.size else float("nan"),
            "rms_z": float(np.sqrt(np.mean(z ** 2))) if z.size else float("nan"),
            "n_points": int(z.size),
        }
    return out
