"""Run-directory analysis and the CLI (profiles, camera, development, compare) on run directories holding
synthetic frames of known content: a sheared Maxwellian gas in the window of Test II."""

import json

import numpy as np
import pandas as pd
import pytest

from granseg.analysis.compare import camera_vs_interior, compare_profiles, rms_vs_theory, summarize_comparison
from granseg.analysis.run import run_camera, run_development, run_profiles
from granseg.cases import load_case
from granseg.cli import main
from granseg.errors import GransegError, RunDirError
from granseg.geometry import track_scene, window_scene
from granseg.rundir import RunDir

CASE = load_case("test-II")
SIGMA = 0.05      # m/s, fluctuation velocity of the synthetic gas


def write_gas_run(path, n_frames=40, dt=None, status="complete", seed=0, n=300, drift=0.0, fresh=False):
    """Window run of spheres uniform in the gap (y in [d/2 + r, Y - d/2 - r]), u_x = 0.5 U y / Y plus Maxwellian
    noise, advanced ballistically between frames so that the camera can track them (dt defaults to 1/(2F)), or
    with fresh=True drawn anew every frame (independent frames)."""
    scene = window_scene(CASE)
    rng = np.random.default_rng(seed)
    dt = 0.5 / CASE.F if dt is None else dt
    run = RunDir.create(path, case=CASE, engine="synthetic", scene=scene, knobs={"sigma": SIGMA}, seed=seed,
                        t_dagger=n_frames * dt / CASE.time_scale)
    sp = (rng.uniform(size=n) < 0.5).astype(np.int8)
    r = np.where(sp == 0, CASE.species[0].radius, CASE.species[1].radius)
    lo, hi = CASE.cell.d / 2 + r, CASE.cell.Y - CASE.cell.d / 2 - r
    def draw():
        return np.c_[rng.uniform(0, scene.Lx, n), rng.uniform(lo, hi), rng.uniform(-CASE.cell.Z / 2 + r,
                                                                                 CASE.cell.Z / 2 - r)]
    x = draw()
    for k in range(n_frames):
        if fresh:
            x = draw()
        v = rng.normal(0, SIGMA, (n, 3))
        v[:, 0] += (0.5 + drift * k) * CASE.U * x[:, 1] / CASE.cell.Y
        run.write_frame(k * dt, x, v, np.zeros((n, 3)), sp, r, np.arange(n))
        x = x + 0.2 * v * dt      # small moves keep the distribution uniform and the camera tracking
        x[:, 0] %= scene.Lx
        x[:, 1] = np.clip(x[:, 1], lo, hi)
        x[:, 2] = np.clip(x[:, 2], -CASE.cell.Z / 2 + r, CASE.cell.Z / 2 - r)
    if status != "running":
        run.finish(status, "synthetic")
    return run


def test_profiles_of_a_run_and_cli_outputs(tmp_path, capsys):
    write_gas_run(tmp_path / "r")
    res = run_profiles(tmp_path / "r", n_slices=10)
    t = res.table
    assert len(t) == 30 and set(t.species) == {"A", "B", "mixture"}
    assert res.meta["n_frames_used"] == 20 and not res.meta["partial"]          # second half by default
    mix = t[(t.species == "mixture") & (t["count"] > 50)]
    assert np.allclose(mix.u_over_U, 0.5 * mix.y_over_Y, atol=0.03)
    assert np.allclose(mix.uy_rms_over_U, SIGMA / CASE.U, rtol=0.2)
    assert main(["profiles", str(tmp_path / "r"), "--slices", "10", "--from", "0"]) == 0
    out = capsys.readouterr().out
    assert "40 of 40 frames" in out
    df = pd.read_csv(tmp_path / "r" / "profiles.csv")
    assert {"phi", "phi_se", "sqrtT_over_U", "T_dagger_se", "y_over_Y"} <= set(df.columns)
    meta = json.loads((tmp_path / "r" / "profiles.json").read_text())
    assert meta["engine"] == "synthetic" and meta["n_slices"] == 10
    assert (tmp_path / "r" / "profiles.png").stat().st_size > 10000


def test_bad_run_directories_get_clear_messages(tmp_path, capsys):
    with pytest.raises(RunDirError, match="not a directory"):
        run_profiles(tmp_path / "missing")
    RunDir.create(tmp_path / "empty", case=CASE, engine="synthetic", scene=window_scene(CASE))
    with pytest.raises(RunDirError, match="no frames"):
        run_profiles(tmp_path / "empty")
    (tmp_path / "alien").mkdir()
    (tmp_path / "alien" / "record.json").write_text(json.dumps({"format": "other/9"}))
    with pytest.raises(RunDirError, match="format"):
        run_profiles(tmp_path / "alien")
    write_gas_run(tmp_path / "short", n_frames=6)
    with pytest.raises(RunDirError, match="averaging window starts at t-dagger = 50"):
        run_profiles(tmp_path / "short", t_from_dagger=50)
    with pytest.raises(RunDirError, match="ends .* before it starts"):
        run_profiles(tmp_path / "short", t_from_dagger=0.1, t_to_dagger=0.05)
    res = run_profiles(tmp_path / "short", t_from_dagger=0, t_to_dagger=0.05)
    assert res.meta["n_frames_used"] == 2 and res.meta["t_to_dagger"] <= 0.05    # frames every 1/(2F)
    assert main(["profiles", str(tmp_path / "short"), "--from", "50"]) == 2
    assert "fix:" in capsys.readouterr().err


def test_partial_run_is_analysed_and_says_so(tmp_path, capsys):
    write_gas_run(tmp_path / "p", n_frames=12, status="running")
    res = run_profiles(tmp_path / "p", n_slices=5)
    assert res.meta["partial"] and "partial run" in res.notes[0]
    assert main(["profiles", str(tmp_path / "p"), "--slices", "5"]) == 0
    assert "partial run (status 'running')" in capsys.readouterr().out


def test_camera_of_a_run_and_frame_rate_check(tmp_path, capsys):
    write_gas_run(tmp_path / "c", n_frames=60, n=1500)
    res = run_camera(tmp_path / "c")
    assert res.meta["frame_stride"] == 2 and res.meta["n_images"] == 15 and res.meta["lost"] == 0
    t = res.table
    seen = t[(t.species != "mixture") & (t["count"] > 20)]
    # the camera infers velocities from displacements over 1/F = 2 frames, each a step 0.2 v dt with an
    # independent v: rms velocity 0.2 sigma sqrt(2) dt / (2 dt) = 0.2 sigma / sqrt(2)
    expect = 0.2 * SIGMA / np.sqrt(2) / CASE.U
    assert seen.uy_rms_over_U.mean() == pytest.approx(expect, rel=0.1)
    assert np.allclose(seen.uy_rms_over_U, expect, rtol=0.35)
    assert np.allclose(seen.phi, 1.0, atol=0.5)
    # uniform mixture: the camera's phi matches the interior's (both 1); its velocities (0.2 v by construction)
    # do not, and the check says so
    cvi = camera_vs_interior(t, run_profiles(tmp_path / "c").table).set_index(["species", "quantity"])
    assert cvi.loc[("A", "phi"), "rms_diff"] < 0.3
    assert cvi.loc[("A", "uy_rms_over_U"), "rms_z"] > 5
    assert main(["camera", str(tmp_path / "c")]) == 0
    assert "camera vs interior" in capsys.readouterr().out
    assert (tmp_path / "c" / "camera.csv").exists() and (tmp_path / "c" / "camera_phi.png").exists()
    write_gas_run(tmp_path / "sparse", n_frames=10, dt=3.0 / CASE.F)
    with pytest.raises(RunDirError, match="frames must be written every 1/F"):
        run_camera(tmp_path / "sparse")


def test_compare_runs_of_one_flow_agree(tmp_path, capsys):
    # independent frames: a frozen configuration would differ between seeds by more than its time errors
    write_gas_run(tmp_path / "a", seed=1, fresh=True)
    write_gas_run(tmp_path / "b", seed=2, fresh=True)
    write_gas_run(tmp_path / "c", seed=3, drift=0.05, fresh=True)       # a different (accelerating) flow
    pa, pb, pc = (run_profiles(tmp_path / s, n_slices=8, t_from_dagger=0).table for s in "abc")
    same = summarize_comparison(compare_profiles(pa, pb))
    assert same[same.quantity.isin(["n", "nu", "uy_rms_over_U"])].agree.all()
    diff = summarize_comparison(compare_profiles(pa, pc))
    assert not diff[(diff.quantity == "u_over_U") & (diff.species == "mixture")].agree.iloc[0]
    with pytest.raises(GransegError, match="different slices"):
        compare_profiles(pa, run_profiles(tmp_path / "b", n_slices=5).table)
    fig = tmp_path / "cmp.png"
    assert main(["compare", str(tmp_path / "a"), str(tmp_path / "b"), "--slices", "8", "--out", str(fig)]) == 0
    rms = pd.read_csv(tmp_path / "cmp_rms.csv")
    assert {"run", "reference", "quantity", "rms_z"} <= set(rms.columns)
    assert fig.stat().st_size > 10000


def test_development_needs_a_track_run_and_measures_it(tmp_path):
    write_gas_run(tmp_path / "w", n_frames=4)
    with pytest.raises(RunDirError, match="full-track run"):
        run_development(tmp_path / "w")
    scene = track_scene(CASE)
    Rc, Y, L = scene.to_dict()["Rc"], CASE.cell.Y, CASE.cell.L
    run = RunDir.create(tmp_path / "t", case=CASE, engine="synthetic", scene=scene)
    rng = np.random.default_rng(0)
    n = 2000
    r = np.full(n, CASE.species[0].radius)
    for k in range(6):
        # spheres only in the lower straight, uniform: nu = n V_s / (L Y Z) there, 0 elsewhere; u_x = 0.5 U y_win / Y
        x = np.c_[rng.uniform(0, L, n), rng.uniform(-(Rc + Y), -Rc, n), rng.uniform(-0.02, 0.02, n)]
        v = np.zeros((n, 3))
        v[:, 0] = 0.5 * CASE.U * (x[:, 1] + Rc + Y) / Y
        run.write_frame(k * 1e-3, x, v, np.zeros((n, 3)), np.zeros(n, np.int8), r, np.arange(n))
    run.finish("complete")
    # profiles of a track run: the lower straight's x1..x2 mapped to window y (contracts.md)
    prof = run_profiles(tmp_path / "t", t_from_dagger=0, n_slices=5).table
    a = prof[prof.species == "A"]
    assert np.allclose(a.u_over_U, 0.5 * a.y_over_Y, atol=0.01)
    assert a["count"].sum() == pytest.approx(6 * n * (CASE.cell.x2 - CASE.cell.x1) / L, rel=0.2)
    res = run_development(tmp_path / "t", t_from_dagger=0, bin_width=0.05)
    t = res.table
    low = t[t.section == "lower straight"]
    nu_true = n * 4 / 3 * np.pi * r[0] ** 3 / (L * Y * CASE.cell.Z)
    assert np.allclose(low.nu, nu_true, rtol=0.15)
    assert (t[t.section != "lower straight"].nu == 0).all()


def test_rms_vs_theory_known_offset_and_compare_cli_with_theory(tmp_path):
    write_gas_run(tmp_path / "g", fresh=True)
    prof = run_profiles(tmp_path / "g", n_slices=10).table
    mix = prof[prof.species == "mixture"]
    # a "theory" equal to the run's profiles plus known offsets, on a finer grid inside (0.1, 0.9)
    y = np.linspace(0.1, 0.9, 81)
    th = pd.DataFrame({"y_over_Y": y,
                       "u_over_U": 0.5 * y + 0.02,                           # run: u/U = y/(2) -> offset -0.02
                       "sqrtT_over_U": np.interp(y, mix.y_over_Y, mix.sqrtT_over_U) - 0.01,
                       "phi_A": np.ones_like(y), "phi_B": np.ones_like(y)})
    r = rms_vs_theory(prof, th).set_index("quantity")
    assert r.loc["u_over_U", "n_points"] == 8                               # slices centred 0.15 .. 0.85
    assert r.loc["u_over_U", "rms_diff"] == pytest.approx(0.02, abs=0.01)
    assert r.loc["sqrtT_over_U", "rms_diff"] == pytest.approx(0.01, rel=0.05)
    # the CLI with the real kinetic-theory solver at the run's volume fractions
    fig = tmp_path / "th.png"
    assert main(["compare", str(tmp_path / "g"), "--theory", "--slices", "10", "--out", str(fig)]) == 0
    rms = pd.read_csv(tmp_path / "th_rms.csv")
    assert list(rms.quantity) == ["u_over_U", "sqrtT_over_U", "phi_A", "phi_B"]
    assert (rms.reference == "theory").all() and np.isfinite(rms.rms_diff).all()
    assert main(["compare", str(tmp_path / "g"), "--theory", "--theory-option", "wall_form=cubic",
                 "--out", str(fig)]) == 2
