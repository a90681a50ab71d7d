"""granseg.walton (Walton's model, the target) and granseg.engines.hooke (the hooke/stiffness parameters derived
from it)."""
import math

import numpy as np
import pytest

from granseg.cases import load_case
from granseg.engines.hooke import (N_TYPES, TYPE_KEYS, calibrate_pair, contact_time, damping_ratio, gamman_from_e,
                                   hooke_parameters, kn_for_contact_time, kn_for_overlap, max_overlap_factor,
                                   simulate_hooke_impact, sticking_beta, zeta_t_for_beta)
from granseg.walton import pair_table, psi1_crossover, walton_beta, walton_psi2
from granseg.errors import GransegError


@pytest.fixture(scope="module", params=["test-I", "test-II"])
def case(request):
    return load_case(request.param)


@pytest.fixture(scope="module")
def params(case):
    return hooke_parameters(case)


def test_walton_branches_meet_at_crossover():
    e, mu, b0 = 0.93, 0.12, 0.35
    pc = psi1_crossover(e, mu, b0)
    assert walton_psi2(0.5 * pc, e, mu, b0) == pytest.approx(-b0 * 0.5 * pc)
    assert walton_psi2(2 * pc, e, mu, b0) == pytest.approx(2 * pc - 3.5 * mu * (1 + e))
    # continuous at the kink, and beta falls below beta0 only beyond it
    assert walton_psi2(pc, e, mu, b0) == pytest.approx(-b0 * pc)
    assert walton_beta(0.99 * pc, e, mu, b0) == pytest.approx(b0)
    assert walton_beta(1.5 * pc, e, mu, b0) < b0


def test_damped_oscillator_restitution_and_overlap():
    for e in (0.61, 0.83, 0.97):
        z = damping_ratio(e)
        assert math.exp(-z * math.pi / math.sqrt(1 - z * z)) == pytest.approx(e, rel=1e-12)
        # largest overlap of the exact solution delta = v/wd exp(-z w0 t) sin(wd t), sampled finely
        w0 = 1.0
        wd = math.sqrt(1 - z * z)
        t = np.linspace(0, math.pi / wd, 200001)
        peak = (np.exp(-z * w0 * t) * np.sin(wd * t) / wd).max()
        assert max_overlap_factor(e) == pytest.approx(peak, rel=1e-6)
        # equal damping ratios: tangential and normal half periods coincide, so beta = e
        assert sticking_beta(z, z) == pytest.approx(e, rel=1e-12)


def test_stiffness_criteria_invert():
    meff, e = 2e-5, 0.9
    kn = kn_for_overlap(meff, e, 2.0, 1e-5)
    assert 2.0 * max_overlap_factor(e) / math.sqrt(kn / meff) == pytest.approx(1e-5)
    kn = kn_for_contact_time(meff, e, 1e-5)
    assert contact_time(kn, meff, gamman_from_e(e, kn, meff)) == pytest.approx(1e-5)


def test_zeta_t_root_and_cap():
    zn = damping_ratio(0.93)
    zt, capped = zeta_t_for_beta(0.35, zn)
    assert not capped and sticking_beta(zt, zn) == pytest.approx(0.35, abs=1e-9)
    zt, capped = zeta_t_for_beta(0.0, zn, zeta_t_max=3.0)
    assert capped and zt == 3.0


def test_pair_table_masses(case):
    pairs = pair_table(case)
    assert len(pairs) == 11            # AA, AB, A x 4 walls, BB, B x 4 walls
    a, b = case.species
    ab = next(p for p in pairs if (p.a, p.b) == ("A", "B"))
    assert ab.meff == pytest.approx(a.mass * b.mass / (a.mass + b.mass))
    wall = next(p for p in pairs if (p.a, p.b) == ("B", "far_side"))
    assert wall.meff == pytest.approx(b.mass) and wall.wall and not wall.rod
    assert ab.impact == case.impact("A", "B")


def test_matrices_shape_symmetry_and_rules(case, params):
    n = N_TYPES
    assert TYPE_KEYS == ("A", "B", "bumps", "chain", "camera_side", "far_side")
    for name in ("kn", "kt", "gamman", "gammat", "mu", "tc"):
        m = getattr(params, name)
        assert m.shape == (n, n)
        assert np.array_equal(m, m.T), name
        assert np.all(m[2:, 2:] == 0), f"{name}: wall-wall entries must be 0"
        assert np.all(m[:2, :] > 0) or name in ("gammat",), name
    assert np.allclose(params.kt, 2.0 / 7.0 * params.kn)
    assert params.dt == pytest.approx(params.tc[params.tc > 0].min() / 50, rel=2e-3)
    # default stiffness: overlap at 2U below 0.5 % of the pair's smaller sphere radius
    for p in params.pairs:
        assert params.max_overlap[p.i, p.j] <= 0.005 * p.r_min * (1 + 1e-9)
        assert params.mu_f[p.i, p.j] == p.impact.mu_f
        assert 0.75 * p.impact.mu_f < params.mu[p.i, p.j] <= p.impact.mu_f * 1.001
    assert params.v_ref == pytest.approx(2 * case.U)


def test_replay_reproduces_targets(case, params):
    """The calibrated damping reproduces e exactly and beta0 on average over the sticking regime."""
    for p in params.pairs:
        i, j, ip = p.i, p.j, p.impact
        args = (params.kn[i, j], params.kt[i, j], params.gamman[i, j], params.gammat[i, j], params.mu[i, j],
                params.meff[i, j], params.v_ref)
        e, _, _ = simulate_hooke_impact(*args, 0.0, params.dt)
        assert e == pytest.approx(ip.e, rel=1e-6)
        pc = psi1_crossover(ip.e, ip.mu_f, ip.beta0)
        betas = [simulate_hooke_impact(*args, f * pc * params.v_ref, params.dt, ph)[1]
                 for f in (0.1, 0.25, 0.4) for ph in (0.0, 0.25, 0.5, 0.75)]
        target = max(ip.beta0, 0.0)
        if params.zeta_t[i, j] < params.knobs["zeta_t_max"]:
            assert np.mean(betas) == pytest.approx(target, abs=1e-6)
        else:   # beta0 = 0 (ceramic on glass): capped, as close as bounded damping allows
            assert 0 <= np.mean(betas) < 0.03
        # sliding regime: on Walton's branch at the fitted 3 psi_c, near it elsewhere (strongly damped pairs
        # slide with a slope a little above 1: within 0.12 up to 4 psi_c)
        for f, tol in ((3.0, 0.01), (2.0, 0.12), (4.0, 0.12)):
            psi = f * pc
            b = np.mean([simulate_hooke_impact(*args, psi * params.v_ref, params.dt, ph)[1] for ph in (0.0, 0.5)])
            assert -b * psi == pytest.approx(float(walton_psi2(psi, ip.e, ip.mu_f, ip.beta0)), abs=tol), (p.a, p.b, f)


def test_contact_time_knob(case):
    p = hooke_parameters(case, {"contact_time": 2e-5, "steps_per_contact": 40})
    assert p.tc[p.tc > 0] == pytest.approx(2e-5, rel=0.02)
    assert p.dt == pytest.approx(2e-5 / 40, rel=0.02)


def test_bad_knobs_are_clear():
    case = load_case("test-II")
    with pytest.raises(GransegError, match="overlap_fraction"):
        hooke_parameters(case, {"overlap_fraction": -1})
    with pytest.raises(GransegError, match="contact_time"):
        hooke_parameters(case, {"contact_time": "soon"})


def test_unreachable_beta0_is_an_error():
    with pytest.raises(GransegError, match="beta0"):
        calibrate_pair(0.9, 0.1, 0.999, 1e6, 2e-5, 1e-7, 2.0)
    with pytest.raises(GransegError, match="beta0 = -0.5"):
        calibrate_pair(0.9, 0.1, -0.5, 1e6, 2e-5, 1e-7, 2.0)
    # smooth spheres (mu_f = 0) are fine whatever beta0: no tangential force acts
    gn, gt, zt, capped, mu = calibrate_pair(0.9, 0.0, -1.0, 1e6, 2e-5, 1e-7, 2.0)
    assert mu == 0.0 and gn > 0
