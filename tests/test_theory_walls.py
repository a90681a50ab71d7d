"""Wall functions of theory_notes.md against independent quadrature and Monte Carlo estimates."""
import numpy as np
import pytest
from scipy.integrate import quad

from granseg.errors import TheoryError
from granseg.theory import walls as W

THETA = np.arcsin((3.2 + 1.6) / (3.2 + 3.57))    # stationary wall of Test I [rad]


def _moment(k, mean):
    """<xi_+^k> for xi ~ Normal(mean, 1) by adaptive quadrature."""
    f = lambda z: z ** k * np.exp(-0.5 * (z - mean) ** 2) / np.sqrt(2 * np.pi)
    return quad(f, 0, np.inf)[0]


@pytest.mark.parametrize("alpha", [-2.0, -0.7, 0.0, 0.3, 1.5, 3.0])
def test_E2_E3_are_gaussian_moments(alpha):
    m = np.sqrt(2) * alpha
    assert W.E2(alpha) == pytest.approx(_moment(2, m), rel=1e-9, abs=1e-12)
    assert W.E3(alpha) == pytest.approx(_moment(3, m), rel=1e-9, abs=1e-12)


def _adaptive(x, theta):
    """Nh, Sh, Dh by scipy's adaptive quadrature over psi (independent of the Gauss-Legendre rule)."""
    a = lambda p: -x * np.sin(p) / np.sqrt(2)
    c = 1 / (2 * np.sin(theta))
    Nh = c * quad(lambda p: np.cos(p) * W.E2(a(p)), -theta, theta, epsabs=1e-13)[0]
    Sh = -c * quad(lambda p: np.sin(p) * W.E2(a(p)), -theta, theta, epsabs=1e-13)[0]
    Dh = c * quad(lambda p: W.E3(a(p)), -theta, theta, epsabs=1e-13)[0]
    return Nh, Sh, Dh


@pytest.mark.parametrize("x", [0.0, 0.2, 1.0, 2.5, 5.0])
@pytest.mark.parametrize("theta", [THETA, np.radians(28.2), np.radians(80)])
def test_rod_integrals_vs_adaptive_quadrature(x, theta):
    got = W.rod_integrals(x, theta)
    ref = _adaptive(x, theta)
    assert np.allclose(got, ref, rtol=1e-10, atol=1e-13)
    assert got[0] == pytest.approx(W.rod_Nh_exact(x, theta), rel=1e-12)


def test_rod_integrals_vs_monte_carlo():
    # sample contact angle (uniform in psi) and a Maxwellian velocity with slip v along x; x_n = -c.k is the
    # approach speed; the integrals are averages of cos(psi) x_n+^2, -sin(psi) x_n+^2, x_n+^3 times theta/sin theta
    rng = np.random.default_rng(7)
    n = 400_000
    xs = 1.7                                             # slip ratio v / sqrt(Tt) (Tt = 1)
    psi = rng.uniform(-THETA, THETA, n)
    c = rng.normal(size=(n, 2)) + np.array([xs, 0.0])    # (c_x, c_y), flow slips at +xs relative to the wall
    k = np.stack([np.sin(psi), np.cos(psi)], axis=1)     # contact normal
    xn = np.maximum(-(c * k).sum(axis=1), 0.0)
    fac = THETA / np.sin(THETA)
    samples = {"Nh": fac * np.cos(psi) * xn ** 2, "Sh": -fac * np.sin(psi) * xn ** 2, "Dh": fac * xn ** 3}
    got = dict(zip(("Nh", "Sh", "Dh"), W.rod_integrals(xs, THETA)))
    for key, smp in samples.items():
        mean, err = smp.mean(), smp.std() / np.sqrt(n)
        assert abs(mean - got[key]) < 4 * err, (key, mean, got[key], err)


def test_linear_and_nonlinear_agree_at_small_slip():
    for e in (1.0, 0.9, 0.62):
        for x in (1e-3, 1e-2, 5e-2):
            sn, qn = W.rod_nonlinear(x, THETA, e)
            sl, ql = W.rod_linear(x, THETA, e)
            assert sl == pytest.approx(sn, rel=2 * x ** 2)           # SN differs at O(x^3)
            # QN agrees at x = 0 exactly and to O(x^2) (1 - e): the notes' form omits a (1 - e) x^2 term
            assert abs(ql - qn) < (1 - e + 1e-3) * x ** 2
        assert W.rod_linear(0.0, THETA, e)[1] == pytest.approx(W.rod_nonlinear(0.0, THETA, e)[1], rel=1e-12)
    # ... and part at large slip, where the linear forms overestimate traction and energy input (notes)
    sn, qn = W.rod_nonlinear(2.5, THETA, 0.9)
    sl, ql = W.rod_linear(2.5, THETA, 0.9)
    assert sl > 1.2 * sn and ql > 1.2 * qn


def test_phi_c_is_slope_of_traction():
    h = 1e-6
    slope = W.rod_nonlinear(h, THETA, 1.0)[0] / h
    assert slope == pytest.approx(np.sqrt(2 / np.pi) * W.phi_c(THETA), rel=1e-9)


def test_zero_flux_restitution_and_slip_inversion():
    x = W.slip_for_traction(0.25, THETA)
    assert W.rod_nonlinear(x, THETA, 1.0)[0] == pytest.approx(0.25, rel=1e-10)
    e = W.zero_flux_restitution(x, THETA)
    assert abs(W.rod_nonlinear(x, THETA, e)[1]) < 1e-12
    with pytest.raises(TheoryError, match="stress ratio"):
        W.slip_for_traction(0.9, np.radians(20))


def test_friction_options():
    x = np.array([1.0, 3.0])
    # sliding with mu = 0 is the smooth rod; friction raises the traction ratio
    s0, q0 = W.bump_wall(x, THETA, 0.97, 0.0, "sliding")
    sn, qn = W.rod_nonlinear(x, THETA, 0.97)
    assert np.allclose(s0, sn) and np.allclose(q0, qn)
    s1, _ = W.bump_wall(x, THETA, 0.97, 0.22, "sliding")
    assert np.all(s1 > sn)
    # (a) is the smooth rod with e - (pi/2) mu
    sa, qa = W.bump_wall(x, THETA, 0.97, 0.22, "effective_restitution")
    assert np.allclose(qa, W.rod_nonlinear(x, THETA, 0.97 - np.pi / 2 * 0.22)[1])
    assert np.all(qa < qn)
    with pytest.raises(TheoryError, match="wall_form"):
        W.bump_wall(x, THETA, 0.97, 0.22, "sliding", "linear")
    with pytest.raises(TheoryError, match="bump_friction"):
        W.bump_wall(x, THETA, 0.97, 0.22, "sticky")


def test_side_walls():
    e, mu, b0 = 0.94, 0.14, 0.51
    bracket = 3.5 * mu ** 2 * (1 + e) - (1 - e)
    assert W.side_sliding_bs(e, mu) == pytest.approx(3 * np.sqrt(6) / 8 * bracket)
    assert W.side_sliding_bs(e, mu, "maxwellian") == pytest.approx(2 / np.sqrt(np.pi) * bracket)
    sn, qn = W.side_sliding(np.array([0.5, -0.5]), e, mu)
    assert np.allclose(sn, [mu, -mu]) and np.allclose(qn, W.side_sliding_bs(e, mu) / np.sqrt(2))
    # rolling: traction linear in the contact slip; at zero slip the flux is pure dissipation
    sr, qr = W.side_rolling(np.array([0.0, 0.1]), e, b0, 7.0)
    assert sr[0] == 0 and sr[1] == pytest.approx(0.1 * W.rolling_traction_factor(e, b0))
    assert qr[0] == pytest.approx(-np.sqrt(2 / np.pi) * ((1 - e) + (1 - b0 ** 2) / (1 + e)))
    assert W.side_rolling(0.0, e, b0, 2.0)[1] > qr[0]          # fewer spin fluctuations, less loss


def _impact_moments(c, k, e):
    """Monte Carlo wall moments of sampled impacts: velocities c (n, dim) against unit wall normals k (n, dim),
    restitution e. Each sample counts at the rate of its approach speed (0 if receding); the normal velocity is
    reversed with e. Returns N (normal impulse, along y), S (tangential impulse, along x) and D (kinetic-energy
    loss), per unit mass and sample."""
    xn = -(c * k).sum(axis=1)
    rate = np.maximum(xn, 0.0)                               # flux of spheres through the contact surface
    c_after = c + ((1 + e) * rate)[:, None] * k
    impulse_on_wall = c - c_after                            # per unit mass
    N = np.mean(rate * -impulse_on_wall[:, 1])
    S = np.mean(rate * impulse_on_wall[:, 0])
    D = np.mean(rate * 0.5 * ((c ** 2).sum(axis=1) - (c_after ** 2).sum(axis=1)))
    return N, S, D


def test_smooth_rod_tractions_and_energy_from_simulated_impacts():
    # Monte Carlo of actual impacts on smooth rods: Maxwellian spheres (Tt = 1, slip xs along +x) hit the exposed
    # arc uniformly in psi at a rate proportional to the approach speed; each impact reverses the normal velocity
    # with restitution e. Summed impulses give N and S, the kinetic-energy loss gives D, and the flux of
    # fluctuation energy into the flow is S v - D (the wall does no work in its own frame).
    rng = np.random.default_rng(11)
    n, xs, e = 400_000, 1.3, 0.8
    psi = rng.uniform(-THETA, THETA, n)
    k = np.stack([np.sin(psi), np.cos(psi)], axis=1)
    c = rng.normal(size=(n, 2)) + np.array([xs, 0.0])
    N, S, D = _impact_moments(c, k, e)
    sn, qn = W.rod_nonlinear(xs, THETA, e)
    assert S / N == pytest.approx(sn, rel=0.01)
    assert (S * xs - D) / N == pytest.approx(qn, abs=0.02 * abs(qn) + 0.005)


@pytest.mark.parametrize("theta", [np.radians(30), np.radians(55), np.radians(85)])
def test_hemisphere_integrals_closed_forms(theta):
    x = np.array([0.0, 0.3, 1.0, 2.5])
    Nh, Sh, Dh = W.hemisphere_integrals(x, theta)
    assert np.allclose(Nh, 0.5 * (1 + np.sin(theta) ** 2 / 4 * x ** 2), rtol=1e-10)
    h = 1e-6
    slope = W.hemisphere_nonlinear(h, theta, 1.0)[0] / h
    assert slope == pytest.approx(np.sqrt(2 / np.pi) * W.phi_s(theta), rel=1e-8)
    for e in (1.0, 0.8):
        assert W.hemisphere_linear(0.0, theta, e)[1] == pytest.approx(W.hemisphere_nonlinear(0.0, theta, e)[1],
                                                                      rel=1e-10, abs=1e-14)
        sn, qn = W.hemisphere_nonlinear(0.02, theta, e)
        sl, ql = W.hemisphere_linear(0.02, theta, e)
        assert sl == pytest.approx(sn, rel=1e-3) and abs(ql - qn) < (1 - e + 1e-3) * 0.02 ** 2


def test_hemisphere_integrals_vs_monte_carlo_impacts():
    # spheres hitting smooth hemispherical caps: contact points uniform in area on the cap (weight sin psi), rate
    # proportional to the approach speed; impulses and energy loss as in the rod test
    rng = np.random.default_rng(5)
    n, xs, e, theta = 500_000, 1.1, 0.85, np.radians(50)
    cos_psi = rng.uniform(np.cos(theta), 1.0, n)           # uniform in area on the cap
    sin_psi = np.sqrt(1 - cos_psi ** 2)
    phi = rng.uniform(0, 2 * np.pi, n)
    k = np.stack([sin_psi * np.cos(phi), cos_psi, sin_psi * np.sin(phi)], axis=1)
    c = rng.normal(size=(n, 3)) + np.array([xs, 0.0, 0.0])
    N, S, D = _impact_moments(c, k, e)
    sn, qn = W.hemisphere_nonlinear(xs, theta, e)
    assert S / N == pytest.approx(sn, rel=0.015)
    assert (S * xs - D) / N == pytest.approx(qn, abs=0.02 * abs(qn) + 0.005)
