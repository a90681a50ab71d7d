"""Real LIGGGHTS single impacts with the generated hooke/stiffness parameters reproduce Table 1 (Walton's e, beta0)
for every sphere-sphere and sphere-wall/bump pair of both tests."""
import numpy as np
import pytest

from granseg.cases import load_case
from granseg.engines.hooke import TYPE_KEYS
from granseg.engines.liggghts import run_impacts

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
    from granseg.engines.hooke import simulate_hooke_impact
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


def _first_touch(snaps, imp, r_rod):
    """Contact normal and incidence psi1 at first touch, from the dump of an impact deck written every step.

    The last snapshot before any velocity changes is ballistic up to the touch, so the relative position is
    advanced exactly to |d| = contact distance. Returns (n (3,), psi1 = |g_t| / |g_n|, step of the first change)."""
    def body(cols, i):
        k = int(np.nonzero(cols["id"] == i)[0][0])
        return (np.array([cols[c][k] for c in ("x", "y", "z")]), np.array([cols[c][k] for c in ("vx", "vy", "vz")]),
                cols["radius"][k])

    def rel(cols):
        p1, v1, r1 = body(cols, imp["id1"])
        if imp["id2"] is not None:
            p2, v2, r2 = body(cols, imp["id2"])
            return p1 - p2, v1 - v2, r1 + r2, None
        if imp["b"] in ("bumps", "chain"):          # zcylinder of radius r_rod about the z axis
            return p1 * np.array([1, 1, 0]), v1, r1 + r_rod, None
        return p1, v1, r1, "plane"                  # plane y = 0

    v_start = rel(snaps[0][1])[1]
    k = next(k for k, (_, c) in enumerate(snaps) if np.abs(rel(c)[1] - v_start).max() > 1e-9 * np.abs(v_start).max())
    d, g, dist, plane = rel(snaps[k - 1][1])
    if plane:
        n = np.array([0.0, 1.0, 0.0])
    else:
        if imp["b"] in ("bumps", "chain"):
            g = g * np.array([1, 1, 0])
        # smallest tau >= 0 with |d + g tau| = dist
        a, b, c = g @ g, 2 * d @ g, d @ d - dist ** 2
        tau = (-b - np.sqrt(b * b - 4 * a * c)) / (2 * a)
        assert tau >= 0
        n = (d + g * tau) / dist
    g = rel(snaps[0][1])[1]
    gn = g @ n
    return n, float(np.linalg.norm(g - gn * n) / abs(gn)), snaps[k][0]


@pytest.mark.parametrize("b", ["A", "bumps", "far_side"])   # A: the sphere-sphere pair A-B
def test_grazing_impact_touches_on_the_line_of_centres(b, tmp_path):
    """Grazing incidence (psi1 = 10, about 20-80 psi_c): the sphere starts behind by its drift psi1 x gap, so it
    first touches with the contact normal along +y and the incidence is the requested one. (Started on the line
    of centres it touched ~0.04 rad off-normal on a sphere or rod, psi1 ~ 6.) Pairs with B alone also exercise the
    resting type-1 filler sphere the deck then needs, which must touch nothing (on the plane LIGGGHTS segfaulted)."""
    from granseg.engines.hooke import hooke_parameters
    from granseg.engines.liggghts import render_impact_deck
    from granseg.engines.liggghts_io import read_dump_series, run_liggghts
    case = load_case("test-II")
    params = hooke_parameters(case)
    psi1 = 10.0
    pairs = [("A", "B")] if b == "A" else [("B", b)]
    wall = None if b == "A" else b
    deck, impacts, dump = render_impact_deck(case, params, pairs, [psi1], params.v_ref, tmp_path, wall_key=wall,
                                             dump_every=1)
    run_liggghts(deck, tmp_path, tmp_path / "screen.txt", tmp_path / "log.lammps", timeout=120)
    snaps = read_dump_series(dump)
    n, psi_meas, step = _first_touch(snaps, impacts[0], 0.5 * case.cell.d)
    assert abs(n[0]) < 2e-4 and n[1] > 0.9999, n
    assert psi_meas == pytest.approx(psi1, rel=3e-3)
    # the touch happens after half a contact time (the start gap), to within a step
    i, j = (TYPE_KEYS.index(k) for k in pairs[0])
    assert abs(step - 0.5 * params.tc[i, j] / params.dt) <= 1.5
    if wall is None:
        return
    # the filler sphere (type 1) never moves: it touches nothing
    first, last = snaps[0][1], snaps[-1][1]
    filler = first["type"] == 1
    assert filler.sum() == 1
    assert np.allclose(first["y"][filler], last["y"][filler]) and np.all(last["vy"][filler] == 0)


def test_engine_impacts_match_run_impacts(tmp_path):
    """`LiggghtsEngine.impacts` (the one impact signature: ImpactSpec in, ImpactOutcome out, absolute psi1) gives
    exactly what run_impacts measures for the same collisions, in the order of the specs, for a sphere pair and a
    wall at once; a spec at another speed goes to its own deck."""
    from granseg.engines import get_engine
    from granseg.engines.base import ImpactSpec
    from granseg.walton import psi1_crossover
    case = load_case("test-II")
    ip = case.impact("A", "camera_side")
    psi = 0.25 * psi1_crossover(ip.e, ip.mu_f, ip.beta0)
    specs = [ImpactSpec("A", "camera_side", psi), ImpactSpec("A", "A", psi), ImpactSpec("A", "A", psi, speed=0.5)]
    out = get_engine("liggghts").impacts(case, specs, tmp_path / "engine")
    assert [o.spec for o in out] == specs
    ref, params = run_impacts(case, psi1_values=(psi,), workdir=tmp_path / "ref", pairs=[("A", "camera_side"),
                                                                                         ("A", "A")], relative=False)
    by_pair = {(r["a"], r["b"]): r for r in ref}
    for o in out[:2]:
        r = by_pair[(o.spec.a, o.spec.b)]
        assert (o.e, o.psi2, o.extra["psi1"]) == (r["e"], r["psi2"], r["psi1"])
    assert params.v_ref != 0.5 and out[2].e == pytest.approx(out[1].e, abs=0.02)   # restitution barely depends on speed
    assert sorted(p.name for p in (tmp_path / "engine").iterdir()) == ["camera_side_speed0", "spheres_speed1",
                                                                       "spheres_speed2"]
