"""The window BVP: exact homogeneous shear, monodisperse limit, Test I/II qualitative checks, errors, CLI."""
import math

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from granseg.cases import load_case
from granseg.cli import main
from granseg.errors import TheoryError
from granseg.theory import TheoryOptions, TheoryParams, WallImpacts, solve_params, solve_window
from granseg.theory import coefficients as C
from granseg.theory import walls as W

COLUMNS = ["y", "y_over_Y", "u_over_U", "sqrtT_over_U", "nu", "f_A", "phi_A", "phi_B"]


def _mono_params(nu_bar=0.3, e=0.95, theta=math.radians(45.0), e_w=0.9, U=1.0):
    r, rho = 1.6e-3, 1220.0
    m = rho * 4 / 3 * math.pi * r ** 3
    Y, d = 0.029, 0.0032
    wall = WallImpacts.uniform(e_w)
    return TheoryParams(U=U, Y=Y, d=d, Y_prime=Y - d - 2 * r, Z_prime=0.04 - 2 * r, r=(r, r), m=(m, m),
                        nu_bar=nu_bar, fbar_A=0.5, pair_e=(e, e, e), pair_mu=(0.0, 0.0, 0.0), theta_0=theta,
                        theta_Y=theta, bump_0=wall, bump_Y=wall, side_plus=wall, side_minus=wall)


def _exact_homogeneous(p, e):
    """theory_notes.md, 'An exact solution': S/P, slip ratio x*, zero-flux e_w and T_dagger, written out
    independently of the solver from eqs 7, 10, 12, 14."""
    g, j = C.G(p.nu_bar), C.J(p.nu_bar)
    ratio = math.sqrt(192 / (5 * math.pi) * g ** 2 * j * (1 - e) / (1 + 4 * g) ** 2)
    x = brentq(lambda s: W.rod_nonlinear(s, p.theta_0, 1.0)[0] - ratio, 1e-9, 40)
    Nh, Sh, Dh = W.rod_integrals(x, p.theta_0)
    e_w = 1 - 2 * Sh * x / Dh
    K = ratio * (1 + 4 * g) / (0.8 * 2 / math.sqrt(math.pi) * g * j)    # r_AB (du/dy) / sqrt(Tt)
    sqrt_tt = p.U / (K * p.Y_prime / p.r_AB + 2 * x)                   # m/s
    return ratio, x, float(e_w), (sqrt_tt / p.U) ** 2


EXACT_OPTS = TheoryOptions(bump_friction="frictionless", side_walls="none", grain_friction="none")


@pytest.mark.parametrize("start", ["continuation", "far guess"])
def test_exact_homogeneous_shear(start):
    e = 0.95
    p0 = _mono_params(e=e)
    ratio, x, e_w, T_dag = _exact_homogeneous(p0, e)
    p = p0.with_(bump_0=WallImpacts.uniform(e_w), bump_Y=WallImpacts.uniform(e_w))
    initial = None
    if start == "far guess":      # 1.5 times the temperature, a bent T profile, the wrong slips
        initial = lambda s: (0.1 + 0.6 * s, 1.5 * T_dag * (1 + 0.2 * s * (1 - s)), 0.3 + 0 * s, 0.5 + 0 * s)
    res = solve_params(p, EXACT_OPTS, initial=initial)
    pr, sm = res.profiles, res.summary
    tol = 1e-5
    assert np.allclose(pr.T_dagger, T_dag, rtol=tol)
    assert np.allclose(pr.nu, p.nu_bar, rtol=tol)
    slip = x * math.sqrt(T_dag)                                         # v / U at both walls
    assert sm["slip_0_over_U"] == pytest.approx(slip, rel=tol)
    assert sm["slip_Y_over_U"] == pytest.approx(slip, rel=tol)
    assert np.allclose(pr.u_over_U, slip + (1 - 2 * slip) * pr.y / p.Y_prime, atol=tol * slip)
    assert sm["stress_ratio_0"] == pytest.approx(ratio, rel=tol)
    assert sm["stress_ratio_Y"] == pytest.approx(ratio, rel=tol)
    assert abs(sm["b_0"]) < 1e-6 and abs(sm["b_Y"]) < 1e-6


def test_exact_homogeneous_shear_unequal_walls():
    # the homogeneous solution also holds with different bumpiness at the two walls: each wall has its own slip
    # ratio for the common S/P and its own zero-flux restitution
    e = 0.95
    p0 = _mono_params(e=e, theta=math.radians(35.0)).with_(theta_Y=math.radians(60.0))
    g, j = C.G(p0.nu_bar), C.J(p0.nu_bar)
    ratio = math.sqrt(192 / (5 * math.pi) * g ** 2 * j * (1 - e) / (1 + 4 * g) ** 2)
    xs, ews = [], []
    for th in (p0.theta_0, p0.theta_Y):
        x = brentq(lambda s: W.rod_nonlinear(s, th, 1.0)[0] - ratio, 1e-9, 40)
        Nh, Sh, Dh = W.rod_integrals(x, th)
        xs.append(x)
        ews.append(float(1 - 2 * Sh * x / Dh))
    K = ratio * (1 + 4 * g) / (0.8 * 2 / math.sqrt(math.pi) * g * j)
    sqrt_tt = 1.0 / (K * p0.Y_prime / p0.r_AB + xs[0] + xs[1])
    p = p0.with_(bump_0=WallImpacts.uniform(ews[0]), bump_Y=WallImpacts.uniform(ews[1]))
    res = solve_params(p, EXACT_OPTS, initial=lambda s: (0.05 + 0.8 * s, 1.3 * sqrt_tt ** 2 + 0 * s,
                                                         0.3 + 0 * s, 0.5 + 0 * s))
    assert np.allclose(res.profiles.sqrtT_over_U, sqrt_tt, rtol=1e-5)
    assert res.summary["slip_0_over_U"] == pytest.approx(xs[0] * sqrt_tt, rel=1e-5)
    assert res.summary["slip_Y_over_U"] == pytest.approx(xs[1] * sqrt_tt, rel=1e-5)


def test_homogeneous_broken_by_wall_restitution():
    # same problem with more dissipative walls: T must fall toward both walls, symmetric about the centre
    e = 0.95
    p0 = _mono_params(e=e)
    _, _, e_w, T_dag = _exact_homogeneous(p0, e)
    p = p0.with_(bump_0=WallImpacts.uniform(e_w - 0.1), bump_Y=WallImpacts.uniform(e_w - 0.1))
    pr = solve_params(p, EXACT_OPTS).profiles
    T = pr.T_dagger.to_numpy()
    assert T[len(T) // 2] > T[0] and T[len(T) // 2] > T[-1]
    assert np.allclose(T, T[::-1], rtol=1e-4)
    assert T.max() < T_dag


def test_monodisperse_gives_uniform_number_fraction():
    case = load_case("test-II")
    p = TheoryParams.from_case(case)
    p = p.with_(r=(p.r[1], p.r[1]), m=(p.m[1], p.m[1]), fbar_A=0.4)
    res = solve_params(p)
    assert np.allclose(res.profiles.f_A, 0.4, atol=1e-9)
    assert np.allclose(res.profiles.phi_A, 1.0, atol=1e-8)
    assert res.profiles.T_dagger.iloc[-1] > 5 * res.profiles.T_dagger.iloc[0]   # the moving wall still drives


@pytest.mark.parametrize("friction", ["effective_restitution", "sliding_moving"])
def test_test_I_and_II_qualitative(friction):
    opts = TheoryOptions(bump_friction=friction)
    # Test I: ceramic A (heavier, smaller) gathers at the cold stationary wall
    r1 = solve_window(load_case("test-I"), options=opts)
    # Test II: large acrylic B (larger and heavier) gathers at the cold stationary wall
    r2 = solve_window(load_case("test-II"), options=opts)
    for res, heavy in ((r1, "phi_A"), (r2, "phi_B")):
        pr = res.profiles
        assert list(pr.columns[:8]) == COLUMNS
        assert np.all(np.diff(pr.sqrtT_over_U) > 0), "T rises toward the moving wall"
        assert pr[heavy].iloc[0] > 1.0 > pr[heavy].iloc[-1]
        s = res.summary
        assert s["slip_Y_over_U"] > 5 * s["slip_0_over_U"]               # large slip at the moving wall
        assert s["b_Y"] > 0                                             # the chain feeds the flow
        assert np.all(np.diff(pr.u_over_U) > 0)
        assert pr.y_over_Y.iloc[0] == pytest.approx((3.2e-3 + res.params.r_AB) / 2 / 29e-3)
    assert r1.summary["nu_bar"] == pytest.approx(0.395)
    assert r2.summary["fbar_A"] == pytest.approx((0.25 / 1.6 ** 3) / (0.25 / 1.6 ** 3 + 0.043 / 1.98 ** 3))


def test_linear_walls_and_side_wall_options_converge_and_differ():
    case = load_case("test-II")
    base = solve_window(case).summary
    for opt in (dict(wall_form="linear", bump_friction="effective_restitution"), dict(side_walls="rolling"), dict(side_walls="auto"),
                dict(side_walls="none")):
        s = solve_window(case, options=TheoryOptions(**opt)).summary
        assert s["converged"] and abs(s["slip_Y_over_U"] - base["slip_Y_over_U"]) > 1e-3, opt


def test_measured_fractions_and_errors(tmp_path):
    case = load_case("test-II")
    res = solve_window(case, nu=(0.2, 0.05))
    assert res.summary["nu_bar"] == pytest.approx(0.25)
    assert np.trapezoid(res.profiles.nu, res.profiles.y) / res.params.Y_prime == pytest.approx(0.25, rel=1e-3)
    with pytest.raises(TheoryError, match="percent"):
        solve_window(case, nu=(25.0, 4.3))
    with pytest.raises(TheoryError, match="nu_bar"):
        solve_window(case, nu=(0.5, 0.3))
    with pytest.raises(TheoryError, match="bump_friction"):
        TheoryOptions.from_strings(["bump_friction=glue"])
    with pytest.raises(TheoryError, match="continuation in 'grain dissipation'.*random close packing"):
        solve_window(load_case("test-I"), options=TheoryOptions(nu_domain="rescale"))
    csv, js = res.to_csv(tmp_path / "t.csv")
    back = pd.read_csv(csv)
    assert list(back.columns[:8]) == COLUMNS and len(back) == 101
    assert js.exists()


def test_cli_theory(tmp_path, capsys):
    out = tmp_path / "theory.csv"
    assert main(["theory", "test-II", "--option", "side_walls=sliding", "--nu", "0.25", "0.043",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "slip at the moving wall" in text and "pressure P" in text
    df = pd.read_csv(out)
    assert {"y_over_Y", "u_over_U", "sqrtT_over_U", "phi_A", "phi_B"} <= set(df.columns)
    assert main(["theory", "test-II", "--option", "nonsense", "--out", str(out)]) == 2


def test_hemispherical_bumps_option():
    case = load_case("test-II")
    rods = solve_window(case, options=TheoryOptions(bump_friction="effective_restitution")).summary
    hemi = solve_window(case, options=TheoryOptions(bump_friction="effective_restitution",
                                                    bump_shape="hemispheres")).summary
    assert hemi["converged"] and hemi["options"]["bump_shape"] == "hemispheres"
    assert abs(hemi["slip_Y_over_U"] - rods["slip_Y_over_U"]) > 1e-3
    with pytest.raises(TheoryError, match="hemispheres"):
        solve_window(case, options=TheoryOptions(bump_friction="sliding", bump_shape="hemispheres"))


def test_cli_nu_from_run(tmp_path, capsys):
    # a real (short) reference-DEM window run provides the measured volume fractions
    from granseg.runner import run as run_engine
    rd = tmp_path / "run"
    run_engine(load_case("test-II"), "reference", "window", t_dagger=1.0, out=str(rd), seed=1, progress=False)
    out = tmp_path / "t.csv"
    assert main(["theory", "test-II", "--nu-from", str(rd), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "volume fractions measured in" in text
    assert pd.read_csv(out).nu.gt(0).all()
    assert main(["theory", "test-II", "--nu-from", str(rd), "--nu", "0.2", "0.05", "--out", str(out)]) == 2
