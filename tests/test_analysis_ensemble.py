"""Ensembles in the analysis: replicas combined with between-replica errors (synthetic results of known spread,
synthetic gas ensembles whose block errors are honest or not), an engine ensemble read by `granseg profiles`, and
convergence stopping (--until-error) on tiny reference-DEM ensembles."""

import json

import numpy as np
import pandas as pd
import pytest

from granseg.analysis.ensemble import combine_replicas, ensemble_steadiness, error_calibration
from granseg.analysis.run import AnalysisResult, open_run, run_camera, run_profiles
from granseg.bench.accuracy import Point, accuracy_sweep
from granseg.cases import load_case
from granseg.cli import main
from granseg.convergence import parse_until_error, until_error
from granseg.ensemble import Ensemble, run_ensemble
from granseg.errors import GransegError
from granseg.geometry import window_scene
from granseg.workflow import RunSpec, run_workflow

from test_analysis_run import write_gas_run

CASE = load_case("test-II")
FRAMES = {"output_dtdagger": 0.1}     # 20 frames in t-dagger 2: enough for the halves of the steadiness check


def _result(values, ses, counts, run):
    n = len(values)
    t = pd.DataFrame({"slice": np.arange(n) % (n // 2), "species": ["A"] * (n // 2) + ["B"] * (n // 2),
                      "count": counts, "nu": values, "nu_se": ses, "y": np.arange(n, dtype=float)})
    return AnalysisResult(t, pd.DataFrame(), {"run": run, "nubar_A": 0.1, "nubar_B": 0.2, "notes": [],
                                              "n_frames_used": 10, "error": "block"})


def test_combine_replicas_known_spread():
    rng = np.random.default_rng(3)
    vals = rng.normal(1.0, 0.1, (5, 6))
    vals[2, 0] = np.nan                                 # a point one replica did not sample
    ses = np.full((5, 6), 0.02)
    res = combine_replicas([_result(v, s, np.full(6, 7), f"r{i}") for i, (v, s) in enumerate(zip(vals, ses))])
    t = res.table
    assert list(t.columns) == ["slice", "species", "count", "nu", "nu_se", "nu_se_block", "y"]
    np.testing.assert_allclose(t.nu[1:], vals[:, 1:].mean(0))
    np.testing.assert_allclose(t.nu_se[1:], vals[:, 1:].std(0, ddof=1) / np.sqrt(5))
    np.testing.assert_allclose(t.nu_se_block[1:], np.sqrt(5 * 0.02 ** 2) / 5)
    finite = vals[[0, 1, 3, 4], 0]                      # the NaN replica is left out of that point only
    assert t.nu[0] == pytest.approx(finite.mean()) and t.nu_se[0] == pytest.approx(finite.std(ddof=1) / 2)
    assert (t["count"] == 35).all() and t.y.tolist() == list(range(6))
    m = res.meta
    assert m["error"] == "replica" and m["n_replicas"] == 5 and m["replicas"] == [f"r{i}" for i in range(5)]
    cal = error_calibration(t)
    a = cal[cal.species == "A"].iloc[0]
    sel = t.species == "A"
    assert a.block_over_replica == pytest.approx(np.sqrt(np.mean(t.nu_se_block[sel] ** 2))
                                                 / np.sqrt(np.mean(t.nu_se[sel] ** 2)))
    assert m["error_calibration"] == cal.to_dict(orient="records")
    one = combine_replicas([_result(vals[0], ses[0], np.full(6, 7), "r0")])
    assert one.meta["error"] == "block" and one.table.nu_se.isna().all()
    with pytest.raises(GransegError, match="shape"):
        combine_replicas([_result(vals[0], ses[0], np.full(6, 7), "a"),
                          _result(vals[0][:4], ses[0][:4], np.full(4, 7), "b")])


def _gas_ensemble(path, n, fresh, n_frames=40):
    ens = Ensemble.create(path, case=CASE, engine="synthetic", scene=window_scene(CASE), n_replicas=n, base_seed=7,
                          t_dagger=1.0)
    for i, p in enumerate(ens.replica_paths):
        write_gas_run(p, n_frames=n_frames, seed=100 + i, fresh=fresh)
    return ens


def test_block_errors_calibrated_against_replicas(tmp_path):
    # independent frames: the block errors of the velocity spread are honest, block/replica ~ 1 (not those of
    # nu: each replica's species composition is drawn once, a scatter between replicas no block of one run sees)
    fresh = _gas_ensemble(tmp_path / "fresh", 8, fresh=True)
    res = run_profiles(fresh.path, n_slices=6)
    assert res.meta["error"] == "replica" and res.meta["n_replicas"] == 8 and res.run == str(fresh.path)
    cal = error_calibration(res.table).set_index(["quantity", "species"])
    assert 0.7 < cal.loc[("uy_rms_over_U", "mixture"), "block_over_replica"] < 1.4
    assert cal.loc[("nu", "A"), "block_over_replica"] < 0.8
    assert len(res.steadiness) and res.steadiness.steady.all()
    # frames that barely move: the blocks are not independent, the block errors understate the scatter
    slow = _gas_ensemble(tmp_path / "slow", 8, fresh=False)
    cal = error_calibration(run_profiles(slow.path, n_slices=6).table).set_index(["quantity", "species"])
    assert cal.loc[("nu", "A"), "block_over_replica"] < 0.05
    st = ensemble_steadiness(slow.path, n_slices=6)
    assert set(st.columns) == {"quantity", "species", "max_abs_z", "rms_z", "n_points", "steady"}
    ens, notes = open_run(slow.path)
    assert isinstance(ens, Ensemble) and not notes


def test_unfinished_ensembles_are_analysed_and_say_so(tmp_path):
    ens = Ensemble.create(tmp_path / "e", case=CASE, engine="synthetic", scene=window_scene(CASE), n_replicas=4,
                          base_seed=1, t_dagger=1.0)
    with pytest.raises(GransegError, match="no replica holds frames"):
        run_profiles(ens.path, n_slices=4)
    write_gas_run(ens.replica_paths[0], n_frames=12, seed=1, status="running")
    res = run_profiles(ens.path, n_slices=4)
    assert res.partial and res.meta["error"] == "block" and any("partial ensemble" in n for n in res.notes)
    for i in (1, 2):
        write_gas_run(ens.replica_paths[i], n_frames=12, seed=1 + i)
    res = run_profiles(ens.path, n_slices=4)
    assert res.meta["n_replicas"] == 2 and res.meta["error"] == "replica" and res.partial
    assert any("2 complete replicas" in n for n in res.notes)


def test_camera_of_an_ensemble_says_which_error(tmp_path, capsys):
    ens = _gas_ensemble(tmp_path / "cam", 3, fresh=False, n_frames=24)
    res = run_camera(ens.path, n_strips=5)
    assert res.meta["error"] == "replica" and {"phi_se_block", "ux_rms_over_U_se_block"} <= set(res.table.columns)
    assert main(["camera", str(ens.path), "--strips", "5", "--out-dir", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "errors: between 3 replicas" in out and "calibration, block / replica error" in out


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """Four replicas of short reference-DEM runs of the Test II window (2 rod periods, t-dagger 2)."""
    out = tmp_path_factory.mktemp("ens") / "tiny"
    ens = run_ensemble(CASE, "reference", 4, "window", 2.0, out, n_periods=2, seed=5, progress=False, knobs=FRAMES)
    assert ens.is_complete, ens.describe_status()
    return ens


def test_profiles_cli_reads_an_ensemble_with_replica_errors(tiny, tmp_path, capsys):
    out = tmp_path / "prof"
    assert main(["profiles", str(tiny.path), "--slices", "8", "--out-dir", str(out)]) == 0
    text = capsys.readouterr().out
    assert "(4 replicas)" in text and "errors: between 4 replicas" in text
    assert "calibration, block / replica error" in text
    df = pd.read_csv(out / "profiles.csv")
    assert {"phi_se", "phi_se_block", "nu_se_block"} <= set(df.columns)
    per = [run_profiles(p, n_slices=8).table for p in tiny.replica_paths]
    nu = np.stack([t.nu.to_numpy() for t in per])
    np.testing.assert_allclose(df.nu, nu.mean(0), rtol=1e-6)
    np.testing.assert_allclose(df.nu_se, nu.std(0, ddof=1) / 2, rtol=1e-5, atol=1e-12)
    meta = json.loads((out / "profiles.json").read_text())
    assert meta["error"] == "replica" and len(meta["replicas"]) == 4 and meta["error_calibration"]


def test_workflow_and_compare_take_ensembles(tiny, tmp_path, capsys):
    # the same inputs as the fixture: the ensemble is resumed and its replicas reused, not rerun
    spec = RunSpec(CASE, "reference", "window", 2.0, tiny.path, FRAMES, 5, 2, replicas=4)
    wf = run_workflow({"ens": spec, "one": tiny.replica_paths[0]}, n_slices=8, compare="first")
    assert isinstance(wf.runs["ens"], Ensemble) and wf.profiles["ens"].meta["error"] == "replica"
    assert wf.profiles["one"].meta["error"] == "block" and len(wf.rms_table())
    fig = tmp_path / "cmp.png"
    assert main(["compare", str(tiny.path), str(tiny.replica_paths[1]), "--slices", "8", "--out", str(fig)]) == 0
    out = capsys.readouterr().out
    assert "errors: between 4 replicas" in out and "errors: block (time) of one run" in out
    assert fig.stat().st_size > 10_000


def test_accuracy_reference_and_noise_floor_as_ensembles(tmp_path):
    pts = [Point("reference", {"overlap_tolerance": 0.05})]
    df = accuracy_sweep(CASE, tmp_path, pts, t_dagger=0.6, t_from=0.2, n_slices=6, impacts=False, replicas=2)
    assert list(df.kind) == ["reference", "noise", "point"]
    assert list(df.error) == ["replica", "replica", "block"] and list(df.n_replicas) == [2, 2, 1]
    assert np.isfinite(df.rmsz).all() and (df.wall_s_per_tdagger > 0).all()
    assert (tmp_path / "reference-x2" / "ensemble.json").is_file()


def test_parse_until_error():
    assert parse_until_error("phi=0.05") == ("phi", 0.05)
    assert parse_until_error(" u_over_U = 0.01") == ("u_over_U", 0.01)
    for bad, word in (("phi", "QUANTITY=X"), ("psi=0.1", "unknown quantity"), ("phi=abc", "not a number"),
                      ("phi=-1", "positive"), ("phi=nan", "positive")):
        with pytest.raises(GransegError, match=word) as exc:
            parse_until_error(bad)
        assert "--until-error" in str(exc.value) and "fix" in str(exc.value)


def test_until_error_hits_the_time_limit_and_says_so(tiny):
    conv = until_error(tiny, "nu", 1e-6, max_t_dagger=2.6, progress=False, n_slices=8)
    assert not conv.converged and "time limit" in conv.reason
    assert conv.t_dagger == pytest.approx(2.6, rel=0.02)
    assert [r["action"] for r in conv.rounds] == ["extend to 2.6", "time limit"]
    assert conv.rounds[1]["max_error"] < conv.rounds[0]["max_error"] * 1.5
    hist = [h for h in Ensemble.open(tiny.path).record["history"] if h["event"] == "until-error"]
    assert len(hist) == 2


def test_until_error_converges(tmp_path):
    ens = run_ensemble(CASE, "reference", 4, "window", 2.0, tmp_path / "conv", n_periods=2, seed=9, progress=False,
                       knobs=FRAMES)
    from granseg.analysis.ensemble import ensemble_profiles
    e0 = np.nanmax(ensemble_profiles(ens.path, n_slices=8).table.query("species != 'mixture'").u_over_U_se)
    conv = until_error(ens, "u_over_U", 0.7 * e0, max_t_dagger=8.0, progress=False, n_slices=8)   # needs longer runs
    assert conv.converged, conv.reason
    assert conv.rounds[0]["action"].startswith("extend to") and conv.t_dagger > 2.5
    assert conv.max_error <= 0.7 * e0 and conv.rounds[-1]["action"] == "converged" and conv.rounds[-1]["steady"]
    assert all(rd.status == "complete" for rd in Ensemble.open(ens.path).replicas())


def test_until_error_refuses_small_ensembles(tmp_path):
    ens = _gas_ensemble(tmp_path / "three", 3, fresh=True, n_frames=8)
    with pytest.raises(GransegError, match="at least 4 replicas"):
        until_error(ens, "phi", 0.05)


@pytest.mark.liggghts
def test_crosscheck_with_replicas_compares_replica_errors(tmp_path):
    from granseg.crosscheck import crosscheck
    knobs = {e: {"output_dtdagger": 0.05} for e in ("reference", "liggghts")}
    res = crosscheck(CASE, ["reference", "liggghts"], 0.3, tmp_path / "cc", knobs=knobs, n_periods=2, n_slices=6,
                     progress=False, replicas=2)
    assert not res.failures and set(res.runs) == {"reference", "liggghts"}
    assert all(isinstance(r, Ensemble) for r in res.runs.values())
    assert Ensemble.open(tmp_path / "cc" / "liggghts-x2").seeds == Ensemble.open(tmp_path / "cc" / "reference-x2").seeds
    assert all(p.meta["error"] == "replica" for p in res.profiles.values())
    assert "z-scores use errors: between 2 replicas" in res.verdict and len(res.summary)
