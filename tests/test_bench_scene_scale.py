"""Benchmarks of issue 9 "Scale" and "Model no more than a scene needs": the LIGGGHTS full-track rank timing
(granseg.bench.scale.track_rank_point, a real LIGGGHTS run of a few steps) and its screen parser."""
import pytest

from granseg.bench.scale import parse_loop_times, track_rank_point
from granseg.errors import GransegError

SCREEN = """Setting up run ...
Loop time of 0.0847538 on 2 procs for 50 steps with 46925 atoms
Pair  | 0.05 | 0.06 | 0.07 | 0.0 | 70.1
Loop time of 0.895209 on 2 procs for 500 steps with 46925 atoms
"""


def test_parse_loop_times_reads_every_run():
    assert parse_loop_times(SCREEN) == [(0.0847538, 2, 50, 46925), (0.895209, 2, 500, 46925)]
    assert parse_loop_times("no runs here") == []


@pytest.fixture(scope="module")
def track_setup():
    from granseg.cases import load_case
    from granseg.engines.hooke import hooke_parameters
    from granseg.geometry import track_scene
    from granseg.initial import make_initial_state
    case = load_case("test-II")
    scene = track_scene(case)
    return case, scene, make_initial_state(case, scene, seed=3), hooke_parameters(case, None)


@pytest.mark.liggghts
def test_track_rank_point_times_the_requested_steps(track_setup, tmp_path):
    case, scene, state, params = track_setup
    r = track_rank_point(case, scene, state, params, 1, tmp_path / "np1", warmup_steps=5, steps=20)
    assert r["steps"] == 20 and r["procs"] == 1 and r["n_grains"] == len(state.x)
    assert r["atoms"] > r["n_grains"]                       # the frozen chain spheres are atoms too
    assert r["loop_s"] > 0 and r["grain_steps_per_s"] == pytest.approx(r["n_grains"] * 20 / r["loop_s"])
    assert r["process_wall_s"] > r["loop_s"]
    # the deck's pitch run was cut, not the production deck itself
    deck = (tmp_path / "np1" / "input" / "track.in").read_text()
    bench = (tmp_path / "np1" / "input" / "bench_track.in").read_text()
    assert "run 5 post no\nrun 20 post no" in bench and "run 5 post no" not in deck


def test_track_rank_point_refuses_more_steps_than_a_pitch(track_setup, tmp_path):
    case, scene, state, params = track_setup
    with pytest.raises(GransegError, match="steps per pitch"):
        track_rank_point(case, scene, state, params, 1, tmp_path / "x", warmup_steps=5, steps=10 ** 7)


@pytest.mark.liggghts
def test_window_vs_track_compares_a_track_run_with_the_windows(tmp_path, capsys):
    """Smoke of `benchmarks/bench_scene.py --track`: a short, sparse LIGGGHTS track run against the window runs of
    the same case and span (LIGGGHTS with the track's contacts, the reference DEM on two seeds)."""
    import json

    import numpy as np

    from granseg.bench.scene import format_window_vs_track, window_vs_track, write_window_vs_track
    from granseg.cli import main
    from granseg.cases import load_case
    from granseg.geometry.chain import chain_loop
    from granseg.geometry import track_scene
    from granseg.initial import make_initial_state
    from granseg.runner import run
    case = load_case("test-II")
    scene = track_scene(case)
    loop = chain_loop(case, scene)
    state = make_initial_state(case, scene, seed=10007, nu=(0.05, 0.01))     # a sixth of Table 2's fractions
    t_dagger = 2 * loop.tau * case.U / case.cell.Y
    rd = run(case, "liggghts", "track", t_dagger=t_dagger, out=tmp_path / "track", state=state, progress=False,
             knobs={"overlap_fraction": 0.05, "steps_per_contact": 5, "vtk": False, "output_interval": loop.tau / 4})
    res = window_vs_track(rd.path, tmp_path / "work", n_periods=2, n_slices=4)
    assert res["contacts"]["overlap_fraction"] == 0.05 and res["t_from"] == pytest.approx(0.5 * t_dagger)
    runs = {r["run"]: r for r in res["runs"]}
    assert set(runs) == {"track", "window liggghts, track contacts", "window reference", "window reference seed2",
                         "window reference, track's local nu"}
    # the last window runs at the fractions the track has in its observation window
    assert runs["window reference, track's local nu"]["nubar_A"] == pytest.approx(runs["track"]["nubar_A"], rel=0.05)
    assert runs["track"]["scene"] == "track" and runs["track"]["n_spheres"] == state.n
    assert runs["window reference seed2"]["seed"] == 777 and runs["window reference"]["seed"] == 12345
    # the window LIGGGHTS run took the track's contacts; the reference runs are the default engine
    lig = next(v for v in res["metas"].values() if v["engine"] == "liggghts" and v["scene"] == "window")
    assert lig["knobs"]["overlap_fraction"] == 0.05 and lig["knobs"]["steps_per_contact"] == 5
    assert [r["comparison"] for r in res["rows"]][:2] == ["track vs window liggghts, track contacts",
                                                          "track vs window reference"]
    assert res["rows"][-1]["comparison"].startswith("track t+ ")
    assert all(np.isfinite(r["rms_z"]) and r["rms_z"] >= 0 for r in res["rows"])
    # the track's mean fractions in the observation window are the sparse state's, not the window's
    assert runs["track"]["nubar_A"] < 0.5 * runs["window reference"]["nubar_A"]
    csv, js, png = write_window_vs_track(res, tmp_path / "out")
    assert png.stat().st_size > 10_000 and len(csv.read_text().splitlines()) == 1 + len(res["rows"])
    assert set(json.loads(js.read_text())["profiles"]) == set(runs)
    assert "track vs window reference" in format_window_vs_track(res)
    # the command refuses a window run with one message naming the fix
    assert main(["bench", "track", str(tmp_path / "work" / f"p2_t{t_dagger:g}"), "--out", str(tmp_path / "x")]) == 2
    assert "pass a finished full-track run" in capsys.readouterr().err
