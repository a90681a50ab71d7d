"""Parallel read-only passes of the stepping kernel (numba threads; simulate.advance with par = 1).

Each pass is per sphere or per pair and independent, so the threads never write to the same element; maxima are
taken per chunk and then over the chunks (a maximum is exact in any order). The impacts themselves stay serial in
advance. With these passes advance gives the serial kernel's trajectory bit for bit, for any thread count.
"""
import math

import numpy as np
from numba import njit, prange

from .grid import min_image
from .track import T_BIN, T_L, T_NBIN, T_NC, T_PC, T_RC, T_RO, T_ROD, T_U, T_Z, arclength, loop_point, spine

NCHUNK = 64   # fixed chunking, independent of the thread count


@njit(cache=True, parallel=True, error_model="numpy")
def flight(x, v, disp, y0, dt, gpx, gpy, gpz, gx, gy, gz, lo, L, px, py, pz, lim2, ux_ref, tau, cv2, ce2, cbad):
    """Ballistic flight of every sphere over dt [s] (advance's serial loop, element by element the same
    arithmetic). Per chunk c: cv2[c] the largest |v|^2, ce2[c] the largest squared list remainder, cbad[c] the first
    sphere whose |v|^2 is not <= lim2 (or -1)."""
    N = x.shape[0]
    hdt2 = 0.5 * dt * dt
    hi0 = lo[0] + L[0]
    hi1 = lo[1] + L[1]
    hi2 = lo[2] + L[2]
    for c in prange(NCHUNK):
        a = c * N // NCHUNK
        b = (c + 1) * N // NCHUNK
        v2max = 0.0
        e2max = 0.0
        bad = -1
        for i in range(a, b):
            x[i, 0] += v[i, 0] * dt + gpx * hdt2
            x[i, 1] += v[i, 1] * dt + gpy * hdt2
            x[i, 2] += v[i, 2] * dt + gpz * hdt2
            disp[i, 0] += v[i, 0] * dt + gpx * hdt2
            disp[i, 1] += v[i, 1] * dt + gpy * hdt2
            disp[i, 2] += v[i, 2] * dt + gpz * hdt2
            v[i, 0] += gx * dt
            v[i, 1] += gy * dt
            v[i, 2] += gz * dt
            if px:
                if x[i, 0] >= hi0:
                    x[i, 0] -= L[0]
                elif x[i, 0] < lo[0]:
                    x[i, 0] += L[0]
            if py:
                if x[i, 1] >= hi1:
                    x[i, 1] -= L[1]
                elif x[i, 1] < lo[1]:
                    x[i, 1] += L[1]
            if pz:
                if x[i, 2] >= hi2:
                    x[i, 2] -= L[2]
                elif x[i, 2] < lo[2]:
                    x[i, 2] += L[2]
            s2 = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2]
            if not (s2 <= lim2) and bad < 0:
                bad = i
            if s2 > v2max:
                v2max = s2
            ex = disp[i, 0] - ux_ref * y0[i] * tau
            e2 = ex * ex + disp[i, 1] * disp[i, 1] + disp[i, 2] * disp[i, 2]
            if e2 > e2max:
                e2max = e2
        cv2[c] = v2max
        ce2[c] = e2max
        cbad[c] = bad


@njit(cache=True, parallel=True, error_model="numpy")
def flag_overlaps(x, radius, pairs, npairs, L, px, py, pz, cand):
    """cand[k] = 1 for every listed pair k that overlaps now (approaching or not: an earlier impact of the same step
    may turn it round), else 0. The distance is computed as in advance's pair loop, so the flagged pairs are
    exactly the ones that loop would go past its first test on; the loop re-checks each anyway."""
    for c in prange(NCHUNK):
        a = c * npairs // NCHUNK
        b = (c + 1) * npairs // NCHUNK
        for k in range(a, b):
            i = pairs[k, 0]
            j = pairs[k, 1]
            d0 = x[i, 0] - x[j, 0]
            d1 = x[i, 1] - x[j, 1]
            d2 = x[i, 2] - x[j, 2]
            if px:
                d0 = min_image(d0, L[0], True)
            if py:
                d1 = min_image(d1, L[1], True)
            if pz:
                d2 = min_image(d2, L[2], True)
            rs = radius[i] + radius[j]
            cand[k] = 1 if d0 * d0 + d1 * d1 + d2 * d2 < rs * rs else 0


@njit(cache=True, parallel=True, error_model="numpy")
def track_bound(x, v, radius, tp, skin, cg2):
    """track.track_bound in chunks (the same terms); returns the same value [m/s]. cg2 (NCHUNK,) scratch."""
    Ls = tp[T_L]
    Rc = tp[T_RC]
    Ro = tp[T_RO]
    zw = 0.5 * tp[T_Z]
    rod = tp[T_ROD]
    U = tp[T_U]
    om = abs(U) / Rc
    N = x.shape[0]
    for c in prange(NCHUNK):
        g2 = 0.0
        for i in range(c * N // NCHUNK, (c + 1) * N // NCHUNK):
            ri = radius[i]
            reach = ri + rod + skin
            rho, ex, ey = spine(x[i, 0], x[i, 1], Ls)
            if rho - Rc < reach:
                a0 = v[i, 0] + U * ey
                a1 = v[i, 1] - U * ex
                q = math.sqrt(a0 * a0 + a1 * a1)
                span = 2.0 * (rod + ri) + skin
                if x[i, 0] < span or x[i, 0] > Ls - span:
                    q += om * span
                if q * q > g2:
                    g2 = q * q
            if Ro - rho < reach:
                q = v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1]
                if q > g2:
                    g2 = q
            if zw - abs(x[i, 2]) < ri + skin:
                q = v[i, 2] * v[i, 2]
                if q > g2:
                    g2 = q
        cg2[c] = g2
    g2 = 0.0
    for c in range(NCHUNK):
        if cg2[c] > g2:
            g2 = cg2[c]
    return math.sqrt(g2)


@njit(cache=True, parallel=True, error_model="numpy")
def track_touch(x, radius, tp, st_xy, bstart, brods, t, near):
    """near[i] = 1 for the spheres on which track.track_walls can act: past advance's pre-filter and touching a
    rod, a base or a side wall, or outside the channel (its tests, with a relative margin of 1e-9: a superset);
    else 0. track_walls changes nothing on a sphere that touches nothing (every impact needs an overlap)."""
    Ls = tp[T_L]
    Rc = tp[T_RC]
    Ro = tp[T_RO]
    rod = tp[T_ROD]
    U = tp[T_U]
    p = tp[T_PC]
    P = tp[T_NC] * p
    zw = 0.5 * tp[T_Z]
    t_in = tp[1] + tp[4]
    t_out = tp[2] - tp[4]
    nb = int(tp[T_NBIN])
    tight = 1.0 + 1e-9
    N = x.shape[0]
    for c in prange(NCHUNK):
        for i in range(c * N // NCHUNK, (c + 1) * N // NCHUNK):
            ri = radius[i]
            qx = min(max(x[i, 0], 0.0), Ls)
            d0 = x[i, 0] - qx
            rho0 = math.sqrt(d0 * d0 + x[i, 1] * x[i, 1])
            zi = x[i, 2]
            near[i] = 0
            if rho0 - t_in > ri and t_out - rho0 > ri and zw - zi > ri and zi + zw > ri:
                continue
            rho, ex, ey = spine(x[i, 0], x[i, 1], Ls)
            if rho <= Rc * tight or rho >= Ro / tight or zi <= -zw / tight or zi >= zw / tight:
                near[i] = 1
                continue
            if ri - (rho - Rc) > -1e-9 * ri or ri - (Ro - rho) > -1e-9 * ri:       # a base
                near[i] = 1
                continue
            if zw - zi < ri * tight or zi + zw < ri * tight:                     # a side wall
                near[i] = 1
                continue
            rc = ri + rod
            lim = rc * rc * tight
            if rho - Rc < ri + rod:       # the chain rods near it (track._chain_rods' search)
                ssph = arclength(x[i, 0], x[i, 1], Ls, Rc)
                k0 = math.floor((ssph - U * t) / p)
                K = int(1.2 * rc / p) + 1
                for dk in range(-K, K + 1):
                    sk = ((k0 + dk + 0.5) * p + U * t) % P
                    ax, ay, tx, ty, cx, cv = loop_point(sk, Ls, Rc)
                    dx = x[i, 0] - ax
                    dy = x[i, 1] - ay
                    if dx * dx + dy * dy < lim:
                        near[i] = 1
                        break
                if near[i] == 1:
                    continue
            if Ro - rho < ri + rod:       # the stationary rods of its bin (track._stationary_rods')
                so = arclength(x[i, 0], x[i, 1], Ls, Ro)
                b = int(so / tp[T_BIN])
                if b >= nb:
                    b = nb - 1
                for m in range(bstart[b], bstart[b + 1]):
                    k = brods[m]
                    dx = x[i, 0] - st_xy[k, 0]
                    dy = x[i, 1] - st_xy[k, 1]
                    if dx * dx + dy * dy < lim:
                        near[i] = 1
                        break
