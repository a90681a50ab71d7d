"""Flow development along the track (Fig 3) on synthetic track frames."""

import numpy as np
import pytest

from granseg.analysis.development import FlowDevelopment, track_abscissa

L, RC, Y, Z = 0.419, 0.062, 0.029, 0.04


def test_abscissa_follows_the_flow_around_the_loop():
    Rm = RC + Y / 2
    pts = np.array([
        [0.1, -Rm],           # lower straight: s = x
        [L + Rm, 0.0],        # right bend, half way: s = L + pi Rm / 2
        [0.1, Rm],            # upper straight, flowing back: s = L + pi Rm + (L - x)
        [-Rm, 0.0],           # left bend, half way
        [0.2, -RC - 3 * Y],   # far outside the channel
    ])
    s, sec = track_abscissa(pts[:, 0], pts[:, 1], L, RC, Y)
    assert s[0] == pytest.approx(0.1)
    assert s[1] == pytest.approx(L + np.pi * Rm / 2)
    assert s[2] == pytest.approx(L + np.pi * Rm + L - 0.1)
    assert s[3] == pytest.approx(2 * L + 1.5 * np.pi * Rm)
    assert list(sec) == [0, 1, 2, 3, -1]


def test_uniform_fill_gives_flat_volume_fraction_with_honest_errors():
    rng = np.random.default_rng(0)
    Rm = RC + Y / 2
    per = 2 * L + 2 * np.pi * Rm
    dev = FlowDevelopment(L, RC, Y, Z, bin_width=0.02)
    assert dev.perimeter == pytest.approx(per)
    r = 1.6e-3
    N = 6000
    for k in range(12):
        # uniform in the channel area: along the mid-line uniformly, across uniformly (the bend's annular sector
        # has area density proportional to radius, so draw the radius with density ~ rho)
        s = rng.uniform(0, per, N)
        u = rng.uniform(0, 1, N)
        x = np.empty((N, 3))
        lower, upper = s < L, (s >= L + np.pi * Rm) & (s < 2 * L + np.pi * Rm)
        off = (u - 0.5) * Y
        x[lower, 0], x[lower, 1] = s[lower], -(Rm + off[lower])
        x[upper, 0], x[upper, 1] = 2 * L + np.pi * Rm - s[upper], Rm + off[upper]
        bend = ~(lower | upper)
        rho = np.sqrt(RC ** 2 + u[bend] * ((RC + Y) ** 2 - RC ** 2))
        right = bend & (s < L + np.pi * Rm)
        th = np.where(right[bend], (s[bend] - L) / Rm - np.pi / 2, (s[bend] - 2 * L - np.pi * Rm) / Rm + np.pi / 2)
        cx = np.where(right[bend], L, 0.0)
        x[bend, 0], x[bend, 1] = cx + rho * np.cos(th), rho * np.sin(th)
        x[:, 2] = rng.uniform(-Z / 2, Z / 2, N)
        sp = (rng.uniform(size=N) < 0.25).astype(np.int8)
        dev.accumulate(x, sp, np.full(N, r))
    df = dev.profile
    nu_true = N * 4 / 3 * np.pi * r ** 3 / (per * Y * Z)
    assert np.allclose(df.nu, nu_true, rtol=0.12)
    z = (df.nu - nu_true) / df.nu_se
    assert np.sqrt(np.mean(z ** 2)) < 2.0
    assert np.allclose(df.nu_B.mean() / df.nu.mean(), 0.25, atol=0.02)   # species 1 = B drawn with p = 0.25
    assert set(df.section) == {"lower straight", "right bend", "upper straight", "left bend"}
    low = df[df.section == "lower straight"]
    assert np.allclose(low.x, low.s)
