"""Boundary functions of the kinetic theory: bumpy rod walls (eqs 19-23) and flat side walls (eqs 17-18).

The paper leaves these "complicated functions" unwritten; the forms here follow ../shared/docs/theory_notes.md and
every formula carries its source label: [P] paper, [D] derived for this project (Richman-type assumptions, checked
by quadrature and Monte Carlo in tests/test_theory_walls.py), [C] as coded in MFiX (bc_theta.f, Jenkins
small-friction branch), [G] a modelling choice (each one is a named option of `TheoryOptions`).

Everything is dimensionless and vectorised. The slip ratio is x = v / sqrt(Tt), where v [m/s] is the mean velocity
of the flow relative to the wall and Tt = T / mbar [m^2/s^2] the variance of one velocity component (mbar = m_AB/2).
Each wall is described by two ratios:

    SN(x) = S / N                traction ratio, S the wall shear stress, N = P the normal stress
    QN(x) = Q / (N sqrt(Tt))     Q the flux of fluctuation energy from the wall into the flow [W/m^2]

and the paper's constants follow as b = r_AB Q / (2 kappa T) and f = SN sqrt(pi Tt / 2) [D].
"""
from __future__ import annotations

import numpy as np
from scipy.special import erf

from ..errors import TheoryError

SQRT_PI = np.sqrt(np.pi)
SQRT_2_PI = np.sqrt(2.0 / np.pi)

BUMP_FRICTION = ("effective_restitution", "sliding", "sliding_moving", "frictionless")
WALL_FORMS = ("nonlinear", "linear")
SIDE_WALLS = ("sliding", "rolling", "auto", "none")
SIDE_FLUX = ("mfix", "maxwellian")
BUMP_SHAPES = ("rods", "hemispheres")


# --------------------------------------------------------------------------- Gaussian moments [D]
def E2(alpha):
    """E2(alpha) = <xi_+^2> for xi ~ Normal(sqrt(2) alpha, 1) [D]:
    1/2 [(1 + 2 alpha^2)(1 + erf alpha) + (2/sqrt(pi)) alpha exp(-alpha^2)]."""
    a = np.asarray(alpha, dtype=float)
    return 0.5 * ((1.0 + 2.0 * a * a) * (1.0 + erf(a)) + 2.0 / SQRT_PI * a * np.exp(-a * a))


def E3(alpha):
    """E3(alpha) = <xi_+^3> for xi ~ Normal(sqrt(2) alpha, 1) [D]:
    (1/sqrt 2) [(2 alpha^3 + 3 alpha)(1 + erf alpha) + (2/sqrt(pi))(alpha^2 + 1) exp(-alpha^2)]."""
    a = np.asarray(alpha, dtype=float)
    return ((2.0 * a ** 3 + 3.0 * a) * (1.0 + erf(a)) + 2.0 / SQRT_PI * (a * a + 1.0) * np.exp(-a * a)) / np.sqrt(2.0)


_GL_CACHE = {}


def _gauss_legendre(n):
    if n not in _GL_CACHE:
        _GL_CACHE[n] = np.polynomial.legendre.leggauss(n)
    return _GL_CACHE[n]


def rod_integrals(x, theta, n_gauss=32):
    """Nh, Sh, Dh of a wall of smooth hemi-cylindrical rods [D] (contacts uniform in the polar angle
    psi in [-theta, theta] with weight dpsi / (2 sin theta); alpha = -x sin(psi) / sqrt 2):

        Nh = 1/(2 sin theta) Int cos(psi) E2 dpsi
        Sh = -1/(2 sin theta) Int sin(psi) E2 dpsi
        Dh = 1/(2 sin theta) Int E3 dpsi

    x: slip ratio v/sqrt(Tt), any shape; theta: bumpiness [rad] (eq 21), scalar or broadcastable.
    Gauss-Legendre with n_gauss points. Returns three arrays of the broadcast shape.
    """
    x, theta = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(theta, dtype=float))
    t, w = _gauss_legendre(n_gauss)
    psi = theta[..., None] * t                                  # (..., n_gauss)
    wt = (theta[..., None] * w) / (2.0 * np.sin(theta[..., None]))
    alpha = -x[..., None] * np.sin(psi) / np.sqrt(2.0)
    e2 = E2(alpha)
    Nh = np.sum(wt * np.cos(psi) * e2, axis=-1)
    Sh = -np.sum(wt * np.sin(psi) * e2, axis=-1)
    Dh = np.sum(wt * E3(alpha), axis=-1)
    return Nh, Sh, Dh


def rod_Nh_exact(x, theta):
    """Closed form Nh = 1/2 [1 + (sin^2 theta / 3) x^2] [D] (a check on the quadrature)."""
    return 0.5 * (1.0 + np.sin(theta) ** 2 / 3.0 * np.asarray(x, dtype=float) ** 2)


def phi_c(theta):
    """Phi_c = (theta - sin theta cos theta) / sin theta, the small-slip traction factor of rods [D]."""
    return (theta - np.sin(theta) * np.cos(theta)) / np.sin(theta)


# --------------------------------------------------------------------------- rod walls
def rod_nonlinear(x, theta, e_w, n_gauss=32):
    """Smooth (frictionless) rods, full nonlinear-in-slip forms [D]:
    SN = Sh/Nh,  QN = [Sh x - (1 - e_w) Dh / 2] / Nh. Shapes broadcast."""
    Nh, Sh, Dh = rod_integrals(x, theta, n_gauss)
    return Sh / Nh, (Sh * x - 0.5 * (1.0 - e_w) * Dh) / Nh


def rod_linear(x, theta, e_w):
    """Smooth rods, small-slip (linear) forms [D] (theory_notes.md):
    SN = sqrt(2/pi) Phi_c x,  QN = sqrt(2/pi) [Phi_c (1 - 3/4 (1 - e_w)) x^2 - (1 - e_w) theta / sin theta].

    Note: the notes' QN omits the O((1 - e_w) x^2) term that the expansion of 1/Nh adds,
    +sqrt(2/pi)(1 - e_w) theta sin(theta) x^2 / 3; it is kept as written (tests bound the difference)."""
    x = np.asarray(x, dtype=float)
    pc = phi_c(theta)
    SN = SQRT_2_PI * pc * x
    QN = SQRT_2_PI * (pc * (1.0 - 0.75 * (1.0 - e_w)) * x * x - (1.0 - e_w) * theta / np.sin(theta))
    return SN, QN


def rod_sliding(x, theta, e_w, mu_w, n_gauss=32):
    """Frictional rods, every impact sliding (large slip, x >> 1) [D] / option (b) [G]:
    SN = (Sh + mu_w Nh) / (Nh - mu_w Sh),
    QN = [Sh x - (1 - e_w) Dh / 2 + (7/4) mu_w^2 (1 + e_w) Dh] / (Nh - mu_w Sh).
    The friction terms take the sign of the slip so that SN stays odd in x."""
    Nh, Sh, Dh = rod_integrals(x, theta, n_gauss)
    m = mu_w * np.sign(np.asarray(x, dtype=float))
    den = Nh - m * Sh
    return (Sh + m * Nh) / den, (Sh * x - 0.5 * (1.0 - e_w) * Dh + 1.75 * mu_w ** 2 * (1.0 + e_w) * Dh) / den


# --------------------------------------------------------------------------- hemispherical bumps [D]
def hemisphere_integrals(x, theta, n_gauss=24, n_phi=32):
    """Nh, Sh, Dh of a wall of smooth hemispherical bumps [D] (theory_notes.md): contact normal
    k = (sin psi cos phi, cos psi, sin psi sin phi), psi in [0, theta], weight sin psi dpsi dphi / (pi sin^2 theta),
    alpha = -x sin(psi) cos(phi) / sqrt 2; same integrands as the rods. Gauss-Legendre in psi, trapezoid in phi
    (periodic). x any shape, theta scalar [rad]."""
    x = np.asarray(x, dtype=float)
    t, w = _gauss_legendre(n_gauss)
    psi = 0.5 * theta * (t + 1.0)
    wpsi = 0.5 * theta * w * np.sin(psi)
    phi = 2.0 * np.pi * np.arange(n_phi) / n_phi
    wgt = (wpsi[:, None] * (2.0 * np.pi / n_phi)) / (np.pi * np.sin(theta) ** 2)       # (n_gauss, n_phi)
    sp, cp = np.sin(psi)[:, None], np.cos(psi)[:, None]
    alpha = -x[..., None, None] * sp * np.cos(phi) / np.sqrt(2.0)
    e2 = E2(alpha)
    Nh = np.sum(wgt * cp * e2, axis=(-2, -1))
    Sh = -np.sum(wgt * sp * np.cos(phi) * e2, axis=(-2, -1))
    Dh = np.sum(wgt * E3(alpha), axis=(-2, -1))
    return Nh, Sh, Dh


def phi_s(theta):
    """Phi_s = (2/3)(1 - cos theta)(2 + cos theta)/(1 + cos theta), small-slip traction factor of hemispheres [D]."""
    c = np.cos(theta)
    return 2.0 / 3.0 * (1.0 - c) * (2.0 + c) / (1.0 + c)


def hemisphere_nonlinear(x, theta, e_w):
    """Smooth hemispherical bumps, full forms [D]: SN = Sh/Nh, QN = [Sh x - (1 - e_w) Dh/2]/Nh."""
    Nh, Sh, Dh = hemisphere_integrals(x, theta)
    return Sh / Nh, (Sh * x - 0.5 * (1.0 - e_w) * Dh) / Nh


def hemisphere_linear(x, theta, e_w):
    """Smooth hemispherical bumps, small-slip forms [D] (the rods' expansion repeated for the cap weight):
    SN = sqrt(2/pi) Phi_s x, QN = sqrt(2/pi) [Phi_s (1 - 3/4 (1 - e_w)) x^2 - 2 (1 - e_w)/(1 + cos theta)]."""
    x = np.asarray(x, dtype=float)
    ps = phi_s(theta)
    return (SQRT_2_PI * ps * x,
            SQRT_2_PI * (ps * (1.0 - 0.75 * (1.0 - e_w)) * x * x - 2.0 * (1.0 - e_w) / (1.0 + np.cos(theta))))


def bump_wall(x, theta, e_w, mu_w, friction="effective_restitution", form="nonlinear", n_gauss=32, shape="rods"):
    """SN, QN of one bumpy rod wall for sphere-rod impacts (e_w, mu_w) (Table 1).

    friction [G]:
      "effective_restitution" (a): smooth-rod forms with e_w,eff = e_w - (pi/2) mu_w, by analogy with eq 13;
      "sliding" (b): rod_sliding (valid for x >> 1 only);
      "frictionless": smooth-rod forms with e_w (friction ignored).
    form: "nonlinear" (full integrals, default) or "linear" (small-slip limit; not defined with "sliding").
    shape [G]: "rods" (hemi-cylinders along z, the cell's bumps) or "hemispheres" (sphere bumps).
    """
    if shape == "hemispheres":
        if friction == "sliding":
            raise TheoryError("option bump_shape='hemispheres' has no sliding form -- fix: use "
                              "bump_friction=effective_restitution or frictionless with hemispheres")
        e = e_w - 0.5 * np.pi * mu_w if friction == "effective_restitution" else e_w
        if friction not in ("effective_restitution", "frictionless"):
            raise TheoryError(f"unknown bump_friction {friction!r}; use one of {BUMP_FRICTION}")
        if form not in WALL_FORMS:
            raise TheoryError(f"unknown wall_form {form!r}; use one of {WALL_FORMS}")
        return hemisphere_nonlinear(x, theta, e) if form == "nonlinear" else hemisphere_linear(x, theta, e)
    if shape != "rods":
        raise TheoryError(f"unknown bump_shape {shape!r}; use one of {BUMP_SHAPES}")
    if friction == "sliding":
        if form != "nonlinear":
            raise TheoryError("option bump_friction='sliding' needs wall_form='nonlinear' (the sliding forms are "
                              "large-slip expressions); choose wall_form='nonlinear' or another bump_friction")
        return rod_sliding(x, theta, e_w, mu_w, n_gauss)
    if friction == "effective_restitution":
        e = e_w - 0.5 * np.pi * mu_w
    elif friction == "frictionless":
        e = e_w
    else:
        raise TheoryError(f"unknown bump_friction {friction!r}; use one of {BUMP_FRICTION}")
    if form == "nonlinear":
        return rod_nonlinear(x, theta, e, n_gauss)
    if form == "linear":
        return rod_linear(x, theta, e)
    raise TheoryError(f"unknown wall_form {form!r}; use one of {WALL_FORMS}")


def zero_flux_restitution(x, theta, n_gauss=32):
    """The rod restitution e_w for which a smooth rod wall at slip ratio x neither feeds nor drains
    fluctuation energy (QN = 0): e_w = 1 - 2 Sh x / Dh [D]. Used by the exact solution and continuation."""
    Nh, Sh, Dh = rod_integrals(x, theta, n_gauss)
    return 1.0 - 2.0 * Sh * x / Dh


def slip_for_traction(ratio, theta, n_gauss=32, x_max=50.0):
    """Slip ratio x >= 0 with smooth-rod SN(x) = ratio (SN is monotonic in x for x >= 0), by bisection [D]."""
    sn_max = rod_nonlinear(x_max, theta, 1.0, n_gauss)[0]
    if not 0.0 <= ratio < sn_max:
        raise TheoryError(f"stress ratio S/P = {ratio:.4g} cannot be carried by rods of bumpiness theta = "
                          f"{np.degrees(theta):.1f} deg (maximum {float(sn_max):.3g}); the case is too dissipative "
                          "for a homogeneous start: lower the restitution deficit or raise the bumpiness")
    lo, hi = 0.0, x_max
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if rod_nonlinear(mid, theta, 1.0, n_gauss)[0] < ratio:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# --------------------------------------------------------------------------- flat side walls
def side_sliding_bs(e_w, mu_w, flux="mfix"):
    """b_s of eq (18) for flat frictional walls with every impact sliding:
    "mfix" [C]:        b_s = (3 sqrt 6 / 8) [(7/2) mu_w^2 (1 + e_w) - (1 - e_w)]
    "maxwellian" [D]:  b_s = (2 / sqrt pi) [(7/2) mu_w^2 (1 + e_w) - (1 - e_w)]  (large-slip prefactor)
    b_s > 0 feeds the flow; the energy flux is b_s P sqrt(T / m_AB)."""
    bracket = 3.5 * np.asarray(mu_w, dtype=float) ** 2 * (1.0 + e_w) - (1.0 - e_w)
    if flux == "mfix":
        return 3.0 * np.sqrt(6.0) / 8.0 * bracket
    if flux == "maxwellian":
        return 2.0 / SQRT_PI * bracket
    raise TheoryError(f"unknown side_flux {flux!r}; use one of {SIDE_FLUX}")


def side_sliding(x_c, e_w, mu_w, flux="mfix"):
    """SN, QN of a sliding flat wall: tau_xz = mu_w P opposing the slip (eq 17) [P];
    QN = b_s sqrt(T/m_AB)/sqrt(Tt) = b_s / sqrt 2 (eq 18 with Tt = 2 T / m_AB) [P]/[C]/[D]."""
    x_c = np.asarray(x_c, dtype=float)
    SN = mu_w * np.sign(x_c)
    QN = np.broadcast_to(side_sliding_bs(e_w, mu_w, flux) / np.sqrt(2.0), np.shape(SN) or ()) + 0.0 * x_c
    return SN, QN


def rolling_traction_factor(e_w, beta0):
    """k = SN / x_c of a rolling flat wall: (2/7) ((1 + beta0)/(1 + e_w)) sqrt(2/pi) [D]."""
    return 2.0 / 7.0 * (1.0 + beta0) / (1.0 + e_w) * SQRT_2_PI


def side_rolling(x_c, e_w, beta0, k_s=7.0):
    """SN, QN of a flat wall where spheres roll (spin = half the vorticity) [D]:
    SN = (2/7)((1+beta0)/(1+e_w)) sqrt(2/pi) x_c,
    QN = sqrt(2/pi) [(1+beta0)^2 x_c^2 / (7 (1+e_w)) - (1 - e_w) - k_s (1 - beta0^2) / (7 (1+e_w))],
    x_c = v_c / sqrt(Tt), v_c the mean slip of the contact point; k_s = 7 (rotational equipartition) or 2 [G]."""
    x_c = np.asarray(x_c, dtype=float)
    SN = rolling_traction_factor(e_w, beta0) * x_c
    QN = SQRT_2_PI * ((1.0 + beta0) ** 2 * x_c ** 2 / (7.0 * (1.0 + e_w)) - (1.0 - e_w)
                      - k_s * (1.0 - beta0 ** 2) / (7.0 * (1.0 + e_w)))
    return SN, QN
