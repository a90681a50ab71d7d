"""Full race track in LIGGGHTS: the chain moving round the closed loop (wrapper/engines/liggghts_track.py).

Pure checks of the loop bookkeeping and the rendered deck, and short real LIGGGHTS runs of both chain designs in
which the dumped rod positions must advance by U t along the exact path (straights and curves) and no grain is lost.
The runs use a sparse bed and a coarse step (steps_per_contact = 5) so that each takes seconds; the geometry, the
renewal every pitch and the movers are exactly those of production decks.
"""
import math
import re

import numpy as np
import pytest

from granseg.cases import load_case
from granseg.engines.hooke import hooke_parameters
from granseg.errors import GransegError
from granseg.geometry import track_scene
from granseg.engines import get_engine, liggghts_track as lt
from granseg.engines.liggghts_io import read_dump
from granseg.geometry.chain import base_reachable, chain_loop, sphere_column_ridge


@pytest.fixture(scope="module")
def case():
    return load_case("test-II")


@pytest.fixture(scope="module")
def scene(case):
    return track_scene(case)


@pytest.fixture(scope="module")
def loop(case, scene):
    return chain_loop(case, scene)


# ---------------------------------------------------------------- bookkeeping (no engine)
def test_loop_is_whole_number_of_pitches(case, loop):
    assert loop.n_rods * loop.pitch == pytest.approx(2 * loop.L + 2 * math.pi * loop.Rc, rel=1e-12)
    # the geometric change needed: Rc differs from the nominal 62 mm by less than half a pitch / (2 pi)
    assert abs(loop.Rc - case.cell.R_inner) <= 0.5 * loop.pitch / (2 * math.pi) + 1e-12
    n, dt = lt.pitch_steps(loop.tau, 2.9e-7)
    assert n * dt == pytest.approx(loop.tau, rel=1e-14) and dt <= 2.9e-7 and n % 20 == 0
    assert n - 20 < loop.tau / 2.9e-7 <= n


def test_every_slot_driven_by_exactly_one_section(loop):
    ranges = loop.slot_ranges()
    slots = np.concatenate([(lo + np.arange(n)) % loop.n_rods for lo, n in ranges])
    assert np.array_equal(np.sort(slots), np.arange(loop.n_rods))
    assert ranges[:, 1].sum() == loop.n_rods


def test_section_movers_track_path_except_junction_rods(loop):
    bound = (0.5 * loop.pitch) ** 2 / (2 * loop.Rc)      # largest excursion of a junction rod [m]
    for t in loop.tau * np.array([0.0, 0.25, 0.5, 0.999, 1.0, 7.3, 100.0]):
        err = np.linalg.norm(loop.driven_positions(t) - loop.positions(t), axis=1)
        assert err.max() <= 1.02 * bound
        assert (err > 1e-9).sum() <= 4                   # one junction rod per section boundary
    # after a whole number of pitches the renewed configuration is exact
    t3 = 3 * loop.tau
    t3b = t3 + 1e-6 * loop.tau
    assert np.allclose(loop.driven_positions(t3b), loop.positions(t3b), atol=1e-9)


def test_sphere_column_ridge_matches_measured_values():
    # engine_facts.md: spacing d/2, d/4, d/8 -> ridge 102, 25, 6 um and normal tilt 0.27, 0.13, 0.065 (r = 1.6 mm)
    d, r = 3.2e-3, 1.6e-3
    for f, h, tilt in ((0.5, 102e-6, 0.25), (0.25, 25e-6, 0.125), (0.125, 6.3e-6, 0.0625)):
        hh, tt = sphere_column_ridge(d, f * d, r)
        assert hh == pytest.approx(h, rel=0.03) and tt == pytest.approx(tilt, rel=0.05)


def test_base_reachable_rule():
    assert not base_reachable(3.2e-3, 0.0, 1.59e-3)
    assert not base_reachable(3.2e-3, 1.6e-3, 1.59e-3)    # the widest spacing of the paper
    assert base_reachable(3.2e-3, 3.2e-3, 1.59e-3)


@pytest.mark.parametrize("knob,value", [("chain", "links"), ("sphere_spacing", 0.9), ("sphere_spacing", 0),
                                        ("residual_accel", "0 1"), ("mesh_n_arc", 1), ("lost", "maybe")])
def test_bad_knobs_name_the_setting(knob, value):
    with pytest.raises(GransegError, match=knob):
        lt.resolve_track_knobs({knob: value})


# ---------------------------------------------------------------- rendering
def _small_state(case, scene):
    from granseg.initial import make_initial_state
    return make_initial_state(case, scene, seed=10007, nu=(0.004, 0.001))


@pytest.fixture(scope="module")
def small_state(case, scene):
    return _small_state(case, scene)


def test_rendered_deck_has_contacts_pitch_and_chain(case, scene, loop, small_state, tmp_path):
    params = hooke_parameters(case)
    deck = lt.render_track_deck(case, scene, small_state, params, {"duration_s": 2.5 * loop.tau}, tmp_path / "input")
    text = deck.read_text()
    info = lt.track_deck_info(tmp_path / "input")
    assert info["chain"] == "spheres" and info["n_cycles"] == 3
    assert info["steps_per_pitch"] * info["dt"] == pytest.approx(loop.tau, rel=1e-12)
    assert f"run {info['steps_per_pitch']} post no" in text
    assert f"kn peratomtypepair 6 {params.matrix_string('kn')}" in text
    assert f"gammat peratomtypepair 6 {params.matrix_string('gammat')}" in text
    assert "neigh_modify delay 0 exclude type 4 4" in text
    assert text.count("move linear") == 2 and text.count("move rotate") == 2
    period = float(re.search(r"move rotate 0 0 0 0 0 1 (\S+)", text).group(1))
    assert period == pytest.approx(2 * math.pi * loop.Rc / case.U, rel=1e-12)
    assert "fix grav" not in text                        # zero gravity by default
    # data file: grains then n_rods columns of frozen spheres of diameter d and huge density
    data = (tmp_path / "input" / "track.data").read_text()
    n_atoms = int(re.search(r"(\d+) atoms", data).group(1))
    assert n_atoms == small_state.n + info["n_chain_atoms"] == small_state.n + loop.n_rods * info["spheres_per_rod"]
    g = lt.render_track_deck(case, scene, small_state, params,
                             {"duration_s": loop.tau, "residual_accel": "0 0.1 0", "chain": "sections"},
                             tmp_path / "sec").read_text()
    assert "fix grav grains gravity 0.1 vector 0 1 0" in g
    assert g.count("move/mesh mesh m_chain") == 4 and "neigh_modify delay 0\n" in g
    st = lt.render_track_deck(case, scene, small_state, params, {"duration_s": loop.tau, "chain": "static"},
                              tmp_path / "static").read_text()
    assert "fix mv" not in st and "move/mesh" not in st and "meshes m_stationary chainmesh" in st


def test_render_rejects_window_scene(case, small_state, tmp_path):
    from granseg.geometry import window_scene
    with pytest.raises(GransegError, match="track scene"):
        lt.render_track_deck(case, window_scene(case), small_state, None, {}, tmp_path)


# ---------------------------------------------------------------- real LIGGGHTS runs
def _run(case, scene, state, knobs, out):
    from granseg.engines.liggghts_io import run_liggghts
    deck = lt.render_track_deck(case, scene, state, None, knobs, out / "input")
    run_liggghts(deck, out / "input", out / "screen.txt", out / "log.lammps")
    return lt.track_deck_info(out / "input")


def _check_no_grain_lost(info, n):
    from pathlib import Path
    dumps = sorted(Path(info["dump_dir"]).glob("grains_*.dump"), key=lambda p: int(re.findall(r"\d+", p.name)[-1]))
    step, cols = read_dump(dumps[-1])
    assert step == info["steps_per_pitch"] * info["n_cycles"]
    assert np.array_equal(cols["id"].astype(int), np.arange(1, n + 1))


@pytest.mark.liggghts
def test_sphere_chain_moves_along_straights_and_curves(case, scene, loop, small_state, tmp_path):
    knobs = {"chain": "spheres", "duration_s": 2 * loop.tau, "steps_per_contact": 5, "vtk": False,
             "output_interval": loop.tau, "chain_dump_interval": 0.25 * loop.tau}
    info = _run(case, scene, small_state, knobs, tmp_path)
    snaps = lt.chain_snapshots(tmp_path / "input")
    assert len(snaps) == 9
    bound = (0.5 * loop.pitch) ** 2 / (2 * loop.Rc)
    s0 = loop.s0()
    for t, xy in snaps:
        err = lt.rod_deviation(loop, xy, t)
        assert np.isfinite(err).all()
        assert err.max() < bound + 1e-6                       # junction rods only, <= (p/2)^2 / (2 Rc)
        assert (err > 1e-6).sum() <= 4
        # the dumped rods are where the section movers put them (sub-micrometre)
        assert np.abs(xy - loop.driven_positions(t)).max() < 1e-6
    t, xy = snaps[-1]
    assert t == pytest.approx(2 * loop.tau, rel=1e-9)
    sec0 = loop.section_of(s0)
    # lower straight: advanced by U t along +x; upper straight: along -x; curves: rotated by U t / Rc
    xy0 = loop.xy(s0)
    low = (sec0 == 0) & (loop.section_of(s0 + case.U * t) == 0)
    assert np.allclose(xy[low, 0] - xy0[low, 0], case.U * t, atol=1e-6)
    up = (sec0 == 2) & (loop.section_of(s0 + case.U * t) == 2)
    assert np.allclose(xy[up, 0] - xy0[up, 0], -case.U * t, atol=1e-6)
    for j, cx in ((1, loop.L), (3, 0.0)):
        arc = (sec0 == j) & (loop.section_of(s0 + case.U * t) == j)
        a0 = np.arctan2(xy0[arc, 1], xy0[arc, 0] - cx)
        a1 = np.arctan2(xy[arc, 1], xy[arc, 0] - cx)
        assert np.allclose(np.mod(a1 - a0, 2 * np.pi), case.U * t / loop.Rc, atol=1e-5)
        assert np.allclose(np.hypot(xy[arc, 0] - cx, xy[arc, 1]), loop.Rc, atol=1e-6)
    _check_no_grain_lost(info, small_state.n)


@pytest.mark.liggghts
def test_section_meshes_move_along_the_loop(case, scene, loop, small_state, tmp_path):
    knobs = {"chain": "sections", "duration_s": 2 * loop.tau, "steps_per_contact": 5, "vtk": False,
             "output_interval": loop.tau, "chain_dump_interval": 0.5 * loop.tau}
    info = _run(case, scene, small_state, knobs, tmp_path)
    snaps = lt.chain_snapshots(tmp_path / "input")
    assert [round(t / loop.tau, 3) for t, _ in snaps] == [0.0, 0.5, 1.0, 1.5, 2.0]
    tri_per_rod = 2 * 8
    for t, tri in snaps:
        assert len(tri) == loop.n_rods * tri_per_rod
        err = lt.mesh_deviation(scene, tri, t)
        # every triangle but those of the (<= 4) junction rods sits on the exact chain at time t
        assert (err > 2e-6).sum() <= 4 * tri_per_rod
        assert err.max() < 80e-6
    _check_no_grain_lost(info, small_state.n)


@pytest.mark.liggghts
def test_track_run_through_the_runner(case, scene, loop, small_state, tmp_path):
    """`granseg run --engine liggghts --scene track` path: adapter -> render_track_deck -> frames in the run dir."""
    from granseg.runner import run
    t_dagger = 2 * loop.tau * case.U / case.cell.Y
    rd = run(case, "liggghts", "track", t_dagger=t_dagger, out=tmp_path / "run", state=small_state, progress=False,
             knobs={"steps_per_contact": 5, "vtk": False, "output_interval": loop.tau})
    assert rd.record["status"] == "complete"
    assert rd.n_frames == 3 and np.allclose(rd.times, [0.0, loop.tau, 2 * loop.tau], rtol=1e-9)
    f = rd.frame(rd.n_frames - 1)
    assert len(f.x) == small_state.n and set(np.unique(f.species)) <= {0, 1}
    # grains stay in the channel between the chain loop and the stationary loop
    from granseg.geometry.loop import spine_distance
    rho, _ = spine_distance(f.x[:, :2], scene.L)
    assert rho.min() > loop.Rc and rho.max() < loop.Rc + scene.Y
    assert get_engine("liggghts").input_of(rd).track["chain"] == "spheres"


def _grains_in_valleys(case, loop, heights=2.85e-3):
    """Three grains of species A at rest, each in a valley between two chain rods (the lower straight, the curve
    about (L, 0), the upper straight), clear of the rods by ~0.07 mm: the moving rods must hit and carry them."""
    from granseg.initial import State
    r = case.species[0].radius
    reach = 0.5 * case.cell.d + r
    rods = loop.positions(0.0)
    pts, dirs = [], []
    for s_valley in (60 * loop.pitch, loop.bounds[1] + 0.5 * math.pi * loop.Rc, loop.bounds[2] + 60 * loop.pitch):
        s_valley = loop.pitch * round(s_valley / loop.pitch)          # rods sit at (k + 1/2) p: valleys at k p
        base = loop.xy(np.array([s_valley]))[0]
        nrm = loop.outward(np.array([s_valley]))[0]
        h = heights
        while np.linalg.norm(rods - (base + h * nrm), axis=1).min() < reach + 5e-5:
            h += 1e-5
        pts.append([*(base + h * nrm), 0.0])
        dirs.append([-nrm[1], nrm[0]])                                 # direction of motion (counter-clockwise)
    n = len(pts)
    state = State(x=np.array(pts), v=np.zeros((n, 3)), omega=np.zeros((n, 3)), species=np.zeros(n, np.int8),
                  radius=np.full(n, r), id=np.arange(1, n + 1))
    return state, np.array(dirs)


@pytest.mark.liggghts
@pytest.mark.parametrize("design", ["spheres", "sections"])
def test_moving_rods_carry_grains_along_the_loop(case, scene, loop, design, tmp_path):
    state, dirs = _grains_in_valleys(case, loop)
    knobs = {"chain": design, "duration_s": 2 * loop.tau, "steps_per_contact": 5, "vtk": False,
             "output_interval": 2 * loop.tau}
    info = _run(case, scene, state, knobs, tmp_path)
    from pathlib import Path
    last = max(Path(info["dump_dir"]).glob("grains_*.dump"), key=lambda p: int(re.findall(r"\d+", p.name)[-1]))
    step, cols = read_dump(last)
    assert step == 2 * info["steps_per_pitch"] and len(cols["id"]) == 3
    v = np.column_stack([cols["vx"], cols["vy"]])
    along = np.sum(v * dirs, axis=1)
    # each grain was struck by the rod behind it and now moves with the chain (straight, curve, straight)
    assert (along > 0.2 * case.U).all(), along / case.U


@pytest.mark.liggghts
def test_track_run_continues_from_its_restart_file(case, scene, loop, small_state, tmp_path):
    knobs = {"chain": "spheres", "duration_s": loop.tau, "steps_per_contact": 5, "vtk": False,
             "output_interval": loop.tau, "chain_dump_interval": 0.5 * loop.tau}
    info = _run(case, scene, small_state, knobs, tmp_path / "a")
    from pathlib import Path
    rst = Path(info["dump_dir"]) / f"track_{info['steps_per_pitch']}.restart"
    assert rst.is_file()
    knobs2 = dict(knobs, duration_s=2.5 * loop.tau, restart_from=str(rst), dump_dir=info["dump_dir"])
    info2 = _run(case, scene, small_state, knobs2, tmp_path / "a2")
    assert info2["start_cycle"] == 1 and info2["n_cycles"] == 2
    snaps = lt.chain_snapshots(tmp_path / "a2" / "input")
    assert [round(t / loop.tau, 3) for t, _ in snaps] == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    for t, xy in snaps:
        # the continuation re-writes the dump of its first step after renewing the chain: exact positions there
        ref = loop.positions(t) if round(t / loop.tau, 6) == 1.0 else loop.driven_positions(t)
        assert np.abs(xy - ref).max() < 1e-6
    _check_no_grain_lost(dict(info2, n_cycles=3), small_state.n)
    with pytest.raises(GransegError, match="longer duration"):
        lt.render_track_deck(case, scene, small_state, None, dict(knobs2, duration_s=0.5 * loop.tau), tmp_path / "x")


@pytest.mark.liggghts
def test_granseg_extend_continues_a_track_run_at_its_pitch_cycle(case, scene, loop, small_state, tmp_path):
    """`granseg extend RUN --duration T` on a track run: continues from the run's last restart file (end of pitch
    1) to 3 pitches, the chain resuming at cycle 1 (rods where the movers put them at the absolute times), grains
    continuing from where they stopped, frames appended."""
    from pathlib import Path
    from granseg.cli import main
    from granseg.rundir import RunDir
    from granseg.runner import run
    t1 = loop.tau * case.U / case.cell.Y                    # one pitch time in t-dagger
    rd = run(case, "liggghts", "track", t_dagger=t1, out=tmp_path / "run", state=small_state, progress=False,
             knobs={"steps_per_contact": 5, "vtk": True, "vtk_every_frames": 1, "output_interval": loop.tau,
                    "chain_dump_interval": 0.5 * loop.tau})
    assert rd.n_frames == 2
    x_stop = rd.frame(1).x
    assert main(["extend", str(rd.path), "--duration", str(2.5 * t1)]) == 0
    rd = RunDir.open(rd.path)
    assert rd.record["status"] == "complete" and rd.record["t_dagger"] == pytest.approx(2.5 * t1)
    info = get_engine("liggghts").input_of(rd)
    spp = info.track["steps_per_pitch"]
    assert info.track["start_cycle"] == 1 and info.track["n_cycles"] == 2
    assert info.start_step == spp and info.end_step == 3 * spp and rd.record["stats"]["steps"] == 3 * spp
    assert np.allclose(rd.times, loop.tau * np.arange(4), rtol=1e-9)
    # chain phase: every dumped rod of both runs (one dump folder) is where the movers put it at its absolute time
    snaps = lt.chain_snapshots(Path(info.workdir))
    assert [round(t / loop.tau, 3) for t, _ in snaps] == [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    for t, xy in snaps:
        ref = loop.positions(t) if round(t / loop.tau, 6) == 1.0 else loop.driven_positions(t)
        assert np.abs(xy - ref).max() < 1e-6, t
    # the continuation starts from the grains as the first run left them (its dump at step spp re-writes them)
    dump = next(p for p in Path(info.dump_dir).glob("grains_*.dump") if read_dump(p)[0] == spp)
    _, cols = read_dump(dump)
    assert np.allclose(np.column_stack([cols["x"], cols["y"], cols["z"]]), x_stop, rtol=0, atol=1e-9)
    f = rd.frame(rd.n_frames - 1)
    assert len(f.x) == small_state.n and np.array_equal(np.sort(f.id), np.arange(small_state.n))
    # one VTK file per frame, named by frame (the continuation's re-written first snapshot is not duplicated)
    assert sorted(p.name for p in rd.vtk_dir.glob("*.vtu")) == [f"particles_{i:06d}.vtu" for i in range(4)]
    # asking for a duration the run already covers is refused with the fix
    assert main(["extend", str(rd.path), "--duration", str(2 * t1)]) == 2
