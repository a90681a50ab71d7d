"""Transport coefficients of the binary mixture, paper section 2, eqs (7)-(14) and (25)-(27).

All functions are vectorised numpy: scalar or array arguments broadcast against each other and the result has the
broadcast shape. SI units: nu [-], n [1/m^3], T [J] (the paper's mixture temperature in energy units, eq 4),
r_AB [m] (sum of the two radii), m_AB [kg] (sum of the two masses). Source labels as in
../shared/docs/theory_notes.md: [P] paper, [D] derived for this project, [G] modelling choice.

The corrections for slightly different species use the cross-section mean number fraction fbar_A (the overbar of
eqs 7, 8, 12, 14), delta_r = r_A/r_B - 1 and delta_m = (m_A - m_B)/(m_A + m_B).
"""
from __future__ import annotations

import numpy as np

SQRT_2_PI = np.sqrt(2.0 / np.pi)


def G(nu):
    """G(nu) = nu (2 - nu) / (2 (1 - nu)^3) = nu g0 (Carnahan-Starling), eq (9) [P]."""
    nu = np.asarray(nu, dtype=float)
    return nu * (2.0 - nu) / (2.0 * (1.0 - nu) ** 3)


def H(nu):
    """H(nu) = dG/dnu, eq (27) [P]; closed form 1/(1-nu)^2 + 3 G/(1-nu) [D, differentiating eq 9]."""
    nu = np.asarray(nu, dtype=float)
    return 1.0 / (1.0 - nu) ** 2 + 3.0 * G(nu) / (1.0 - nu)


def J(nu):
    """J(nu) = 1 + (pi/12) [1 + 5/(8 G)]^2, eq (10) [P]."""
    return 1.0 + np.pi / 12.0 * (1.0 + 5.0 / (8.0 * G(nu))) ** 2


def M(nu):
    """M(nu) = 1 + (9 pi/32) [1 + 5/(12 G)]^2, eq (11) [P]."""
    return 1.0 + 9.0 * np.pi / 32.0 * (1.0 + 5.0 / (12.0 * G(nu))) ** 2


def Gamma(nu):
    """Gamma(nu) = (179/29) G + 105/116, eq (25) [P]: the mass-difference segregation coefficient."""
    return 179.0 / 29.0 * G(nu) + 105.0 / 116.0


def R(nu):
    """R(nu), eq (26) [P]: the size-difference segregation coefficient."""
    nu = np.asarray(nu, dtype=float)
    g, h = G(nu), H(nu)
    a = nu * (3.0 - nu) / (2.0 - nu)
    return (5.0 / 58.0 * (2.0 + a - 12.0 / 5.0 * g)
            + 2.0 * g * (3.0 + a)
            - 12.0 * nu * h * (1.0 + 4.0 * g) / (1.0 + 4.0 * g + 4.0 * nu * h))


def e_effective(e, mu_f):
    """Effective restitution including modest friction, e_eff = e - (pi/2) mu_f, eq (13) [P] (Zhang 1993)."""
    return np.asarray(e, dtype=float) - 0.5 * np.pi * np.asarray(mu_f, dtype=float)


def pressure_factor(fbar_A, delta_r):
    """Size correction of eq (14): 1 - 3 (fbar_A - 1/2) delta_r [P]."""
    return 1.0 - 3.0 * (fbar_A - 0.5) * delta_r


def number_density(nu, r_AB, fbar_A=0.5, delta_r=0.0, f_A=None, r_A=None, r_B=None, model="paper"):
    """Mixture number density n [1/m^3] at volume fraction nu.

    model "paper" [D]: n = 6 nu / (pi r_AB^3) [1 - 3 (fbar_A - 1/2) delta_r], the linearisation in delta_r implied
        by eq (14) (so that P = n T (1 + 4 G) G-wise, as for a single species of radius r_AB/2).
    model "exact" [G]: n = nu / ((4 pi/3)(f_A r_A^3 + (1 - f_A) r_B^3)) with the local number fraction f_A.
    """
    nu = np.asarray(nu, dtype=float)
    if model == "paper":
        return 6.0 * nu / (np.pi * r_AB ** 3) * pressure_factor(fbar_A, delta_r)
    if model == "exact":
        if f_A is None or r_A is None or r_B is None:
            raise ValueError("number_density(model='exact') needs f_A, r_A and r_B")
        return nu / (4.0 / 3.0 * np.pi * (f_A * r_A ** 3 + (1.0 - f_A) * r_B ** 3))
    raise ValueError(f"unknown number-density model {model!r}; use 'paper' or 'exact'")


def viscosity(n, T, nu, r_AB, m_AB, fbar_A=0.5, delta_r=0.0, delta_m=0.0):
    """Shear viscosity mu [Pa s], eq (7) [P]:
    mu = (4/5) sqrt(2/pi) n r_AB sqrt(m_AB T) G J [1 + (fbar_A - 1/2)(delta_r + delta_m)]."""
    return (0.8 * SQRT_2_PI * n * r_AB * np.sqrt(m_AB * np.asarray(T, dtype=float)) * G(nu) * J(nu)
            * (1.0 + (fbar_A - 0.5) * (delta_r + delta_m)))


def conductivity(n, T, nu, r_AB, m_AB, fbar_A=0.5, delta_r=0.0, delta_m=0.0):
    """Conductivity of fluctuation energy kappa [1/(m s)] (q = -kappa dT/dy with T in J), eq (8) [P]:
    kappa = 4 sqrt(2/pi) n r_AB sqrt(T/m_AB) G M [1 + (fbar_A - 1/2)(delta_r - delta_m)]."""
    return (4.0 * SQRT_2_PI * n * r_AB * np.sqrt(np.asarray(T, dtype=float) / m_AB) * G(nu) * M(nu)
            * (1.0 + (fbar_A - 0.5) * (delta_r - delta_m)))


def dissipation(n, T, nu, r_AB, m_AB, e_eff, fbar_A=0.5, delta_r=0.0, delta_m=0.0):
    """Collisional dissipation rate per unit volume gamma [W/m^3], eq (12) [P]:
    gamma = 24 sqrt(2/pi) n T^(3/2) / (r_AB sqrt(m_AB)) G (1 - e_eff) [1 - (fbar_A - 1/2)(delta_r + delta_m)]."""
    T = np.asarray(T, dtype=float)
    return (24.0 * SQRT_2_PI * n * T ** 1.5 / (r_AB * np.sqrt(m_AB)) * G(nu) * (1.0 - e_eff)
            * (1.0 - (fbar_A - 0.5) * (delta_r + delta_m)))


def pressure(nu, T, r_AB, fbar_A=0.5, delta_r=0.0):
    """Mixture pressure P [Pa], eq (14) [P]:
    P = 24 nu T / (pi r_AB^3) [1 - 3 (fbar_A - 1/2) delta_r] [1 + 1/(4 G)] G."""
    nu = np.asarray(nu, dtype=float)
    return (24.0 * nu * np.asarray(T, dtype=float) / (np.pi * r_AB ** 3) * pressure_factor(fbar_A, delta_r)
            * (G(nu) + 0.25))


def pressure_shape(nu):
    """Pi(nu) = nu (G + 1/4): eq (14) is P = (24 T / (pi r_AB^3)) [size factor] Pi(nu) [D, rearranged]."""
    nu = np.asarray(nu, dtype=float)
    return nu * (G(nu) + 0.25)


def dlnPi_dnu(nu):
    """d ln Pi / d nu = (G + 1/4 + nu H) / (nu (G + 1/4)) [D]; used to carry nu along a profile at constant P."""
    nu = np.asarray(nu, dtype=float)
    g = G(nu)
    return (g + 0.25 + nu * H(nu)) / (nu * (g + 0.25))


def invert_pressure(P, T, r_AB, fbar_A=0.5, delta_r=0.0, nu_max=0.7, tol=1e-13):
    """Volume fraction nu with pressure(nu, T) = P, eq (14) inverted by safeguarded Newton (Pi is monotonic).

    P [Pa], T [J], arrays broadcast; returns nu, same shape, in (0, nu_max). Raises ValueError if P is out of range.
    """
    target = np.asarray(P, dtype=float) * np.pi * r_AB ** 3 / (24.0 * np.asarray(T, dtype=float)
                                                              * pressure_factor(fbar_A, delta_r))
    target = np.atleast_1d(target).astype(float)
    if np.any(~np.isfinite(target)) or np.any(target <= 0) or np.any(target >= pressure_shape(nu_max)):
        raise ValueError("pressure out of the range of eq (14) for 0 < nu < nu_max")
    lo, hi = np.zeros_like(target), np.full_like(target, nu_max)
    nu = np.minimum(target, 0.5 * nu_max)
    for _ in range(100):
        f = pressure_shape(nu) - target
        lo = np.where(f < 0, nu, lo)
        hi = np.where(f > 0, nu, hi)
        step = f / (G(nu) + 0.25 + nu * H(nu))
        new = nu - step
        bad = (new <= lo) | (new >= hi)
        new = np.where(bad, 0.5 * (lo + hi), new)
        if np.all(np.abs(new - nu) < tol):
            nu = new
            break
        nu = new
    return nu.reshape(np.shape(np.asarray(P) * np.asarray(T)))


def segregation_coefficient(nu, delta_r, delta_m):
    """R(nu) delta_r + Gamma(nu) delta_m: eq (24) reads df_A/dy = -f_A (1 - f_A) (dlnT/dy) times this [P]."""
    return R(nu) * delta_r + Gamma(nu) * delta_m
