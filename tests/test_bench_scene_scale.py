"""Benchmarks of issue 9 "Scale" and "Model no more than a scene needs": the LIGGGHTS full-track rank timing
(wrapper.bench.scale.track_rank_point, a real LIGGGHTS run of a few steps) and its screen parser."""
import pytest

from wrapper.bench.scale import parse_loop_times, track_rank_point
from wrapper.errors import GransegError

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
    from wrapper.cases import load_case
    from wrapper.contact import hooke_parameters
    from wrapper.geometry import track_scene
    from wrapper.initial import make_initial_state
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
