"""The whole race track in the reference DEM (reference_dem/track.py, the adapter's prepare_track).

Real runs on a reduced track (L = 0.1 m, Z = 12 mm, a sparse bed): single impacts on a chain rod turning round a
sprocket and on a stationary bump against Walton's operator applied by hand at the exact first touch (found
independently with a root finder on the rod's true path); the closed loop with the chain stopped, elastic and
frictionless (energy, joins, overlaps); and `granseg run --engine reference --scene track` with frames, VTK,
record, failure and a bit-for-bit `extend`.
"""
import math

import numpy as np
import pytest
from scipy.optimize import brentq

import reference_dem as rd
from granseg.cases import load_case
from granseg.engines.reference import sphere_arrays
from granseg.errors import GransegError, InstabilityError
from granseg.geometry import track_scene
from granseg.geometry.loop import loop_frame, spine_distance
from granseg.initial import make_initial_state

SMALL = {"cell": {"L": 0.1, "Z": 0.012, "x1": 0.06, "x2": 0.088, "image_width": 0.02},
         "species": {"A": {"nu": 0.05}, "B": {"nu": 0.01}}}


@pytest.fixture(scope="module")
def case():
    return load_case("test-II", SMALL)


@pytest.fixture(scope="module")
def scene(case):
    return track_scene(case)


def _track(scene, U=None):
    return rd.Track(straight=scene.L, Y=scene.Y, Z=scene.Z, d=scene.d, U=scene.U if U is None else U, Rc=scene.Rc,
                    chain_pitch=scene.chain_pitch, n_chain=scene.n_chain, stationary_xy=scene.stationary_xy,
                    stationary_s=scene.stationary_s)


def _walton_wall(v, w, n, u, r, m, e, mu, beta0):
    """Walton's operator for a sphere (radius r, mass m, solid) on a body whose contact point moves at u;
    n from the body into the sphere. Returns (v', w')."""
    I = 0.4 * m * r * r
    g = v - u - r * np.cross(w, n)          # contact point of the sphere: v + w x (-r n)
    gn = g @ n
    gt_vec = g - gn * n
    gt = np.linalg.norm(gt_vec)
    k1 = 1.0 + m * r * r / I
    beta = min(beta0, -1.0 + mu * (1.0 + e) * k1 * abs(gn) / gt) if gt > 0 else beta0
    J = -m * (1.0 + e) * gn * n - (m / k1) * (1.0 + beta) * gt_vec
    return v + J / m, w + np.cross(-r * n, J) / I


def _one_impact(case, scene, x0, v0, rod_path, u_at, key, t_end):
    """Run one sphere of species A from x0 at v0 and compare with the exact impact on the rod whose axis is
    rod_path(tau) (2,) at time tau; u_at(c, tau) is the surface velocity at contact point c. Returns the result."""
    spA = case.species[0]
    r, m = spA.radius, spA.mass
    a = sphere_arrays(case, make_initial_state(case, scene, seed=1, nu=(0.001, 0.0)))
    pair, wall = a["pair_impact"], a["wall_impact"]
    rc = r + 0.5 * scene.d
    f = lambda tau: np.linalg.norm(x0[:2] + v0[:2] * tau - rod_path(tau)) - rc
    t_touch = brentq(f, 0.0, t_end, xtol=1e-18, rtol=1e-15, maxiter=500)
    xt = x0 + v0 * t_touch
    n2 = (xt[:2] - rod_path(t_touch)) / rc
    n = np.array([n2[0], n2[1], 0.0])
    c = rod_path(t_touch) + 0.5 * scene.d * n2
    u = np.array([*u_at(c, t_touch), 0.0])
    e, mu, b0 = wall[0, key]
    v1, w1 = _walton_wall(v0, np.zeros(3), n, u, r, m, e, mu, b0)
    res = rd.simulate(x0[None], v0[None], np.zeros((1, 3)), np.array([r]), np.array([m]), np.array([0]),
                      _track(scene), pair, wall, t_end=t_end)
    assert res.ok, res.message
    assert res.stats["collisions_wall"] == 1
    scale = np.linalg.norm(v0)
    assert np.allclose(res.v[0], v1, rtol=0, atol=1e-12 * scale)
    assert np.allclose(res.omega[0], w1, rtol=0, atol=1e-12 * scale / r)
    # the event-driven position: flight to the touch, then away with the new velocity
    assert np.allclose(res.x[0], xt + v1 * (t_end - t_touch), rtol=0, atol=1e-13 * scene.Y)
    return res, n, u


def test_impact_on_a_chain_rod_turning_round_the_sprocket(case, scene):
    """A chain rod in the curve about (L, 0): the axis moves on the arc during the backtracking and the surface
    velocity at the contact point is the sprocket's rotation (U / Rc) z x (c - C), not U along the tangent."""
    L, Rc, U, p = scene.L, scene.Rc, scene.U, scene.chain_pitch
    k = int((L + 0.5 * math.pi * Rc) / p)                 # a rod near the middle of the curve at t = 0
    sk0 = (k + 0.5) * p
    path = lambda tau: loop_frame(sk0 + U * tau, L, Rc)[0]
    om = U / Rc
    u_at = lambda c, tau: om * np.array([-c[1], c[0] - L])
    r = case.species[0].radius
    rc = r + 0.5 * scene.d
    t_hit = 2e-3                                          # the sphere meets the rod 30 deg off its crest
    ax = path(t_hit)
    nrm = loop_frame(sk0 + U * t_hit, L, Rc)[2]
    tg = loop_frame(sk0 + U * t_hit, L, Rc)[1]
    nn = math.cos(math.radians(30)) * nrm + math.sin(math.radians(30)) * tg
    v0 = np.array([*(-0.6 * nn + 0.25 * tg), 0.3])
    x0 = np.array([*(ax + rc * nn - v0[:2] * t_hit), 0.0])
    res, n, u = _one_impact(case, scene, x0, v0, path, u_at, 1, 1.5 * t_hit)
    # the rotation matters: the contact point moves faster than U and not along the rod's tangent
    assert np.linalg.norm(u) > U * 1.02 and abs(u @ np.array([*tg, 0])) < np.linalg.norm(u)


def test_impact_on_a_stationary_bump_in_a_curve(case, scene):
    L, Ro = scene.L, scene.R_outer
    reg = scene.stationary_region
    k = int(np.flatnonzero(reg == 3)[len(np.flatnonzero(reg == 3)) // 2])
    axis = scene.stationary_xy[k]
    r = case.species[0].radius
    rc = r + 0.5 * scene.d
    inward = -axis / np.linalg.norm(axis)                 # the curve about (0, 0): towards its centre
    tg = np.array([-inward[1], inward[0]])
    nn = math.cos(math.radians(20)) * inward + math.sin(math.radians(20)) * tg
    t_hit = 1e-3
    v0 = np.array([*(-0.5 * nn + 0.2 * tg), -0.1])
    x0 = np.array([*(axis + rc * nn - v0[:2] * t_hit), 0.0])
    _one_impact(case, scene, x0, v0, lambda tau: axis, lambda c, tau: (0.0, 0.0), 0, 1.5 * t_hit)


def test_closed_loop_chain_stopped_elastic_frictionless(case, scene):
    """Chain stopped, e = 1 and mu = 0 everywhere: kinetic energy conserved over thousands of impacts with rods,
    bases, side walls and spheres all round the loop; no sphere leaves the channel, many pass the four joins
    between straights and curves, overlaps stay within the tolerance."""
    st = make_initial_state(case, scene, seed=5)
    a = sphere_arrays(case, st)
    S = a["pair_impact"].shape[0]
    pair = np.tile([1.0, 0.0, -1.0], (S, S, 1))
    wall = np.tile([1.0, 0.0, -1.0], (S, 4, 1))
    T = 6.0 * case.time_scale
    times = np.linspace(0, T, 61)
    xs = []
    res = rd.simulate(a["x"], a["v"], a["omega"], a["radius"], a["mass"], a["species"], _track(scene, U=0.0), pair,
                      wall, t_end=T, output_times=times, callback=lambda t, x, v, w, s: xs.append(x.copy()))
    assert res.ok, res.message
    st_ = res.stats
    assert st_["collisions_wall"] > 2000 and st_["collisions_pp"] > 2000
    assert abs(st_["kinetic_energy_J"] / st_["kinetic_energy_initial_J"] - 1) < 1e-10
    assert st_["max_overlap"] < 1.5 * 0.01
    xs = np.array(xs)
    r = a["radius"]
    for x in xs:
        rho, _ = spine_distance(x[:, :2], scene.L)
        assert np.all(rho - r > scene.Rc - 0.02 * r) and np.all(rho + r < scene.R_outer + 0.02 * r)
        assert np.all(np.abs(x[:, 2]) + r < 0.5 * scene.Z + 0.02 * r)
    # join crossings between frames (x passes 0 or L)
    crossed = 0
    for xa, xb in zip(xs[:-1], xs[1:]):
        for edge in (0.0, scene.L):
            crossed += int(np.sum((xa[:, 0] - edge) * (xb[:, 0] - edge) < 0))
    assert crossed > 100


def test_track_run_frames_vtk_record_extend(case, scene, tmp_path):
    """`granseg run --engine reference --scene track` and `extend`: frames, VTK, record, impacts; the extended
    run equals the uninterrupted one bit for bit."""
    from granseg.rundir import RunDir
    from granseg.runner import extend, run
    st = make_initial_state(case, scene, seed=7)
    knobs = {"output_dtdagger": 0.5}
    a = run(case, "reference", "track", t_dagger=1.0, out=tmp_path / "a", state=st, progress=False, knobs=knobs)
    assert a.record["status"] == "complete" and a.n_frames == 3
    assert len(list((tmp_path / "a" / "vtk").glob("*.vtu"))) == 3
    assert (tmp_path / "a" / "impacts.npz").exists()
    extend(RunDir.open(a.path), 2.0, progress=False)
    b = run(case, "reference", "track", t_dagger=2.0, out=tmp_path / "b", state=st, progress=False, knobs=knobs)
    ra, rb = RunDir.open(tmp_path / "a"), RunDir.open(tmp_path / "b")
    assert ra.n_frames == rb.n_frames == 5
    fa, fb = ra.frame(-1), rb.frame(-1)
    assert fa.t == fb.t and np.array_equal(fa.x, fb.x) and np.array_equal(fa.v, fb.v)
    rho, _ = spine_distance(fb.x[:, :2], scene.L)
    assert rho.min() > scene.Rc and rho.max() < scene.R_outer
    stats = rb.record["stats"]
    assert stats["collisions_wall"] > 100 and stats["max_overlap"] < 4 * 0.01
    assert rb.record["reference"]["boundary"] == "Track"


def test_track_run_failure_is_detected_and_named(case, scene, tmp_path):
    from granseg.runner import run
    st = make_initial_state(case, scene, seed=7)
    with pytest.raises(InstabilityError, match="speed_limit_U"):
        run(case, "reference", "track", t_dagger=0.5, out=tmp_path / "f", state=st, progress=False,
            knobs={"speed_limit_U": 0.01})


def test_track_refuses_periodic_depth(case, scene, tmp_path):
    from granseg.runner import run
    with pytest.raises(GransegError, match="side_walls"):
        run(case, "reference", "track", t_dagger=0.5, out=tmp_path / "g", progress=False,
            knobs={"side_walls": False})
    assert not (tmp_path / "g").exists()


@pytest.mark.slow
def test_full_test_II_track_cold_start_runs_clean():
    """The whole Test II track (27,341 spheres, 384 chain and 372 stationary rods with the spacing schedule) for
    0.3 t-dagger from the case's initial state: no failure, every centre in the channel, overlaps within 2x the
    tolerance, impacts on both rod kinds."""
    case = load_case("test-II")
    scene = track_scene(case)
    a = sphere_arrays(case, make_initial_state(case, scene, seed=1))
    res = rd.simulate(a["x"], a["v"], a["omega"], a["radius"], a["mass"], a["species"], _track(scene),
                      a["pair_impact"], a["wall_impact"], t_end=0.3 * case.time_scale)
    assert res.ok, res.message
    assert res.stats["max_overlap"] < 2 * 0.01
    rho, _ = spine_distance(res.x[:, :2], scene.L)
    assert rho.min() > scene.Rc and rho.max() < scene.R_outer
    from reference_dem.tally import KIND_WALL0, unpack
    counts = unpack(res.tally)["counts"].sum(axis=1)
    # bumps + outer base, chain rods + chain base, camera glass, far side: every body was hit
    assert np.all(counts[KIND_WALL0:KIND_WALL0 + 4] > 100)


def test_track_threads_give_the_serial_trajectory_bit_for_bit(case, scene, tmp_path):
    """The setting `threads`: the kernel's parallel scans (flight, overlap flags, wall bound, spheres touching a
    boundary) leave the impacts serial and in order, so 1 and 2 threads give the same run bit for bit; the record
    holds the count."""
    from granseg.rundir import RunDir
    from granseg.runner import run
    st = make_initial_state(case, scene, seed=7)
    runs = {}
    for n in (1, 2):
        r = run(case, "reference", "track", t_dagger=1.0, out=tmp_path / f"t{n}", state=st, progress=False,
                knobs={"output_dtdagger": 1.0, "vtk": False, "threads": n})
        runs[n] = RunDir.open(r.path)
        assert runs[n].record["stats"]["threads"] == n
    f1, f2 = runs[1].frame(-1), runs[2].frame(-1)
    assert f1.t == f2.t and np.array_equal(f1.x, f2.x) and np.array_equal(f1.v, f2.v)
    assert np.array_equal(f1.omega, f2.omega)
    assert runs[1].record["stats"]["collisions"] == runs[2].record["stats"]["collisions"] > 500
