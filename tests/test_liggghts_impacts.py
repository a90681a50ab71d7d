"""Real LIGGGHTS single impacts with the generated hooke/stiffness parameters reproduce Table 1 (Walton's e, beta0)
for every sphere-sphere and sphere-wall/bump pair of both tests."""
import numpy as np
import pytest

from wrapper.cases import load_case
from wrapper.contact import TYPE_KEYS
from wrapper.engines.liggghts import run_impacts

pytestmark = pytest.mark.liggghts

# sticking-regime incidences, as fractions of each pair's Walton crossover psi_c
STICKING = (0.1, 0.25, 0.4)


@pytest.fixture(scope="module", params=["test-I", "test-II"])
def impacts(request, tmp_path_factory):
    case = load_case(request.param)
    res, params = run_impacts(case, psi1_values=(0.02,) + STICKING, workdir=tmp_path_factory.mktemp("impacts"))
    return case, res, params


def test_every_pair_is_tested(impacts):
    case, res, params = impacts
    pairs = {(r["a"], r["b"]) for r in res}
    assert pairs == {(p.a, p.b) for p in params.pairs}
    assert len(pairs) == 11


def test_normal_restitution_within_1_percent(impacts):
    _, res, _ = impacts
    for r in res:
        if r["psi1"] < 0.06:      # nearly head-on impacts (0.02 psi_c): the contact normal barely turns
            assert r["e"] == pytest.approx(r["e_target"], rel=0.01), (r["a"], r["b"], r["e"])


def test_sticking_tangential_restitution_within_003(impacts):
    case, res, params = impacts
    for p in params.pairs:
        sel = [r for r in res if (r["a"], r["b"]) == (p.a, p.b)][1:]   # the STICKING incidences (first is 0.02 psi_c)
        betas = np.array([r["beta"] for r in sel])
        target = p.impact.beta0
        if params.zeta_t[p.i, p.j] >= params.knobs["zeta_t_max"]:
            # beta0 = 0 needs unbounded damping; the capped damping gets within 0.03
            assert np.all(np.abs(betas - target) < 0.03), (p.a, p.b, betas)
        else:
            assert abs(betas.mean() - target) < 0.03, (p.a, p.b, betas)
            assert np.all(np.abs(betas - target) < 0.04), (p.a, p.b, betas)


@pytest.mark.parametrize("name", ["test-I", "test-II"])
def test_stl_rods_as_in_the_window(name, tmp_path):
    """The window's rods are STL hemi-cylinders (8 facets per half circle; a head-on impact hits the edge between
    the two apex facets): e and the sticking beta0 hold there too (no double-counted edge contact)."""
    case = load_case(name)
    pairs = [(a, b) for a in ("A", "B") for b in ("bumps", "chain")]
    res, _ = run_impacts(case, psi1_values=(0.02,) + STICKING, workdir=tmp_path, pairs=pairs, mesh_rods=True)
    for a, b in pairs:
        sel = [r for r in res if (r["a"], r["b"]) == (a, b)]
        assert sel[0]["e"] == pytest.approx(sel[0]["e_target"], rel=0.01)
        betas = np.array([r["beta"] for r in sel[1:]])
        assert abs(betas.mean() - sel[0]["beta0_target"]) < 0.03, (a, b, betas)


def test_replay_matches_liggghts_impact_by_impact(impacts):
    """`contact.simulate_hooke_impact`, the replay the calibration root-finds on, reproduces each real LIGGGHTS
    impact (same step phase) -- the basis of trusting the calibrated numbers. Exact for the flat walls at every
    incidence; for curved contacts (spheres, rods) the contact normal turns by about v_t tc / (r1 + r2), which the
    1-D replay ignores, so those are compared nearly head-on only."""
    import math
    from wrapper.contact import simulate_hooke_impact
    case, res, params = impacts
    for r in res:
        if r["b"] not in ("camera_side", "far_side") and r["psi1"] > 0.05:
            continue
        i, j = TYPE_KEYS.index(r["a"]), TYPE_KEYS.index(r["b"])
        w0 = math.sqrt(params.kn[i, j] / params.meff[i, j])
        # the impact deck starts at a gap of half a contact time at the impact speed
        phase = 0.5 * (params.tc[i, j] - math.pi / w0) / params.dt
        e, beta, _ = simulate_hooke_impact(params.kn[i, j], params.kt[i, j], params.gamman[i, j],
                                           params.gammat[i, j], params.mu[i, j], params.meff[i, j], params.v_ref,
                                           r["psi1"] * params.v_ref, params.dt, phase)
        assert r["e"] == pytest.approx(e, abs=2e-3), (r["a"], r["b"], r["psi1"])
        assert r["beta"] == pytest.approx(beta, abs=0.01), (r["a"], r["b"], r["psi1"])
