"""Gravity histories (wrapper/cases/gravity.py) and their use by the engines: a free sphere follows the double time
integral of g(t) in the reference DEM and in LIGGGHTS; a constant gravity between two thermal walls gives the
barometric profile of a dilute elastic gas; a case's [gravity] table reaches the run record."""
import math
from pathlib import Path

import numpy as np
import pytest

from granseg.cases import gravity as G
from granseg.cases import load_case
from granseg.errors import CaseError, GransegError


def exact_integrals(times, g, T):
    """Exact single and double integrals over [0, T] of the piecewise-linear g (constant outside the knots):
    v(T) - v(0) = int g, x(T) - x(0) - v(0) T = int (T - s) g(s) ds (Simpson is exact on each linear piece)."""
    knots = np.union1d(np.concatenate([[0.0], times[(times > 0) & (times < T)], [T]]), [])
    gi = np.stack([np.interp(knots, times, g[:, c]) for c in range(3)], axis=1)
    a, b = knots[:-1], knots[1:]
    ga, gb = gi[:-1], gi[1:]
    h = (b - a)[:, None]
    dv = np.sum(0.5 * (ga + gb) * h, axis=0)
    mid = 0.5 * (ga + gb)
    dx = np.sum(h / 6 * ((T - a)[:, None] * ga + 4 * (T - 0.5 * (a + b))[:, None] * mid + (T - b)[:, None] * gb),
                axis=0)
    return dv, dx


# ---------------------------------------------------------------- the history
def test_history_is_piecewise_linear_constant_outside_and_shifts():
    h = G.GravityHistory([1.0, 2.0, 4.0], [[0, 0, 0], [0, -2, 0], [1, 0, 0]])
    assert np.allclose(h.at(0.0), [0, 0, 0]) and np.allclose(h.at(1.5), [0, -1, 0])
    assert np.allclose(h.at(3.0), [0.5, -1, 0]) and np.allclose(h.at(9.0), [1, 0, 0])
    assert h.at(np.array([0.5, 1.5])).shape == (2, 3) and h.max_norm == pytest.approx(2.0)
    s = h.shifted(1.5)
    tt = np.linspace(0, 5, 41)
    assert np.allclose(s.at(tt), h.at(tt + 1.5), atol=1e-15)
    rec = s.to_record()
    assert G.GravityHistory.from_record(rec) == s and "from t = 1.5 s" in s.describe()
    with pytest.raises(GransegError, match="increase strictly"):
        G.GravityHistory([0.0, 0.0], [[0, 0, 0], [0, 0, 0]])


def test_parabola_pull_then_reduced_gravity_with_seeded_fluctuations():
    h = G.parabola(pull_mag=18.0, pull_dir=(0, -2, 0), pull_duration=20.0, transition=1.0, jitter_pp=0.2,
                   band=(0.05, 1.0), seed=7)
    t_on = h.params["t_on"]
    assert t_on == 21.0 and h.end == pytest.approx(41.0)
    mean_pull = h.at(np.linspace(2, 18, 200)).mean(axis=0)
    assert mean_pull[1] == pytest.approx(-18.0, abs=0.05) and abs(mean_pull[0]) < 0.05
    late = h.at(np.linspace(t_on, h.end, 4001))
    pp = late.max(axis=0) - late.min(axis=0)
    assert np.all(pp <= 0.2 + 1e-9) and np.all(pp > 0.1)            # the whole history's pp is 0.2 per axis
    whole = h.at(np.linspace(0, h.end, 20001)) - h.exact(np.array([0.0]))[0] * 0
    assert np.ptp(whole[:, 0]) == pytest.approx(0.2, rel=0.02)
    # the table samples its exact form (base + sinusoids) within the stated error
    assert h.sampling_error() < 0.003 * 0.2
    # seeded: the same seed gives the same history, another seed another; the record rebuilds it
    assert G.parabola(seed=7, pull_dir=(0, -2, 0)) == h
    assert not G.parabola(seed=8, pull_dir=(0, -2, 0)) == h
    assert G.GravityHistory.from_record(h.to_record()) == h
    assert "seed 7" in h.describe() and "18 m/s^2" in h.describe()
    with pytest.raises(GransegError, match="band"):
        G.parabola(band=(1.0, 0.5))


def test_liggghts_formulas_evaluate_to_the_history():
    """The deck's formulas (ramps, sinusoids, split into pieces) give the table (or the parabola's exact form)."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.001, 0.01, 300))
    hist = G.GravityHistory(t, rng.normal(0, 1, (300, 3)))
    dt = 1e-5

    def evaluate(lines, step):
        vals = {}
        for name, expr in lines:
            e = expr.replace("step", repr(float(step)))
            for k in sorted(vals, key=len, reverse=True):
                e = e.replace("v_" + k, repr(vals[k]))
            vals[name] = eval(e, {"abs": abs, "sin": math.sin})
        return np.array([vals["gx"], vals["gy"], vals["gz"]])

    lines = G.liggghts_variables(hist, dt)
    assert max(len(e) for _, e in lines) <= 1600 and len(lines) > 3      # split into pieces
    for step in (0, 77, 1234, 55555, 99999, 10 ** 6):
        assert np.allclose(evaluate(lines, step), hist.at(step * dt), rtol=0, atol=1e-11)
    p = G.parabola(pull_duration=1.0, duration=4.0, band=(0.5, 3.0), seed=2)
    lines = G.liggghts_variables(p, dt)
    for step in (0, 50000, 100000, 150000, 399999):
        assert np.allclose(evaluate(lines, step), p.exact(step * dt), rtol=0, atol=1e-12)


# ---------------------------------------------------------------- files and the case
def test_table_file_errors_name_file_line_and_column(tmp_path):
    f = tmp_path / "g.csv"
    f.write_text("t, gx, gy, gz\n# measured\n0, 0, -0.1, 0\n0.5, 0.01, -0.05, 0\n")
    h = G.from_table(f)
    assert np.allclose(h.at(0.25), [0.005, -0.075, 0])
    f.write_text("0 0 0 0\n1 0 0\n")
    with pytest.raises(GransegError, match=r"line 2 has 3 columns.*fix"):
        G.from_table(f)
    f.write_text("0 0 0 0\n1 0 x 0\n")
    with pytest.raises(GransegError, match=r"line 2, column 3 \(gy\).*fix"):
        G.from_table(f)
    f.write_text("0 0 0 0\n0 0 0 0\n")
    with pytest.raises(GransegError, match=r"line 2, column 1 \(t\).*does not increase"):
        G.from_table(f)
    with pytest.raises(GransegError, match="cannot be read"):
        G.from_table(tmp_path / "missing.csv")


def test_case_gravity_table_is_relative_to_the_case_file_and_defaults_to_none(tmp_path):
    base = load_case("test-II")
    assert base.gravity is None and "gravity" not in base.to_dict()
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "acc.txt").write_text("0 0 -0.1 0\n2 0 0.1 0\n")
    (tmp_path / "c.toml").write_text('base = "test-II"\n[gravity]\nmodel = "table"\nfile = "sub/acc.txt"\n')
    c = load_case(tmp_path / "c.toml")
    assert np.allclose(c.gravity.at(1.0), [0, 0, 0]) and c.digest() != base.digest()
    # self-contained: the table is in the case dict, so the case rebuilds without the file
    (tmp_path / "sub" / "acc.txt").unlink()
    assert type(c).from_dict(c.to_dict()).gravity == c.gravity
    p = load_case("test-II", {"gravity": {"model": "parabola", "seed": 4, "jitter_pp": 0.4}})
    assert p.gravity.model == "parabola" and p.gravity.params["jitter_pp"] == 0.4
    assert load_case("test-II", {"gravity": {"model": "constant", "g": [0, -0.1, 0]}}).gravity.max_norm == 0.1
    assert load_case("test-II", {"gravity": {"model": "none"}}).digest() == base.digest()
    for bad, words in (({"model": "moon"}, "gravity.model"), ({"model": "constant", "g": [1, 2]}, "gravity.g"),
                       ({"model": "parabola", "pull_mag": "big"}, "gravity.pull_mag"),
                       ({"model": "parabola", "spin": 1}, "gravity.spin"),
                       ({"model": "table"}, "gravity.file"),
                       ({"model": "table", "file": str(tmp_path / "nope.csv")}, "cannot be read")):
        with pytest.raises(CaseError, match=words):
            load_case("test-II", {"gravity": bad})


# ---------------------------------------------------------------- the engines
def test_reference_free_sphere_follows_the_double_integral_of_g():
    """One sphere, no contacts: x(T) = x0 + v0 T + int_0^T (T - s) g(s) ds and v(T) = v0 + int g, to round-off
    (each step stays within one linear piece and integrates it exactly)."""
    from reference_dem import Box, simulate
    r = np.array([1.6e-3])
    m = 1190.0 * 4 / 3 * np.pi * r ** 3
    hist = G.parabola(pull_mag=0.3, pull_dir=(0.2, -1, 0.1), pull_duration=0.02, transition=0.01, jitter_pp=0.2,
                      band=(20, 80), duration=0.08, seed=5)
    x0, v0 = np.array([[0.025, 0.025, 0.025]]), np.array([[0.01, -0.02, 0.03]])
    T = 0.1                                  # past the last knot: g stays at its last value
    res = simulate(x0, v0, np.zeros((1, 3)), r, m, np.zeros(1, int), Box(0.05, 0.05, 0.05),
                   np.tile([0.9, 0.1, 0.3], (1, 1, 1)), t_end=T, gravity=hist, output_times=[0.037])
    assert res.ok, res.message
    dv, dx = exact_integrals(hist.times, hist.g, T)
    np.testing.assert_allclose(res.v[0], v0[0] + dv, rtol=0, atol=1e-14)
    np.testing.assert_allclose(res.x[0], x0[0] + v0[0] * T + dx, rtol=0, atol=1e-14)
    # a knot is never stepped across: the steps are at least the knots within the run
    assert res.stats["steps"] >= int(np.sum(hist.times < T))


@pytest.mark.liggghts
@pytest.mark.parametrize("mode", ["segments", "formula"])
def test_liggghts_free_sphere_follows_the_double_integral_of_g(tmp_path, mode):
    """The decks' gravity blocks (templates/liggghts/_gravity.j2 and _gravity_run.j2) on one free sphere, velocity
    Verlet: in runs of constant g (the window deck: 4 per knot interval, midpoint values) it follows the table's
    integrals (velocity exact at run ends, position to g' h^2 T / 12 ~ 1e-9 m), with one formula (the track deck)
    the parabola's exact form's, to O(dt^2)."""
    from granseg.engines.liggghts_io import render_template, run_liggghts, write_data_file
    hist = G.parabola(pull_mag=0.3, pull_dir=(0.2, -1, 0.1), pull_duration=0.02, transition=0.01, jitter_pp=0.2,
                      band=(20, 80), duration=0.06, seed=5)
    dt = 1e-5
    n = 8000 if mode == "segments" else 5000   # runs: 0.08 s, past the last knot; the formula: 0.05 s (~290 us/step)
    ctx = G.liggghts_context(hist, dt, "all", (0, n) if mode == "segments" else None)
    block = render_template("_gravity.j2", **ctx)
    runs = render_template("_gravity_run.j2", end_step=n, **ctx)
    assert (f"run {n} upto" in runs) and (runs.count("run ") > 100) == (mode == "segments")
    x0, v0 = np.array([0.5, 0.5, 0.5]), np.array([0.01, -0.02, 0.03])
    write_data_file(tmp_path / "free.data", "free sphere", (0, 1, 0, 1, 0, 1),
                    [{"id": np.array([1]), "type": np.array([1]), "diameter": np.array([3.2e-3]),
                      "density": np.array([1190.0]), "x": x0[None, :], "v": v0[None, :], "omega": np.zeros((1, 3))}])
    fmt = " ".join(["%d"] + ["%.16g"] * 6)
    (tmp_path / "free.in").write_text(f"""units si
atom_style sphere
atom_modify map array sort 0 0.0
boundary f f f
newton off
communicate single vel yes
read_data free.data
pair_style none
timestep {dt}
fix integr all nve/sphere
{block}
dump d all custom {n} dump_*.txt id x y z vx vy vz
dump_modify d sort id format "{fmt}"
{runs}
print "GRANSEG_DECK_COMPLETE"
""")
    run_liggghts(tmp_path / "free.in", tmp_path, tmp_path / "screen.txt", tmp_path / "log.lammps", timeout=120)
    row = np.loadtxt(tmp_path / f"dump_{n}.txt", skiprows=9)
    T = n * dt
    if mode == "segments":      # the table, constant after its last knot (as in the reference DEM)
        dv, dx = exact_integrals(hist.times, hist.g, T)
    else:                       # the exact form: base + sinusoids (which go on after the last knot)
        from scipy.integrate import simpson
        s = np.linspace(0, T, 160001)
        g = hist.exact(s)
        dv = simpson(g, x=s, axis=0)
        dx = simpson((T - s)[:, None] * g, x=s, axis=0)
    assert np.max(np.abs(dx)) > 1e-5
    assert np.max(np.abs(row[4:7] - (v0 + dv))) < 1e-9          # m/s (dv ~ 1e-2 m/s)
    assert np.max(np.abs(row[1:4] - (x0 + v0 * T + dx))) < (1e-8 if mode == "segments" else 1e-10)  # m (dx ~ 1e-4)


def test_constant_gravity_between_thermal_walls_gives_the_barometric_profile():
    """Dilute elastic smooth spheres between two thermal walls at T (y = 0, Ly; periodic x, z) under g along -y:
    number density exp(-m g y / T). The scale height from the mean height (maximum likelihood for a truncated
    exponential of centres in [r, Ly - r]) agrees with T / (m g) within errors (time blocks), and so does the
    binned profile."""
    from reference_dem import ThermalBox, simulate
    N, r, rho = 48, 1.0e-3, 1190.0
    m = rho * 4 / 3 * np.pi * r ** 3
    H, g = 8e-3, 1.0                           # scale height [m], |g| [m/s^2]
    T = m * g * H                              # J
    L = (0.06, 0.03, 0.06)
    rng = np.random.default_rng(11)
    # a coarse lattice (no overlaps), Maxwellian velocities at T
    k = np.arange(N)
    x = np.column_stack([(k % 4 + 0.5) * L[0] / 4, ((k // 4) % 3 + 0.5) * L[1] / 3, (k // 12 + 0.5) * L[2] / 4])
    v = rng.normal(0, math.sqrt(T / m), (N, 3))
    pair = np.tile([1.0, 0.0, -1.0], (1, 1, 1))
    wall = np.tile([1.0, 0.0, -1.0], (1, 2, 1))
    t_eq, t_end, every = 1.0, 13.0, 0.02
    outs = np.arange(t_eq, t_end + 1e-9, every)
    ys = []
    res = simulate(x, v, np.zeros((N, 3)), np.full(N, r), np.full(N, m), np.zeros(N, int),
                   ThermalBox(*L, T_lo=T, T_hi=T, seed=5), pair, wall, t_end=t_end, gravity=(0.0, -g, 0.0),
                   output_times=outs, callback=lambda t, x, v, w, st: ys.append(x[:, 1].copy()))
    assert res.ok, res.message
    y = np.array(ys) - r                       # heights above the lowest centre position, (frames, N)
    b = L[1] - 2 * r

    def scale_from_mean(mean):
        # mean of an exponential truncated to [0, b]: H - b / (exp(b / H) - 1); solve for H
        lo, hi = 1e-4, 1.0
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            if mid - b / math.expm1(b / mid) < mean:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    blocks = np.array_split(np.arange(len(y)), 10)
    h_blocks = np.array([scale_from_mean(y[i].mean()) for i in blocks])
    h_fit = scale_from_mean(y.mean())
    err = h_blocks.std(ddof=1) / math.sqrt(len(blocks))
    assert abs(h_fit - H) < 3 * err + 0.01 * H, (h_fit, H, err)
    assert err < 0.05 * H
    # the binned profile: counts against the truncated exponential, block errors
    edges = np.linspace(0, b, 7)
    want = np.diff(-np.exp(-edges / H)) / (1 - math.exp(-b / H))
    per_block = np.array([np.histogram(y[i], edges)[0] / y[i].size for i in blocks])
    got, e = per_block.mean(axis=0), per_block.std(axis=0, ddof=1) / math.sqrt(len(blocks))
    assert np.all(np.abs(got - want) < 4 * e + 0.01), (got, want, e)
    assert got[0] / got[-1] > 5                # strongly stratified (exp(b 5/6 / H) = 11)


def test_reference_run_records_the_case_history_and_the_mean_velocity_follows_it(tmp_path):
    """End to end: a case's [gravity] table in a periodic box (no walls; impacts conserve momentum) moves the mean
    velocity by exactly int g; the run record holds the history; extend continues it."""
    from granseg.runner import extend, run
    table = tmp_path / "acc.csv"
    table.write_text("t, gx, gy, gz\n0, 0, 0, 0\n0.002, 0.5, -1.0, 0\n0.004, 0, 0.2, 0.1\n")
    (tmp_path / "case.toml").write_text('base = "test-II"\nname = "grav"\n[gravity]\nmodel = "table"\n'
                                        'file = "acc.csv"\n')
    case = load_case(tmp_path / "case.toml")
    td = case.U / case.cell.Y * 0.003          # t-dagger of 3 ms
    rd = run(case, "reference", "box", t_dagger=td, out=tmp_path / "run", progress=False,
             knobs={"vtk": False, "output_interval": 0.001})
    rec = rd.record
    assert rd.status == "complete"
    inp = rec["reference"]
    assert inp["gravity"]["model"] == "table" and inp["gravity"]["n_knots"] == 3
    assert "gravity: table" in rd.log_path.read_text()
    hist = case.gravity

    def mean_v(fr):
        return np.sum(fr.v * case_masses(fr)[:, None], axis=0) / np.sum(case_masses(fr))

    def case_masses(fr):
        return np.array([case.species[s].mass for s in fr.species])

    f0, f1 = rd.frame(0), rd.frame(-1)
    dv, _ = exact_integrals(hist.times, hist.g, f1.t - f0.t)
    np.testing.assert_allclose(mean_v(f1) - mean_v(f0), dv, rtol=0, atol=1e-12)
    rd2 = extend(rd, t_dagger=2 * td, progress=False)
    f2 = rd2.frame(-1)
    dv2, _ = exact_integrals(hist.times, hist.g, f2.t)
    np.testing.assert_allclose(mean_v(f2) - mean_v(f0), dv2, rtol=0, atol=1e-12)


def test_case_gravity_start_shifts_the_history():
    c = load_case("test-II", {"gravity": {"model": "parabola", "seed": 2, "start": 21.0}})
    full = load_case("test-II", {"gravity": {"model": "parabola", "seed": 2}}).gravity
    tt = np.linspace(0, 15, 301)
    assert np.allclose(c.gravity.at(tt), full.at(tt + 21.0), atol=1e-15) and c.gravity.shift == 21.0
    with pytest.raises(CaseError, match="gravity.start"):
        load_case("test-II", {"gravity": {"model": "parabola", "start": -1}})


@pytest.mark.liggghts
def test_short_settle_hands_the_pulled_bed_to_the_reference_dem(tmp_path):
    """A short settle (pull-up 0.05 t-dagger in LIGGGHTS, chain at rest, 18 m/s^2 along -y; then 0.05 t-dagger in the
    reference DEM, chain moving, reduced gravity from the onset): the pull moves the bed towards y = 0, the handover
    keeps ids and removes the soft overlaps, the settle run records the shifted parabola."""
    from granseg.settle import settle_runs
    case = load_case("test-II")
    res = settle_runs(case, tmp_path / "s", engine="reference", replicas=1, t_dagger=0.05, pull_tdagger=0.05,
                      progress=False, knobs={"vtk": False, "output_dtdagger": 0.025},
                      pull_knobs={"output_dtdagger": 0.025})
    r = res[0]
    pull, settle = r["pull_run"], r["settle_run"]
    assert pull.status == "complete" and settle.status == "complete"
    assert pull.record["knobs"]["window_chain"] == "static"
    f0, f1 = pull.frame(0), pull.frame(-1)
    dvy = np.mean(f1.v[:, 1] - f0.v[:, 1])
    assert dvy < -0.5 * 18.0 * (f1.t - f0.t)          # the pull accelerates the bed along -y (walls take some)
    s0 = settle.frame(0)
    assert np.array_equal(s0.id, f1.id) and np.allclose(s0.v, f1.v)
    rel = r["handover"]["relaxation"]
    assert rel["largest_residual_overlap_m"] < 0.01 * case.species[0].radius
    assert rel["largest_move_m"] < 0.1 * case.species[0].radius
    g = settle.record["reference"]["gravity"]
    assert g["model"] == "parabola" and g["shift_s"] == r["t_on_s"] == 21.0
    assert settle.record["settle"]["phase"] == "settle"
    with pytest.raises(GransegError, match="parabola"):
        settle_runs(load_case("test-II", {"gravity": {"model": "constant", "g": [0, 0, 0.1]}}), tmp_path / "x")
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
@pytest.mark.liggghts
def test_liggghts_track_grains_in_free_flight_gain_the_integral_of_g(tmp_path):
    """The track deck's gravity formula (2 pitches, the sparse bed of the track tests; ~18 s, so slow): every grain
    that touched nothing gained int g (to the dump's 7 digits); they are most of them (85 % measured)."""
    import re
    from granseg.engines import liggghts_track as lt
    from granseg.engines.liggghts_io import read_dump, run_liggghts
    from granseg.geometry import track_scene
    from granseg.geometry.chain import chain_loop
    from test_liggghts_track import _small_state
    case = load_case("test-II", {"gravity": {"model": "table", "times": [0.0, 0.004, 0.008],
                                             "g": [[0, 0, 0], [3.0, -2.0, 0], [0, 0, 1.0]]}})
    scene = track_scene(case)
    loop = chain_loop(case, scene)
    state = _small_state(case, scene)
    knobs = {"chain": "spheres", "duration_s": 2 * loop.tau, "steps_per_contact": 5, "vtk": False,
             "output_interval": loop.tau, "chain_dump_interval": loop.tau}
    deck = lt.render_track_deck(case, scene, state, None, knobs, tmp_path / "input")
    assert "fix gravity_history grains addforce" in deck.read_text()
    run_liggghts(deck, tmp_path / "input", tmp_path / "screen.txt", tmp_path / "log.lammps")
    info = lt.track_deck_info(tmp_path / "input")
    dumps = sorted(Path(info["dump_dir"]).glob("grains_*.dump"), key=lambda p: int(re.findall(r"\d+", p.name)[-1]))
    (s0, c0), (s1, c1) = read_dump(dumps[0]), read_dump(dumps[-1])
    dv = np.column_stack([c1[k] - c0[k] for k in ("vx", "vy", "vz")])
    want, _ = exact_integrals(case.gravity.times, case.gravity.g, (s1 - s0) * info["dt"])
    free = np.all(np.abs(dv - want) < 1e-6, axis=1)
    assert s0 == 0 and free.mean() > 0.6, free.mean()
    assert np.allclose(np.median(dv, axis=0), want, rtol=0, atol=1e-7)
