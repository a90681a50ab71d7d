"""Initial states: non-overlapping binary mixtures at the target volume fractions, seeded, sheared."""
import numpy as np
import pytest

from granseg.cases import load_case
from granseg.errors import CaseError, GransegError
from granseg.geometry import spine_distance, track_scene, window_scene
from granseg.initial import State, clearances, make_initial_state, target_counts


@pytest.fixture(scope="module")
def case():
    return load_case("test-I")


@pytest.fixture(scope="module")
def window(case):
    return window_scene(case)


@pytest.fixture(scope="module")
def state(case, window):
    return make_initial_state(case, window, seed=7)


def test_window_state_fractions_and_counts(case, window, state):
    s = state
    assert s.x.shape == (s.n, 3) and s.v.shape == (s.n, 3) and s.omega.shape == (s.n, 3)
    assert s.species.dtype == np.int8 and s.id.dtype == np.int64
    assert np.array_equal(s.id, np.arange(1, s.n + 1))
    for k, sp in enumerate(case.species):
        sel = s.species == k
        assert np.all(s.radius[sel] == sp.radius)
        nu = sel.sum() * sp.volume / window.volume
        assert nu == pytest.approx(sp.nu_window, rel=0.01)       # Fig 6: 12.0 % ceramic, 27.5 % acrylic
        assert s.meta["nu_achieved"][k] == pytest.approx(nu)
    assert s.meta["nu_total"] == pytest.approx(0.395, rel=0.01)


def test_window_state_has_no_overlaps(window, state):
    c = clearances(state, window)
    assert c["pairs"] > 0 and c["walls"] > 0 and c["rods"] > 0
    # the clearance margin is honoured (gap 1 % of the smaller radius, 10 % residual tolerance)
    g = state.meta["gap_m"]
    assert min(c.values()) > 0.8 * g
    x = state.x
    assert np.all((x[:, 0] >= 0) & (x[:, 0] < window.Lx))


def test_window_velocity_field(case, window, state):
    s, U = state, case.U
    assert np.all(s.omega == 0)
    # linear shear u_x = U y / Y plus fluctuations of std 0.1 U
    fluct = s.v - np.column_stack([U * s.x[:, 1] / window.Y, np.zeros(s.n), np.zeros(s.n)])
    assert np.std(fluct, axis=0) == pytest.approx([0.1 * U] * 3, rel=0.1)
    assert np.abs(fluct.mean(axis=0)).max() < 4 * 0.1 * U / np.sqrt(s.n)
    slope = np.polyfit(s.x[:, 1], s.v[:, 0], 1)[0]
    assert slope == pytest.approx(U / window.Y, rel=0.15)


def test_determinism_by_seed(case, window, state):
    again = make_initial_state(case, window, seed=7)
    for k in ("x", "v", "omega", "species", "radius", "id"):
        assert np.array_equal(getattr(again, k), getattr(state, k))
    other = make_initial_state(case, window, seed=8)
    assert not np.allclose(other.x, state.x)


def test_save_load_round_trip(tmp_path, state):
    p = state.save(tmp_path / "input" / "initial.npz")
    back = State.load(p)
    for k in ("x", "v", "omega", "species", "radius", "id"):
        assert np.array_equal(getattr(back, k), getattr(state, k))
    assert back.meta == state.meta
    with pytest.raises(GransegError, match="does not exist"):
        State.load(tmp_path / "missing.npz")


def test_track_state(case):
    c2 = load_case("test-II")
    t = track_scene(c2)
    s = make_initial_state(c2, t, seed=3)
    for k, sp in enumerate(c2.species):
        assert np.sum(s.species == k) * sp.volume / t.volume == pytest.approx(sp.nu, rel=0.01)   # Table 2 means
    c = clearances(s, t)
    assert min(c.values()) > 0
    rho, e = spine_distance(s.x[:, :2], t.L)
    assert np.all((rho > t.Rc) & (rho < t.R_outer))
    # mean flow along the chain: +x in the lower straight, -x in the upper one, faster near the chain
    lower = (s.x[:, 1] < 0) & (s.x[:, 0] > 0) & (s.x[:, 0] < t.L)
    upper = (s.x[:, 1] > 0) & (s.x[:, 0] > 0) & (s.x[:, 0] < t.L)
    assert s.v[lower, 0].mean() > 0.3 * c2.U and s.v[upper, 0].mean() < -0.3 * c2.U
    near_chain = lower & (rho < t.Rc + 0.3 * t.Y)
    near_wall = lower & (rho > t.R_outer - 0.3 * t.Y)
    assert s.v[near_chain, 0].mean() > s.v[near_wall, 0].mean() + 0.3 * c2.U


def test_custom_fractions_and_errors(case, window):
    (nA, nB), nu = target_counts(case, window, nu=(0.05, 0.10))
    s = make_initial_state(case, window, seed=1, nu=(0.05, 0.10))
    assert (np.sum(s.species == 0), np.sum(s.species == 1)) == (nA, nB)
    with pytest.raises(CaseError, match="nu"):
        make_initial_state(case, window, nu=(-0.1, 0.2))
    with pytest.raises(CaseError, match="nu"):
        make_initial_state(case, window, nu=(0.0, 0.0))
    with pytest.raises(CaseError, match="nu"):
        make_initial_state(case, window, nu=0.3)
    # 63 % of the nominal volume is far above random close packing of the space the rods leave: rejected clearly
    with pytest.raises(CaseError, match="could not place"):
        make_initial_state(case, window, nu=(0.30, 0.33), max_sweeps=200)


@pytest.mark.parametrize("n_periods", [1, 2])
def test_short_periodic_windows(case, n_periods):
    """One or two common periods (9.6 / 19.2 mm): the periodic cell list has only 2-4 columns."""
    w = window_scene(case, n_periods=n_periods)
    s = make_initial_state(case, w, seed=5, fluct=0.0)
    assert min(clearances(s, w).values()) > 0
    assert np.allclose(s.v[:, 0], case.U * s.x[:, 1] / w.Y) and np.all(s.v[:, 1:] == 0)   # exact shear
    for k, sp in enumerate(case.species):
        assert np.sum(s.species == k) == round(sp.nu_window * w.volume / sp.volume)
