"""Transport coefficients, eqs 7-14 and 25-27: limits and identities."""
import numpy as np
import pytest

from granseg.theory import coefficients as C


def test_dilute_limit_chapman_enskog():
    # [D] eqs 7-8 reduce to mu = (5/16 sigma^2) sqrt(m T/pi), kappa = (75/64 sigma^2) sqrt(T/(pi m)) for one species
    r, rho, T = 1.6e-3, 1220.0, 3.7e-9          # radius [m], density [kg/m^3], T [J]
    m = rho * 4 / 3 * np.pi * r ** 3
    sigma = 2 * r
    for nu in (1e-5, 1e-6):
        n = C.number_density(nu, 2 * r)
        mu = C.viscosity(n, T, nu, 2 * r, 2 * m)
        ka = C.conductivity(n, T, nu, 2 * r, 2 * m)
        mu_ce = 5 / (16 * sigma ** 2) * np.sqrt(m * T / np.pi)
        ka_ce = 75 / (64 * sigma ** 2) * np.sqrt(T / (np.pi * m))
        assert mu == pytest.approx(mu_ce, rel=5 * nu)
        assert ka == pytest.approx(ka_ce, rel=5 * nu)


def test_H_is_derivative_of_G():
    nu = np.linspace(0.02, 0.6, 30)
    h = 1e-6
    num = (C.G(nu + h) - C.G(nu - h)) / (2 * h)
    assert np.allclose(C.H(nu), num, rtol=1e-7)


def test_monodisperse_pressure_is_nT_1_plus_4G():
    nu = np.linspace(0.05, 0.6, 12)
    r_AB, T = 3.2e-3, 1e-8
    n = C.number_density(nu, r_AB)
    assert np.allclose(C.pressure(nu, T, r_AB), n * T * (1 + 4 * C.G(nu)), rtol=1e-13)


def test_number_density_paper_vs_exact_linear_in_delta_r():
    rB = 2e-3
    for dr in (0.01, -0.02):
        rA = rB * (1 + dr)
        f = 0.3
        exact = C.number_density(0.3, rA + rB, model="exact", f_A=f, r_A=rA, r_B=rB)
        paper = C.number_density(0.3, rA + rB, fbar_A=f, delta_r=dr)
        assert abs(paper / exact - 1) < 3 * dr ** 2 * 10   # agree to first order in delta_r


def test_invert_pressure_roundtrip_and_range_error():
    nu = np.array([0.01, 0.2, 0.45, 0.62])
    T = np.array([1e-9, 2e-8, 5e-7, 1e-8])
    P = C.pressure(nu, T, 3.5e-3, 0.4, -0.2)
    assert np.allclose(C.invert_pressure(P, T, 3.5e-3, 0.4, -0.2), nu, rtol=1e-10)
    with pytest.raises(ValueError):
        C.invert_pressure(-1.0, 1e-8, 3.5e-3)


def test_segregation_coefficients_values():
    # hand evaluation of eqs 25-27 at nu = 0.4 (G = 1.4815, H = 10.185)
    assert C.G(0.4) == pytest.approx(0.4 * 1.6 / (2 * 0.6 ** 3))
    assert C.Gamma(0.4) == pytest.approx(179 / 29 * C.G(0.4) + 105 / 116)
    g, h = C.G(0.4), C.H(0.4)
    a = 0.4 * 2.6 / 1.6
    r = 5 / 58 * (2 + a - 2.4 * g) + 2 * g * (3 + a) - 12 * 0.4 * h * (1 + 4 * g) / (1 + 4 * g + 1.6 * h)
    assert C.R(0.4) == pytest.approx(r, rel=1e-14)
    assert C.R(0.4) < 0 < C.Gamma(0.4)
    assert C.e_effective(0.93, 0.12) == pytest.approx(0.93 - np.pi / 2 * 0.12)
