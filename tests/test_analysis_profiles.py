"""Center-averaged profiles on synthetic frames with known answers (uniform gas, shear, lattice, eq 3/4/28)."""

import numpy as np
import pytest

from granseg.analysis.geometry import disk_strip_areas, sphere_slab_volumes
from granseg.analysis.profiles import AnalysisError, TransverseProfiles, relative_number_fraction, slice_edges
from granseg.analysis.stats import jackknife

LX, Y, Z = 0.04, 0.029, 0.04
U = 1.0
RA, RB = 1.6e-3, 1.98e-3
RHO = 1220.0
MA, MB = RHO * 4 / 3 * np.pi * RA ** 3, RHO * 4 / 3 * np.pi * RB ** 3


class Frame:
    def __init__(self, x, v, species, radius, t=0.0):
        self.x, self.v, self.species, self.radius, self.t = x, v, species, radius, t


def make_prof(n_slices=10, **kw):
    return TransverseProfiles(slice_edges(0.0, Y, n_slices), LX * Z, U, (MA, MB), (RA, RB), Y, **kw)


def gas_frames(rng, n_frames, nA, nB, sigma, ylo=0.0, yhi=Y):
    sp = np.r_[np.zeros(nA, np.int8), np.ones(nB, np.int8)]
    rad = np.where(sp == 0, RA, RB)
    for k in range(n_frames):
        x = np.c_[rng.uniform(0, LX, sp.size), rng.uniform(ylo, yhi, sp.size), rng.uniform(-Z / 2, Z / 2, sp.size)]
        v = rng.normal(0.0, sigma, (sp.size, 3))
        yield Frame(x, v, sp, rad, t=1e-3 * k)


def test_sphere_slab_volume_sums_to_sphere_and_matches_quadrature():
    r = np.array([1.0, 0.5])
    y = np.array([0.3, -0.2])
    edges = np.linspace(-3, 3, 61)
    vols = sphere_slab_volumes(y, r, edges)
    assert np.allclose(vols.sum(1), 4 / 3 * np.pi * r ** 3, rtol=1e-12)
    # slab [0.1, 0.4] of the first sphere by midpoint quadrature of pi (r^2 - s^2)
    s = np.linspace(0.1, 0.4, 20001)[:-1] + 0.3 / 40000 - 0.3
    ref = np.sum(np.pi * (1.0 - s ** 2)) * 0.3 / 20000
    assert sphere_slab_volumes(y[:1], r[:1], [0.1, 0.4])[0, 0] == pytest.approx(ref, rel=1e-6)
    areas = disk_strip_areas(y, r, edges)
    assert np.allclose(areas.sum(1), np.pi * r ** 2, rtol=1e-12)


def test_uniform_gas_density_volume_fraction_and_maxwellian_temperature():
    rng = np.random.default_rng(1)
    nA, nB, sigma = 300, 100, 0.2
    prof = make_prof(n_slices=8)
    # centres spread beyond [0, Y] by a radius so that interior and edge slices see the same overlap volume
    prof.compute(gas_frames(rng, 60, nA, nB, sigma, ylo=-RB, yhi=Y + RB))
    df = prof.profiles
    H = Y + 2 * RB
    V = LX * Z * H
    for label, N, m, r in (("A", nA, MA, RA), ("B", nB, MB, RB)):
        d = df[df.species == label]
        n_true = N / V
        assert np.all(np.abs(d.n - n_true) < 4 * d.n_se + 1e-9)
        assert np.allclose(d.n, n_true, rtol=0.15)
        # the errors are honest: their size matches Poisson counting of independent frames
        assert np.median(d.n_se) == pytest.approx(np.sqrt(n_true / (LX * Z * Y / 8) / 60), rel=0.4)
        nu_true = N * 4 / 3 * np.pi * r ** 3 / V
        assert np.all(np.abs(d.nu - nu_true) < 4 * d.nu_se)
        for c in ("u_over_U", "uy_over_U", "uz_over_U"):
            assert np.all(np.abs(d[c]) < 4 * d[c + "_se"])
        for c in ("ux", "uy", "uz"):
            assert np.allclose(d[f"{c}_rms_over_U"], sigma / U, rtol=0.06)
        # T_alpha = m sigma^2 for a Maxwellian; T_dagger = T / (m_AB U^2 / 2)
        T_true = m * sigma ** 2 / (0.5 * (MA + MB) * U ** 2)
        assert np.all(np.abs(d.T_dagger - T_true) < 4 * d.T_dagger_se)
        assert np.allclose(d.sqrtT_over_U, np.sqrt(d.T_dagger))
        assert np.allclose(d.phi, 1.0, atol=0.15)
        assert np.allclose(d.f, N / (nA + nB), atol=0.06)
    mix = df[df.species == "mixture"]
    T_mix = (nA * MA + nB * MB) * sigma ** 2 / (nA + nB) / (0.5 * (MA + MB) * U ** 2)   # eq 4
    assert np.allclose(mix.T_dagger, T_mix, rtol=0.08)
    assert np.all(np.isnan(mix.phi))
    st = prof.steadiness
    assert st.steady.all()


def test_linear_shear_mean_and_in_slice_spread():
    rng = np.random.default_rng(2)
    M = 10
    prof = make_prof(n_slices=M)
    frames = []
    for k in range(20):
        f = next(gas_frames(rng, 1, 200, 200, 0.0))
        f.v = np.zeros_like(f.x)
        f.v[:, 0] = U * f.x[:, 1] / Y
        frames.append(f)
    df = prof.compute(frames).profiles
    for label in ("A", "B", "mixture"):
        d = df[df.species == label]
        assert np.allclose(d.u_over_U, d.y_over_Y, atol=0.01)
        # a uniform spread of width dy in a slice gives sqrt<u'^2> = U dy / (Y sqrt 12)
        assert np.allclose(d.ux_rms_over_U, 1.0 / (M * np.sqrt(12)), rtol=0.1)
        assert np.allclose(d.uy_rms_over_U, 0.0)


def test_lattice_crossing_slices_resolves_layers():
    # simple cubic lattice, spacing a, planes at y = (k + 1/2) a; slices of width a centred on the planes hold one
    # whole layer each; slices of width a/2 split every sphere into two equal halves
    a, r = 4e-3, 1.6e-3
    nx, ny, nz = 10, 7, 10
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    x = (g + 0.5) * a
    x[:, 2] -= nz * a / 2
    sp = np.zeros(len(x), np.int8)
    v = np.zeros_like(x)
    H = ny * a
    prof = TransverseProfiles(slice_edges(0, H, ny), nx * a * nz * a, U, (MA, MB), (RA, RB), H)
    df = prof.compute([Frame(x, v, sp, np.full(len(x), r))]).profiles
    dA = df[df.species == "A"]
    assert np.allclose(dA.nu, 4 / 3 * np.pi * r ** 3 / a ** 3, rtol=1e-12)
    prof2 = TransverseProfiles(slice_edges(0, H, 4 * ny), nx * a * nz * a, U, (MA, MB), (RA, RB), H)
    d2 = prof2.compute([Frame(x, v, sp, np.full(len(x), r))]).profiles
    d2 = d2[d2.species == "A"]
    # quarter slices: the outer quarter [0, a/4) of a cell holds a cap of height h = r - a/4 = 0.15 a of the sphere
    # centred at a/2, volume pi h^2 (r - h/3); the two inner quarters hold the rest of each half sphere
    h = r - a / 4
    cap = np.pi * h ** 2 * (r - h / 3)
    inner = 2 / 3 * np.pi * r ** 3 - cap
    expect = np.tile([cap, inner, inner, cap], ny) / (a ** 2 * a / 4)
    assert np.allclose(d2.nu, expect, rtol=1e-10)
    # centre counting would put everything in two of the four slices; the layering is visible in n, not in nu
    assert np.all(d2.n.values[0::4] == 0) and np.all(d2.nu.values[0::4] > 0)


def test_eq28_is_number_fraction_ratio_and_segregated_profile():
    rng = np.random.default_rng(3)
    nuA = rng.uniform(0.05, 0.3, 50)
    nuB = rng.uniform(0.05, 0.3, 50)
    nbA, nbB = nuA.mean(), nuB.mean()
    phiA, phiB = relative_number_fraction(nuA, nuB, nbA, nbB, RA, RB)
    nA, nB = nuA / RA ** 3, nuB / RB ** 3
    fbarA = (nbA / RA ** 3) / (nbA / RA ** 3 + nbB / RB ** 3)
    assert np.allclose(phiA, nA / (nA + nB) / fbarA, rtol=1e-12)
    assert np.allclose(phiB, nB / (nA + nB) / (1 - fbarA), rtol=1e-12)
    # fully segregated gas: A only in the lower half, B only in the upper half, equal counts
    prof = make_prof(n_slices=4)
    frames = []
    for k in range(30):
        fa = next(gas_frames(rng, 1, 200, 0, 0.1, 0, Y / 2))
        fb = next(gas_frames(rng, 1, 0, 200, 0.1, Y / 2, Y))
        frames.append(Frame(np.r_[fa.x, fb.x], np.r_[fa.v, fb.v], np.r_[fa.species, fb.species],
                            np.r_[fa.radius, fb.radius]))
    df = prof.compute(frames).profiles
    dA = df[df.species == "A"]
    # f_A = 1 in the lower slices and fbar_A = 1/2 (by number): phi_A = 2 there; overlap at the mid-plane is tiny
    assert np.allclose(dA.phi.values[:1], 2.0, rtol=0.02)
    assert np.allclose(dA.phi.values[-1:], 0.0, atol=1e-12)


def test_mixture_velocity_eq3_and_temperature_eq4():
    rng = np.random.default_rng(4)
    frames = []
    nA, nB = 300, 150
    for k in range(20):
        f = next(gas_frames(rng, 1, nA, nB, 0.0))
        f.v = np.zeros_like(f.x)
        a = f.species == 0
        f.v[a] = rng.normal(0, 0.1, (a.sum(), 3)) + [0.2, 0, 0]
        f.v[~a] = rng.normal(0, 0.3, ((~a).sum(), 3)) + [0.6, 0, 0]
        frames.append(f)
    df = make_prof(n_slices=2).compute(frames).profiles
    u_mix = (nA * MA * 0.2 + nB * MB * 0.6) / (nA * MA + nB * MB)
    T_mix = (nA * MA * 0.01 + nB * MB * 0.09) / (nA + nB) / (0.5 * (MA + MB))
    mix = df[df.species == "mixture"]
    assert np.allclose(mix.u_over_U, u_mix, atol=0.03)
    assert np.allclose(mix.T_dagger, T_mix, rtol=0.1)


def test_undersampled_slices_give_nan_not_zero_spread():
    # one sphere in the top slice: density is defined, the velocity spread is not
    x = np.array([[0.01, 0.3 * Y, 0.0], [0.01, 0.3 * Y + 1e-4, 0.0], [0.02, 0.99 * Y, 0.0]])
    v = np.array([[0.1, 0, 0], [0.3, 0, 0], [0.5, 0, 0]])
    frames = [Frame(x, v, np.zeros(3, np.int8), np.full(3, RA))] * 6
    d = make_prof(n_slices=2, min_count=10).compute(frames).profiles
    top = d[(d.species == "A") & (d.slice == 1)].iloc[0]
    low = d[(d.species == "A") & (d.slice == 0)].iloc[0]
    assert top["count"] == 6 and np.isnan(top.ux_rms_over_U) and np.isnan(top.T_dagger) and top.n > 0
    assert low.ux_rms_over_U == pytest.approx(0.1 / U)
    mix = d[(d.species == "mixture") & (d.slice == 1)].iloc[0]
    assert np.isnan(mix.u_over_U)


def test_jackknife_matches_standard_error_for_independent_frames():
    rng = np.random.default_rng(5)
    vals = rng.normal(3.0, 2.0, (400, 1))
    est, se = jackknife({"s": vals, "c": np.ones((400, 1))}, lambda d: {"m": d["s"] / d["c"]}, 20)
    assert est["m"][0] == pytest.approx(vals.mean())
    assert se["m"][0] == pytest.approx(2.0 / np.sqrt(400), rel=0.4)


def test_steadiness_flags_a_drift():
    rng = np.random.default_rng(6)
    prof = make_prof(n_slices=4)
    frames = list(gas_frames(rng, 40, 300, 0, 0.1))
    for k, f in enumerate(frames):          # density grows with time: drop a growing share of the spheres
        keep = rng.uniform(size=len(f.x)) < 0.5 + 0.5 * k / 40
        frames[k] = Frame(f.x[keep], f.v[keep], f.species[keep], f.radius[keep])
    st = prof.compute(frames).steadiness
    assert not st[(st.quantity == "nu") & (st.species == "A")].steady.iloc[0]


def test_bad_settings_raise_clear_errors():
    with pytest.raises(AnalysisError, match="n_slices"):
        slice_edges(0, Y, 0)
    with pytest.raises(AnalysisError, match="U"):
        TransverseProfiles(slice_edges(0, Y, 4), LX * Z, 0.0, (MA, MB), (RA, RB), Y)
    with pytest.raises(AnalysisError, match="no frames"):
        make_prof().profiles
    with pytest.raises(AnalysisError, match="shapes"):
        make_prof().accumulate(np.zeros((3, 3)), np.zeros((2, 3)), np.zeros(3), np.ones(3))
