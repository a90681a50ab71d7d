"""Virtual camera on synthetic moving spheres: visibility depth, tracking, periodic wrap, area fractions, eq 28."""

import numpy as np
import pytest

from granseg.analysis.camera import VirtualCamera, camera_strip_edges
from granseg.analysis.profiles import AnalysisError

LX, Y, Z, W = 0.034, 0.029, 0.04, 0.025
RA, RB = 1.6e-3, 1.98e-3
MA, MB = 1.0, 2.0
U, F = 0.9, 500.0


def camera(**kw):
    return VirtualCamera(camera_strip_edges(Y, W), (0.0, LX), Z / 2, RA + RB, F, U, (RA, RB), (MA, MB), Y,
                         period=LX, **kw)


def random_spheres(rng, n, zlo, zhi):
    x = np.c_[rng.uniform(0, LX, n), rng.uniform(0, Y, n), rng.uniform(zlo, zhi, n)]
    sp = (rng.uniform(size=n) < 0.5).astype(np.int8)
    return x, sp, np.where(sp == 0, RA, RB)


def test_camera_recovers_shear_velocity_and_fluctuations_across_periodic_wrap():
    rng = np.random.default_rng(0)
    n_front, n_back = 400, 400
    xf, spf, rf = random_spheres(rng, n_front, Z / 2 - 0.5 * (RA + RB), Z / 2 - RA)
    xb, spb, rb = random_spheres(rng, n_back, -Z / 2, 0.0)     # deep spheres: must not be seen
    x = np.r_[xf, xb]
    sp = np.r_[spf, spb]
    r = np.r_[rf, rb]
    ids = np.arange(len(x))
    cam = camera()
    sigma = 0.05                      # m/s; displacement per frame sigma/F = 0.1 mm << radius
    n_img = 60
    for k in range(n_img):
        cam.accumulate(k / F, x, sp, r, ids)
        v = np.zeros_like(x)
        v[:, 0] = 0.5 * U * x[:, 1] / Y   # at most 0.9 mm per image, under a radius
        v[:, :2] += rng.normal(0, sigma, (len(x), 2))
        v[n_front:, 0] = -3.0         # the hidden spheres move differently
        x = x + v / F
        x[:, 0] %= LX                 # periodic window: spheres wrap at Lx
    df = cam.strips
    assert cam.tracking["lost"] == 0
    for label in ("A", "B"):
        d = df[df.species == label]
        # a strip of width W/10 averaging U y / 2Y: mean u/U = y/2Y, spread adds (U dy / 2Y)^2 / 12 to sigma^2
        assert np.all(np.abs(d.u_over_U - 0.5 * d.y_over_Y) < 4 * d.u_over_U_se + 0.005)
        spread = np.sqrt(sigma ** 2 + (0.5 * U * W / 10 / Y) ** 2 / 12) / U
        assert np.allclose(d.ux_rms_over_U, spread, rtol=0.15)
        assert np.allclose(d.uy_rms_over_U, sigma / U, rtol=0.15)
        assert np.all(np.abs(d.uy_over_U) < 4 * d.uy_over_U_se)


def test_fast_spheres_are_not_tracked():
    x = np.array([[0.01, 0.01, Z / 2 - RA], [0.02, 0.02, Z / 2 - RA]])
    sp = np.array([0, 1], np.int8)
    r = np.array([RA, RB])
    cam = camera(min_count=1)
    cam.accumulate(0.0, x, sp, r, [1, 2])
    # sphere 1 moves 0.5 radius, sphere 2 moves 1.5 radii between images
    x2 = x + np.array([[0.5 * RA, 0, 0], [1.5 * RB, 0, 0]])
    cam.accumulate(1 / F, x2, sp, r, [1, 2])
    assert cam.tracking == {"tracked": 1, "lost": 1, "lost_fraction": 0.5}
    d = cam.strips
    a = d[(d.species == "A") & (d["count"] > 0)]
    assert a.u_over_U.iloc[0] == pytest.approx(0.5 * RA * F / U)
    assert d[d.species == "B"]["count"].sum() == 0
    # with the default min_count a single track gives no statistics rather than a zero spread
    cam2 = camera()
    cam2.accumulate(0.0, x, sp, r, [1, 2])
    cam2.accumulate(1 / F, x2, sp, r, [1, 2])
    assert cam2.strips.ux_rms_over_U.isna().all()


def test_area_fractions_and_eq28_on_a_segregated_image():
    # a row of A disks centred in strip 1 and a row of B disks centred in strip 8: each row spills into the
    # neighbouring strips but stays inside the image
    edges = camera_strip_edges(Y, W)
    h = edges[1] - edges[0]
    nA, nB = 5, 4
    xa = np.c_[np.linspace(0.002, 0.03, nA), np.full(nA, edges[1] + h / 2), np.full(nA, Z / 2 - RA)]
    xb = np.c_[np.linspace(0.002, 0.03, nB), np.full(nB, edges[-2] - h / 2), np.full(nB, Z / 2 - RB)]
    x = np.r_[xa, xb]
    sp = np.r_[np.zeros(nA, np.int8), np.ones(nB, np.int8)]
    r = np.where(sp == 0, RA, RB)
    cam = camera()
    for k in range(4):
        cam.accumulate(k / F, x, sp, r, np.arange(len(x)))
    d = cam.strips
    A = d[d.species == "A"].reset_index()
    B = d[d.species == "B"].reset_index()
    assert A.area_fraction.sum() * LX * h == pytest.approx(nA * np.pi * RA ** 2, rel=1e-12)
    assert B.area_fraction.sum() * LX * h == pytest.approx(nB * np.pi * RB ** 2, rel=1e-12)
    # eq 28 with area fractions: where only A is seen phi_A = (q + abar_B/abar_A) / q, q = (r_B/r_A)^3
    q = (RB / RA) ** 3
    abar_A, abar_B = A.area_fraction.mean(), B.area_fraction.mean()
    for k in (0, 1, 2):
        assert A.phi.iloc[k] == pytest.approx((q + abar_B / abar_A) / q, rel=1e-12)
        assert B.phi.iloc[k] == 0.0
    assert A.phi.iloc[8] == 0.0
    assert np.isnan(A.phi.iloc[5])        # nothing seen in the middle strips


def test_frames_not_at_camera_rate_are_refused():
    cam = camera()
    x = np.array([[0.01, 0.01, Z / 2 - RA]])
    cam.accumulate(0.0, x, [0], [RA], [0])
    with pytest.raises(AnalysisError, match="1/F"):
        cam.accumulate(3 / F, x, [0], [RA], [0])
    with pytest.raises(AnalysisError, match="image_width"):
        camera_strip_edges(Y, 2 * Y)
