"""The settling analysis (granseg.analysis.settling, `granseg settling`): on synthetic runs whose mean velocity
relaxes at a known rate (the settling time is computable by hand), and on short real reference-DEM runs of the
Test II window developing from their initial state, with a run too short for a late-time part and the steady-profile
comparator telling a flow under strong residual gravity from one without."""

import json

import numpy as np
import pandas as pd
import pytest

from granseg.analysis.settling import compare_steady, settling_analysis
from granseg.cases import load_case
from granseg.cli import main
from granseg.ensemble import Ensemble
from granseg.errors import GransegError, RunDirError
from granseg.geometry import window_scene
from granseg.rundir import RunDir
from granseg.runner import run

CASE = load_case("test-II")
TAU, C, DT = 5.0, 0.25, 0.25        # relaxation time and initial offset of u/U, frame spacing (t-dagger)
U_ONLY = {"u_over_U": 0.02}


def write_relaxing_run(path, seed, t_end=24.0, sigma=0.002, n=200):
    """Window run of spheres uniform in the gap, drawn anew every frame, with u_x / U = 0.5 y / Y + C exp(-t/TAU)
    (t in t-dagger) plus Maxwellian noise of sigma [m/s]: u/U deviates from its late value by about C exp(-t/TAU)
    in every slice."""
    scene = window_scene(CASE)
    rng = np.random.default_rng(seed)
    ts = CASE.time_scale
    rd = RunDir.create(path, case=CASE, engine="synthetic", scene=scene, seed=seed, t_dagger=t_end)
    sp = (rng.uniform(size=n) < 0.5).astype(np.int8)
    r = np.where(sp == 0, CASE.species[0].radius, CASE.species[1].radius)
    lo, hi = CASE.cell.d / 2 + r, CASE.cell.Y - CASE.cell.d / 2 - r
    for k in range(int(round(t_end / DT)) + 1):
        td = k * DT
        x = np.c_[rng.uniform(0, scene.Lx, n), rng.uniform(lo, hi),
                  rng.uniform(-CASE.cell.Z / 2 + r, CASE.cell.Z / 2 - r)]
        v = rng.normal(0, sigma, (n, 3))
        v[:, 0] += CASE.U * (0.5 * x[:, 1] / CASE.cell.Y + C * np.exp(-td / TAU))
        rd.write_frame(td * ts, x, v, np.zeros((n, 3)), sp, r, np.arange(n))
    rd.finish("complete", "synthetic")
    return rd


def expected_settling(block, t_end, late_from, tol):
    """The settling t-dagger of a noiseless write_relaxing_run: the first block after which every block's mean
    offset is within tol of the late part's."""
    t = np.arange(int(round(t_end / DT)) + 1) * DT
    off = C * np.exp(-t / TAU)
    late = off[t >= late_from - 1e-9].mean()
    n_pre = int(round(late_from / block))
    dev = np.array([abs(off[(t >= k * block - 1e-9) & (t < (k + 1) * block - 1e-9)].mean() - late)
                    for k in range(n_pre)])
    bad = np.flatnonzero(dev > tol)
    return (bad[-1] + 1) * block if bad.size else 0.0


def test_settling_time_of_a_known_relaxation_per_run_and_averaged(tmp_path, capsys):
    ens = Ensemble.create(tmp_path / "ens", case=CASE, engine="synthetic", scene=window_scene(CASE), n_replicas=2,
                          base_seed=3, t_dagger=24.0)
    runs = [write_relaxing_run(p, seed=i).path for i, p in enumerate(ens.replica_paths)]
    want = expected_settling(1.0, 24.0, 16.0, 0.02)
    assert 10.0 <= want <= 14.0          # C exp(-t/TAU) = 0.02 at t = TAU ln(C / 0.02) = 12.6
    one = settling_analysis(runs[:1], block=1.0, tolerances=U_ONLY, n_boot=20)
    assert one.t_dagger == want and one.meta["late_from_dagger"] == 16.0 and one.meta["error"] == "bootstrap"
    # one run: bootstrap plus the block resolution 1 / sqrt(12)
    assert one.t_dagger_se >= 1.0 / np.sqrt(12.0) - 1e-12
    # per replica, then averaged: the same settling time whatever the number of replicas (an ensemble directory
    # stands for its replicas)
    two = settling_analysis([ens.path], block=1.0, tolerances=U_ONLY)
    assert two.meta["n_replicas"] == 2 and two.meta["per_replica_t_dagger"] == [want] * 2
    assert two.t_dagger == want and two.meta["error"] == "replica" and two.meta["t_settle_dagger_replica_se"] == 0.0
    assert two.t_dagger_se == pytest.approx(1.0 / np.sqrt(12.0))     # the block resolution remains
    assert two.meta["t_settle_s"] == pytest.approx(want * CASE.cell.Y / CASE.U)
    assert two.meta["late_steady"]
    c = two.curve
    assert set(c.replica) == {"replica-000", "replica-001", "mean"} and len(c) == 3 * 24
    mean = c[c.replica == "mean"].set_index("block")
    block0 = C * np.exp(-np.arange(4) * DT / TAU).mean() - C * np.exp(-np.arange(64, 97) * DT / TAU).mean()
    assert mean.dev_u_over_U[0] == pytest.approx(block0, rel=0.05)
    assert not mean.within[int(want) - 1] and mean.within[int(want)]
    # a looser tolerance settles earlier, a stricter one later
    loose = settling_analysis(runs[:1], block=1.0, tolerances={"u_over_U": 0.05}, n_boot=2)
    strict = settling_analysis(runs[:1], block=1.0, tolerances={"u_over_U": 0.01}, n_boot=2)
    assert loose.t_dagger < want < strict.t_dagger
    # the CLI on one run writes beside it and prints the settling time in t-dagger and in seconds
    assert main(["settling", str(runs[0]), "--check", "u_over_U", "--block", "1", "--bootstrap", "5"]) == 0
    out = capsys.readouterr().out
    assert f"settling t-dagger = {want:.4g} +- " in out and "(bootstrap error" in out
    assert f"t = t-dagger Y/U = {want * CASE.time_scale:.4g}" in out
    assert (runs[0] / "settling.json").exists() and (runs[0] / "settling_curve.png").exists()


def test_noise_near_the_tolerance_delays_settling_unless_subtracted(tmp_path):
    # one block's noise in u/U about 0.8 of the tolerance: the plain criterion waits for quiet blocks (late, or
    # never); with the noise subtracted in quadrature the settling time is the noise-free one within a block
    runs = [write_relaxing_run(tmp_path / f"n{i}", seed=i, sigma=0.15).path for i in range(3)]
    want = expected_settling(1.0, 24.0, 16.0, 0.02)
    raw = settling_analysis(runs, block=1.0, tolerances=U_ONLY)
    assert 0.5 * 0.02 < raw.meta["noise_floor"]["u_over_U"] < 0.02
    assert not raw.t_dagger <= want + 1.0             # NaN (a run not settled) or late
    sub = settling_analysis(runs, block=1.0, tolerances=U_ONLY, subtract_noise=True)
    assert sub.meta["criterion"]["subtract_noise"] and abs(sub.t_dagger - want) <= 1.0
    assert {"dev_raw_u_over_U", "dev_u_over_U"} <= set(sub.curve.columns)
    d = sub.curve[sub.curve.replica == "n0"]
    assert (d.dev_u_over_U <= d.dev_raw_u_over_U).all()
    with pytest.raises(GransegError, match="rms norm"):
        settling_analysis(runs, block=1.0, tolerances=U_ONLY, subtract_noise=True, norm="max")


def test_bad_settings_are_refused(tmp_path):
    rd = write_relaxing_run(tmp_path / "r", seed=0, t_end=6.0, n=20)
    with pytest.raises(GransegError, match="unknown settling quantity 'temperature'"):
        settling_analysis([rd.path], tolerances={"temperature": 0.1})
    with pytest.raises(GransegError, match="must be a positive number"):
        settling_analysis([rd.path], tolerances={"phi": -1})
    with pytest.raises(GransegError, match="block width"):
        settling_analysis([rd.path], block=0.0)
    with pytest.raises(RunDirError, match="too short"):
        settling_analysis([rd.path], block=4.0)          # one block of 4 in 6 t-dagger: no late part after it
    other = write_relaxing_run(tmp_path / "o", seed=1, t_end=6.0, n=20)
    record = json.loads((other.path / "record.json").read_text())
    record["case"]["name"] = "test-I"
    (other.path / "record.json").write_text(json.dumps(record))
    with pytest.raises(RunDirError, match="share case and scene"):
        settling_analysis([rd.path, other.path], block=1.0, tolerances=U_ONLY)


# ---------------------------------------------------------------- real reference-DEM runs
FRAMES = {"output_dtdagger": 0.5, "vtk": False}


@pytest.fixture(scope="module")
def windows(tmp_path_factory):
    """Two replicas of the Test II window (2 rod periods) from their initial states, t-dagger 30, and one under a
    strong residual gravity across the gap (2 m/s^2 towards the stationary wall; 10 m/s^2 jams the hard-sphere
    bed), t-dagger 20."""
    d = tmp_path_factory.mktemp("settle")
    reps = [run(CASE, "reference", "window", t_dagger=30.0, out=d / f"w{s}", n_periods=2, seed=s, knobs=FRAMES,
                progress=False).path for s in (1, 2)]
    heavy = run(CASE, "reference", "window", t_dagger=20.0, out=d / "g", n_periods=2, seed=3,
                knobs={**FRAMES, "gravity_y": -2.0}, progress=False).path
    return reps, heavy


def test_the_window_settles_from_its_initial_state(windows, tmp_path, capsys):
    reps, _ = windows
    # a tiny box: phi and nu of one block are noise-dominated (the analysis says so), u/U and sqrt(T)/U are not
    tol = {"u_over_U": 0.05, "sqrtT_over_U": 0.01}
    res = settling_analysis(reps, block=2.0, tolerances=tol)
    assert res.meta["late_from_dagger"] == pytest.approx(20.0) and res.meta["n_blocks"] == 15
    assert np.isfinite(res.t_dagger) and 2.0 <= res.t_dagger < 20.0 and res.meta["error"] == "replica"
    per = res.meta["per_replica_t_dagger"]
    assert len(per) == 2 and res.t_dagger == pytest.approx(np.mean(per))
    assert res.meta["t_settle_dagger_replica_se"] == pytest.approx(np.std(per, ddof=1) / np.sqrt(2))
    assert res.t_dagger_se == pytest.approx(np.hypot(np.std(per, ddof=1) / np.sqrt(2), 2.0 / np.sqrt(12.0)))
    mean = res.curve[res.curve.replica == "mean"].set_index("block")
    # the initial state is far from the developed flow: the first block is off by several tolerances
    assert mean.dev_u_over_U[0] > 2 * tol["u_over_U"]
    assert mean.dev_u_over_U[9] < mean.dev_u_over_U[0]
    assert {"t_dagger", "y_over_Y", "phi", "nu", "u_over_U", "sqrtT_over_U"} <= set(res.profiles.columns)
    # the CLI (several runs need --out-dir), at the default tolerances: the phi tolerance is below one block's
    # noise in this box, so the runs do not settle and the notes say why
    assert main(["settling", *map(str, reps), "--block", "2", "--out-dir", str(tmp_path / "s")]) == 0
    out = capsys.readouterr().out
    assert "not settled" in out and "note: phi: one block's noise" in out
    for f in ("settling.csv", "settling_profiles.csv", "settling.json"):
        assert (tmp_path / "s" / f).stat().st_size > 100
    for f in ("settling_phi.png", "settling_curve.png"):
        assert (tmp_path / "s" / f).stat().st_size > 20000
    meta = json.loads((tmp_path / "s" / "settling.json").read_text())
    assert meta["criterion"]["tolerances"] == {"phi": 0.05, "u_over_U": 0.02, "sqrtT_over_U": 0.01, "nu": 0.01}
    assert meta["n_replicas"] == 2 and meta["noise_floor"]["phi"] > 0.05
    assert pd.read_csv(tmp_path / "s" / "settling.csv").replica.nunique() == 3


def test_a_run_too_short_for_a_late_part(tmp_path, capsys):
    short = run(CASE, "reference", "window", t_dagger=1.0, out=tmp_path / "short", n_periods=2, seed=4,
                knobs=FRAMES, progress=False)
    with pytest.raises(RunDirError, match="too short"):
        settling_analysis([short.path], block=1.0)
    assert main(["settling", str(short.path)]) == 2
    err = capsys.readouterr().err
    assert "too short" in err and "fix:" in err and len(err.strip().splitlines()) == 1
    assert not (short.path / "settling.json").exists()


def test_steady_profiles_tell_strong_residual_gravity_apart(windows, tmp_path, capsys):
    reps, heavy = windows
    cmp, summary, meta = compare_steady(reps[:1], [heavy], block=2.0)
    s = summary.set_index(["quantity", "species"])
    # 2 m/s^2 across the gap packs the bed towards the stationary wall: nu differs far beyond errors and tolerance
    assert meta["distinguishable"] and meta["material"]
    assert s.loc[("nu", "mixture"), "rms_z"] > 5 and s.loc[("nu", "mixture"), "exceeds_tolerance"]
    assert any("one run" in n for n in meta["notes"])
    # two replicas of the same flow: their steady mean velocity agrees within its tolerance
    _, same, _ = compare_steady(reps[:1], reps[1:], block=2.0)
    assert same.set_index(["quantity", "species"]).loc[("u_over_U", "mixture"), "rms_diff"] < 0.02
    assert main(["settling", str(reps[0]), "--compare-to", str(heavy), "--block", "2",
                 "--out-dir", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "nu[mixture]" in out and "verdict: the two sets differ beyond their errors" in out
    assert "(gravity: none;" in out and "(gravity: constant g = (0, -2, 0) m/s^2;" in out
    assert (tmp_path / "c" / "settling_compare.csv").exists()
