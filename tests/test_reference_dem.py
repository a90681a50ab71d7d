"""Reference DEM kernels against Walton's analytic impact model and conservation laws (real runs, seconds each)."""
import math

import numpy as np
import pytest

from reference_dem import Box, Window, kinetic_energy, simulate
from reference_dem.collision import collide_pair, collide_wall

RHO = 1220.0


def sphere_mass(r, rho=RHO):
    return rho * 4.0 / 3.0 * math.pi * r ** 3


def walton_psi2(psi1, e, mu, beta0):
    """Foerster et al. (1994) normalised form: psi2 after the impact for psi1 = |g_t| / |n.g| before."""
    if psi1 < 3.5 * mu * (1 + e) / (1 + beta0):
        return -beta0 * psi1
    return psi1 - 3.5 * mu * (1 + e)


def contact_velocity(v1, w1, r1, v2, w2, r2, n):
    """g = v1 - v2 - (r1 w1 + r2 w2) x n (walton_model.md)."""
    return v1 - v2 - np.cross(r1 * w1 + r2 * w2, n)


def split(g, n):
    gn = float(g @ n)
    gt = g - gn * n
    return gn, gt


def angular_momentum(x, v, w, m, r):
    return (np.sum(m[:, None] * np.cross(x, v), axis=0) + np.sum((0.4 * m * r ** 2)[:, None] * w, axis=0))


# psi1 from head-on to grazing, through the sticking/sliding kink
PSI1 = np.concatenate([[0.0], np.geomspace(0.02, 20.0, 40)])
PAIRS = [(0.93, 0.12, 0.35), (0.97, 0.10, 0.24), (0.68, 0.08, 0.29), (0.96, 0.09, 0.0), (0.8, 0.3, -0.2)]


@pytest.mark.parametrize("e,mu,beta0", PAIRS)
def test_pair_operator_matches_walton_unequal_spheres(e, mu, beta0):
    rng = np.random.default_rng(3)
    r1, r2 = 1.6e-3, 1.98e-3
    m1, m2 = sphere_mass(r1, 3860.0), sphere_mass(r2)          # unequal sizes and masses
    radius = np.array([r1, r2])
    mass = np.array([m1, m2])
    inertia = 0.4 * mass * radius ** 2
    n_stick = n_slide = 0
    for psi1 in PSI1:
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        t = np.cross(n, rng.normal(size=3))
        t /= np.linalg.norm(t)
        x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        x[1] = x[0] - (r1 + r2) * n                             # touching, n points from 2 to 1
        w = rng.normal(scale=50.0, size=(2, 3))
        v = rng.normal(scale=0.1, size=(2, 3))
        # set the contact-point relative velocity to (-1 n + psi1 t) m/s by choosing v1
        g_want = -1.0 * n + psi1 * t
        v[0] = g_want + v[1] + np.cross(r1 * w[0] + r2 * w[1], n)
        g = contact_velocity(v[0], w[0], r1, v[1], w[1], r2, n)
        p0 = mass @ v
        L0 = angular_momentum(x, v, w, mass, radius)
        E0 = kinetic_energy(v, w, mass, radius)
        collide_pair(0, 1, n[0], n[1], n[2], r1 + r2, v, w, radius, mass, inertia, e, mu, beta0)
        g2 = contact_velocity(v[0], w[0], r1, v[1], w[1], r2, n)
        gn, gt = split(g, n)
        gn2, gt2 = split(g2, n)
        assert gn2 == pytest.approx(-e * gn, rel=1e-12)
        expect = walton_psi2(psi1, e, mu, beta0)
        if psi1 > 0:
            psi2 = float(gt2 @ gt) / np.linalg.norm(gt) / abs(gn)   # signed, along the incoming tangent
            assert psi2 == pytest.approx(expect, rel=1e-9, abs=1e-12)
            assert np.linalg.norm(np.cross(gt2, gt)) < 1e-12 * max(1.0, psi1)   # no sideways turn
            if expect == pytest.approx(-beta0 * psi1):
                n_stick += 1
            else:
                n_slide += 1
        np.testing.assert_allclose(mass @ v, p0, rtol=0, atol=1e-15 * np.abs(p0).max() + 1e-20)
        np.testing.assert_allclose(angular_momentum(x, v, w, mass, radius), L0, rtol=0,
                                   atol=1e-13 * np.abs(L0).max() + 1e-22)
        assert kinetic_energy(v, w, mass, radius) <= E0 * (1 + 1e-12)
    assert n_stick >= 5 and n_slide >= 5                        # both regimes were exercised


@pytest.mark.parametrize("e,mu,beta0", PAIRS[:3])
def test_wall_operator_matches_walton(e, mu, beta0):
    rng = np.random.default_rng(5)
    r = 1.98e-3
    radius, mass = np.array([r]), np.array([sphere_mass(r)])
    inertia = 0.4 * mass * radius ** 2
    uw = np.array([0.9, 0.0, 0.0])                               # moving wall surface (chain)
    for psi1 in PSI1:
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        t = np.cross(n, rng.normal(size=3))
        t /= np.linalg.norm(t)
        w = rng.normal(scale=50.0, size=(1, 3))
        v = (-0.7 * n + 0.7 * psi1 * t + uw + np.cross(r * w[0], n)).reshape(1, 3)
        g = v[0] - uw - np.cross(r * w[0], n)
        collide_wall(0, n[0], n[1], n[2], uw[0], uw[1], uw[2], v, w, radius, mass, inertia, e, mu, beta0)
        g2 = v[0] - uw - np.cross(r * w[0], n)
        gn, gt = split(g, n)
        gn2, gt2 = split(g2, n)
        assert gn2 == pytest.approx(-e * gn, rel=1e-12)
        if psi1 > 0:
            psi2 = float(gt2 @ gt) / np.linalg.norm(gt) / abs(gn)
            assert psi2 == pytest.approx(walton_psi2(psi1, e, mu, beta0), rel=1e-9, abs=1e-12)


def _post_impact_psi(g_before, g_after, n):
    gn, gt = split(g_before, n)
    gn2, gt2 = split(g_after, n)
    psi1 = np.linalg.norm(gt) / abs(gn)
    psi2 = float(gt2 @ gt) / np.linalg.norm(gt) / abs(gn) if psi1 > 0 else 0.0
    return gn, gn2, psi1, psi2


# backtrack=True: impacts resolved as at first touch, exact at the default tolerance; False: at the detected
# overlap, exact only to O(tolerance), so a fine tolerance is used
MODES = [(True, 0.01, 1e-9), (False, 1e-4, 2e-3)]


@pytest.mark.parametrize("backtrack,tol,acc", MODES)
@pytest.mark.parametrize("angle_deg", [0, 10, 25, 40, 55, 70, 80])
def test_two_sphere_run_matches_walton(angle_deg, backtrack, tol, acc):
    """A full run (ballistic flight, detection at a small overlap) reproduces the analytic impact."""
    e, mu, beta0 = 0.93, 0.12, 0.35
    r1, r2 = 1.6e-3, 1.98e-3
    radius = np.array([r1, r2])
    mass = np.array([sphere_mass(r1, 3860.0), sphere_mass(r2)])
    L = 0.05
    a = math.radians(angle_deg)
    # sphere 2 at rest at the centre; sphere 1 comes along -x with impact parameter b = (r1 + r2) sin(a)
    b = (r1 + r2) * math.sin(a)
    x = np.array([[0.5 * L + 0.01, 0.5 * L + b, 0.5 * L], [0.5 * L, 0.5 * L, 0.5 * L]])
    v = np.array([[-0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])
    w = np.array([[0.0, 0.0, 40.0], [0.0, 0.0, 0.0]])
    # contact normal at touching
    xc1 = np.array([0.5 * L + (r1 + r2) * math.cos(a), 0.5 * L + b, 0.5 * L])
    n = (xc1 - x[1]) / (r1 + r2)
    g0 = contact_velocity(v[0], w[0], r1, v[1], w[1], r2, n)
    pair = np.tile([e, mu, beta0], (1, 1, 1))
    res = simulate(x, v, w, radius, mass, np.zeros(2, int), Box(L, L, L), pair, t_end=0.03,
                   overlap_tolerance=tol, backtrack=backtrack)
    assert res.ok, res.message
    assert res.stats["collisions"] == 1
    g1 = contact_velocity(res.v[0], res.omega[0], r1, res.v[1], res.omega[1], r2, n)
    gn, gn2, psi1, psi2 = _post_impact_psi(g0, g1, n)
    assert gn2 == pytest.approx(-e * gn, rel=acc, abs=acc * abs(gn))
    assert psi2 == pytest.approx(walton_psi2(psi1, e, mu, beta0), abs=acc * max(1.0, psi1))
    if backtrack:   # event-driven positions: the spheres are where exact hard spheres would be
        t_touch = (x[0, 0] - xc1[0]) / 0.5
        np.testing.assert_allclose(res.x[1], x[1] + res.v[1] * (0.03 - t_touch), atol=1e-12)
    np.testing.assert_allclose(mass @ res.v, mass @ v, atol=1e-18)
    L0 = angular_momentum(x, v, w, mass, radius)
    np.testing.assert_allclose(angular_momentum(res.x, res.v, res.omega, mass, radius), L0,
                               atol=1e-12 * np.abs(L0).max())


def _window(U=0.9, n=8):
    d = 3.2e-3
    return Window(Lx=n * (d + 1.6e-3), Y=29e-3, Z=40e-3, d=d, U=U, chain_pitch=d,
                  stationary_pitch=d + 1.6e-3)


def _wall_tables(e, mu, beta0):
    return np.tile([e, mu, beta0], (1, 1, 1)), np.tile([e, mu, beta0], (1, 4, 1))


def _first_rod_contact(x0, v, r, R, axes_x, y_axis, U):
    """Time [s] and index of the first rod (axes at axes_x + U t, y_axis) a ballistic sphere touches."""
    best = (np.inf, -1)
    for k, xa in enumerate(axes_x):
        p = np.array([x0[0] - xa, x0[1] - y_axis])
        q = np.array([v[0] - U, v[1]])
        a, b, c = q @ q, 2 * p @ q, p @ p - (r + R) ** 2
        disc = b * b - 4 * a * c
        if a > 0 and disc > 0:
            tc = (-b - math.sqrt(disc)) / (2 * a)
            if 0 < tc < best[0]:
                best = (tc, k)
    return best


@pytest.mark.parametrize("backtrack,tol,acc", MODES)
@pytest.mark.parametrize("angle_deg", [0, 15, 30, 45, 60, 70])
@pytest.mark.parametrize("which", ["stationary", "chain"])
def test_sphere_rod_run_matches_walton(angle_deg, which, backtrack, tol, acc):
    """A sphere flying into a rod (at rest, or moving with the chain at U): Walton's wall operator with the
    rod's surface velocity and the cylinder normal, at many angles of incidence, with spin and a z component."""
    e, mu, beta0 = 0.97, 0.22, 0.28
    geo = _window()
    r = 1.6e-3
    R = 0.5 * geo.d
    radius, mass = np.array([r]), np.array([sphere_mass(r)])
    a = math.radians(angle_deg)
    U = geo.U if which == "chain" else 0.0
    uw = np.array([U, 0.0, 0.0])
    y_axis, sgn = (0.0, 1.0) if which == "stationary" else (geo.Y, -1.0)  # the gap lies at +y / -y
    pitch, x_first = ((geo.stationary_pitch, geo.stationary_x0) if which == "stationary"
                      else (geo.chain_pitch, geo.chain_x0))
    phi = math.radians(15.0)                                     # contact point off the rod's crest
    n = np.array([math.sin(phi), sgn * math.cos(phi), 0.0])
    t = -np.array([math.cos(phi), -sgn * math.sin(phi), 0.5])
    t /= np.linalg.norm(t)
    vrel = 0.6 * (-n * math.cos(a) + t * math.sin(a))            # rod frame; angle a from the normal
    T = 0.004                                                    # flight time to contact
    k_rod = 3
    xa = x_first + k_rod * pitch
    xc = np.array([xa + U * T, y_axis, 0.0]) + (r + R) * n
    v0 = vrel + uw
    w0 = np.array([10.0, 0.0, -30.0])
    x0 = xc - v0 * T
    axes = x_first + pitch * np.arange(-2, int(round(geo.Lx / pitch)) + 2)
    tc, k_hit = _first_rod_contact(x0, v0, r, R, axes, y_axis, U)
    assert tc == pytest.approx(T) and axes[k_hit] == pytest.approx(xa), "test set-up: another rod is hit first"
    g0 = v0 - uw - np.cross(r * w0, n)
    pair, wall = _wall_tables(e, mu, beta0)
    res = simulate(x0.reshape(1, 3), v0.reshape(1, 3), w0.reshape(1, 3), radius, mass, np.zeros(1, int), geo,
                   pair, wall, t_end=T + 0.002, overlap_tolerance=tol, backtrack=backtrack)
    assert res.ok, res.message
    assert res.stats["collisions"] == 1
    g1 = res.v[0] - uw - np.cross(r * res.omega[0], n)
    gn, gn2, psi1, psi2 = _post_impact_psi(g0, g1, n)
    assert gn2 == pytest.approx(-e * gn, rel=acc)
    assert psi2 == pytest.approx(walton_psi2(psi1, e, mu, beta0), abs=acc * max(1.0, psi1))
    if backtrack:
        x_end = xc + res.v[0] * 0.002
        x_end[0] %= geo.Lx
        np.testing.assert_allclose(res.x[0], x_end, atol=1e-12)


@pytest.mark.parametrize("angle_deg", [0, 20, 45, 60, 75, 85])
@pytest.mark.parametrize("side", [+1, -1])
def test_sphere_side_wall_run_matches_walton(angle_deg, side):
    e_cam, e_far = (0.83, 0.12, 0.34), (0.94, 0.14, 0.51)       # glass (camera side), aluminum (far side)
    geo = _window()
    r = 1.98e-3
    radius, mass = np.array([r]), np.array([sphere_mass(r)])
    wall = np.zeros((1, 4, 3))
    wall[0, 0] = wall[0, 1] = (0.97, 0.22, 0.28)
    wall[0, 2], wall[0, 3] = e_cam, e_far
    e, mu, beta0 = e_cam if side > 0 else e_far
    a = math.radians(angle_deg)
    speed = 0.5
    v0 = np.array([speed * math.sin(a), 0.1, side * speed * math.cos(a)])
    w0 = np.array([20.0, -10.0, 5.0])
    T = 0.003
    xc = np.array([0.01, 0.0145, side * (0.5 * geo.Z - r)])
    x0 = (xc - v0 * T).reshape(1, 3)
    n = np.array([0.0, 0.0, -float(side)])
    g0 = v0 - np.cross(r * w0, n)
    res = simulate(x0, v0.reshape(1, 3), w0.reshape(1, 3), radius, mass, np.zeros(1, int), geo,
                   np.tile([0.9, 0.1, 0.3], (1, 1, 1)), wall, t_end=T + 0.002, overlap_tolerance=0.01)
    assert res.ok, res.message
    assert res.stats["collisions"] == 1
    g1 = res.v[0] - np.cross(r * res.omega[0], n)
    gn, gn2, psi1, psi2 = _post_impact_psi(g0, g1, n)
    assert gn2 == pytest.approx(-e * gn, rel=1e-9)              # plane: the normal is exact
    if psi1 > 0:
        assert psi2 == pytest.approx(walton_psi2(psi1, e, mu, beta0), rel=1e-9, abs=1e-12)


def lattice_state(n_side, L, radii, seed, v_std=0.2):
    """n_side^3 spheres on a jittered simple-cubic lattice in a periodic box of edge L (no overlaps)."""
    rng = np.random.default_rng(seed)
    h = L / n_side
    g = (np.arange(n_side) + 0.5) * h
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    N = len(x)
    species = rng.integers(0, len(radii), N)
    r = np.asarray(radii)[species]
    slack = 0.5 * h - r - 1e-6
    assert np.all(slack > 0)
    x += rng.uniform(-1, 1, (N, 3)) * slack[:, None] / math.sqrt(3)
    v = rng.normal(0, v_std, (N, 3))
    v -= v.mean(axis=0)
    w = rng.normal(0, 100.0, (N, 3))
    return x, v, w, r, species


def test_elastic_frictionless_box_conserves_energy_and_momentum():
    x, v, w, r, sp = lattice_state(7, 0.032, [1.6e-3, 1.98e-3], seed=11)
    m = sphere_mass(r)
    pair = np.zeros((2, 2, 3))
    pair[..., 0] = 1.0
    pair[..., 2] = 0.35                                          # irrelevant when mu_f = 0 (beta = -1)
    e0 = kinetic_energy(v, w, m, r)
    p0 = m @ v
    res = simulate(x, v, w, r, m, sp, Box(0.032, 0.032, 0.032), pair, t_end=0.6, overlap_tolerance=0.005)
    assert res.ok, res.message
    assert res.stats["collisions"] > 20000                       # many collisions per sphere
    assert abs(res.stats["kinetic_energy_J"] / e0 - 1) < 1e-12
    np.testing.assert_allclose(m @ res.v, p0, atol=1e-14 * np.abs(m @ np.abs(v)).max())
    np.testing.assert_allclose(res.omega, w, rtol=1e-10)         # no tangential impulse without friction
    assert res.stats["max_overlap"] <= 0.005 * (1 + 1e-9)


def test_frictional_box_conserves_momentum_and_dissipates():
    x, v, w, r, sp = lattice_state(6, 0.03, [1.6e-3, 1.98e-3], seed=2)
    m = sphere_mass(r)
    pair = np.empty((2, 2, 3))
    pair[:] = (0.93, 0.12, 0.35)
    e0 = kinetic_energy(v, w, m, r)
    p0 = m @ v
    energies = []
    res = simulate(x, v, w, r, m, sp, Box(0.03, 0.03, 0.03), pair, t_end=0.2, output_times=np.linspace(0, 0.2, 11),
                   callback=lambda t, x_, v_, w_, st: energies.append(kinetic_energy(v_, w_, m, r)))
    assert res.ok, res.message
    assert res.stats["collisions"] > 2000 and res.stats["sliding_pp"] > 0
    np.testing.assert_allclose(m @ res.v, p0, atol=1e-14 * np.abs(m @ np.abs(v)).max())
    assert np.all(np.diff(energies) <= 1e-15 * e0) and energies[-1] < 0.9 * e0


def test_deterministic():
    x, v, w, r, sp = lattice_state(5, 0.025, [1.6e-3, 1.98e-3], seed=4)
    m = sphere_mass(r)
    pair = np.empty((2, 2, 3))
    pair[:] = (0.9, 0.1, 0.3)
    a = simulate(x, v, w, r, m, sp, Box(0.025, 0.025, 0.025), pair, t_end=0.05)
    b = simulate(x, v, w, r, m, sp, Box(0.025, 0.025, 0.025), pair, t_end=0.05)
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.v, b.v)


def test_overlap_failure_names_the_knob():
    r = np.array([1.6e-3, 1.6e-3])
    m = sphere_mass(r)
    x = np.array([[0.010, 0.01, 0.01], [0.010 + 2 * 1.6e-3 * 0.8, 0.01, 0.01]])   # 20 % overlap, approaching
    v = np.array([[0.1, 0, 0], [-0.1, 0, 0]])
    res = simulate(x, v, np.zeros((2, 3)), r, m, np.zeros(2, int), Box(0.03, 0.03, 0.03),
                   np.tile([0.9, 0.1, 0.3], (1, 1, 1)), t_end=0.01)
    assert res.status == "overlap"
    # the pair touched before the run started: reported as a persistent contact, not a time-step problem
    assert "already in contact" in res.message and res.stats["failure_knob"] == "overlap_tolerance"
    assert "volume fraction" in res.stats["failure_advice"]


def test_escape_and_collapse_and_speed_are_detected():
    geo = _window()
    r = np.array([1.6e-3])
    m = sphere_mass(r)
    pair, wall = _wall_tables(0.9, 0.1, 0.3)
    # a centre inside a stationary rod has gone through the boundary
    x = np.array([[geo.stationary_x0, 0.5e-3, 0.0]])
    res = simulate(x, np.zeros((1, 3)), np.zeros((1, 3)), r, m, np.zeros(1, int), geo, pair, wall, t_end=1e-3)
    assert res.status == "escape" and "left the domain" in res.message
    # collision rate above the limit
    xs, vs, ws, rs, sps = lattice_state(6, 0.026, [1.6e-3, 1.98e-3], seed=9)
    res = simulate(xs, vs, ws, rs, sphere_mass(rs), sps, Box(0.026, 0.026, 0.026), np.tile([0.9, 0.1, 0.3], (2, 2, 1)),
                   t_end=0.5, collapse_rate=1e-4)
    assert res.status == "collapse" and res.stats["failure_knob"] == "collapse_rate"
    res = simulate(xs, vs, ws, rs, sphere_mass(rs), sps, Box(0.026, 0.026, 0.026), np.tile([0.9, 0.1, 0.3], (2, 2, 1)),
                   t_end=0.01, speed_limit=0.05)
    assert res.status == "speed" and "speed_limit" in res.message
    # a limit below the starting speeds is said to be that, not "kinetic energy grew"
    assert np.linalg.norm(vs, axis=1).max() > 0.05
    assert "from the start" in res.message and res.stats["failure_knob"] == "speed_limit" and res.t == 0.0


def test_bad_input_is_rejected():
    r = np.array([1.6e-3])
    m = sphere_mass(r)
    with pytest.raises(ValueError, match="overlap_tolerance"):
        simulate(np.full((1, 3), 0.01), np.zeros((1, 3)), np.zeros((1, 3)), r, m, np.zeros(1, int),
                 Box(0.03, 0.03, 0.03), np.tile([0.9, 0.1, 0.3], (1, 1, 1)), t_end=1e-3, overlap_tolerance=0.7)
    with pytest.raises(ValueError, match="e <= 1"):
        simulate(np.full((1, 3), 0.01), np.zeros((1, 3)), np.zeros((1, 3)), r, m, np.zeros(1, int),
                 Box(0.03, 0.03, 0.03), np.tile([1.2, 0.1, 0.3], (1, 1, 1)), t_end=1e-3)
    with pytest.raises(ValueError, match="whole multiple"):
        Window(Lx=0.0385, Y=0.029, Z=0.04, d=3.2e-3, U=0.9, chain_pitch=3.2e-3, stationary_pitch=4.8e-3)


def test_residual_gravity_is_ballistic_and_off_by_default():
    r = np.array([1.6e-3])
    m = sphere_mass(r)
    x0 = np.array([[0.01, 0.015, 0.012]])
    v0 = np.array([[0.05, -0.02, 0.01]])
    box = Box(0.03, 0.03, 0.03)
    tab = np.tile([0.9, 0.1, 0.3], (1, 1, 1))
    g = np.array([0.0, -0.1, 0.05])
    T = 0.05
    res = simulate(x0, v0, np.zeros((1, 3)), r, m, np.zeros(1, int), box, tab, t_end=T, gravity=g)
    assert res.ok, res.message
    np.testing.assert_allclose(res.x, x0 + v0 * T + 0.5 * g * T ** 2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.v, v0 + g * T, rtol=0, atol=1e-12)
    res = simulate(x0, v0, np.zeros((1, 3)), r, m, np.zeros(1, int), box, tab, t_end=T)
    np.testing.assert_allclose(res.v, v0, rtol=0, atol=0)


def test_parallel_passes_give_the_serial_trajectory_bit_for_bit():
    """simulate(parallel=True) on 2 numba threads (window: periodic x, moving chain, rods, side walls, gravity on,
    so the flight's gravity terms and the full pair-bound rescan run too) equals the serial kernel bit for bit."""
    import numba
    from granseg.cases import load_case
    from granseg.engines.reference import sphere_arrays, window_geometry
    from granseg.geometry import window_scene
    from granseg.initial import make_initial_state
    case = load_case("test-II")
    scene = window_scene(case)
    a = sphere_arrays(case, make_initial_state(case, scene, seed=3))
    geo = Window(**window_geometry(scene))
    args = (a["x"], a["v"], a["omega"], a["radius"], a["mass"], a["species"], geo, a["pair_impact"], a["wall_impact"])
    before = numba.get_num_threads()
    out = []
    try:
        for par, n in ((False, 1), (True, 2), (True, 1)):
            numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
            out.append(simulate(*args, t_end=2 * case.time_scale, gravity=(0.0, -0.5, 0.2), parallel=par))
    finally:
        numba.set_num_threads(before)
    assert out[0].ok and out[0].stats["collisions"] > 1000
    for r in out[1:]:
        assert r.stats["steps"] == out[0].stats["steps"]
        for q in ("x", "v", "omega", "tally"):
            np.testing.assert_array_equal(getattr(r, q), getattr(out[0], q))
