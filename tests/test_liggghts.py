"""LIGGGHTS adapter: rendered decks carry the computed numbers; a short real window run drives the bed; runs can be
continued from a restart; failures give clear errors."""
import dataclasses
import re

import numpy as np
import pytest

from granseg.cases import load_case
from granseg.engines.hooke import hooke_parameters
from granseg.engines import get_engine
from granseg.engines.liggghts_io import diagnose_output, mpi_command, processors_grid, read_dump, run_liggghts
from granseg.errors import EngineError, EngineNotFound, GransegError


@pytest.fixture(scope="module")
def case():
    return load_case("test-II")


def _matrix_line(text, name):
    m = re.search(rf"^fix \S+ all property/global {name} peratomtypepair (\d+) (.*)$", text, re.M)
    assert m, f"no {name} matrix in the deck"
    return int(m.group(1)), np.array([float(v) for v in m.group(2).split()])


def test_deck_contains_the_case_numbers(case, tmp_path):
    from granseg.cli.deck import render_deck
    rd, deck = render_deck(case, "liggghts", "window", tmp_path / "d", t_dagger=1.0,
                           knobs={"overlap_fraction": 0.01, "np": 2})
    text = deck.read_text()
    p = hooke_parameters(case, {"overlap_fraction": 0.01})
    for name, attr in (("kn", "kn"), ("kt", "kt"), ("gamman", "gamman"), ("gammat", "gammat"),
                       ("coefficientFriction", "mu")):
        n, vals = _matrix_line(text, name)
        assert n == 6
        assert np.allclose(vals.reshape(6, 6), getattr(p, attr), rtol=1e-8, atol=0), name
    assert re.search(rf"^timestep {p.dt:.10g}$", text, re.M)
    assert "create_box" not in text and "read_data" in text          # positions from the data file
    data = (rd.input_dir / "window.data").read_text()
    assert "6 atom types" in data
    scene_lx = rd.scene.Lx
    assert f"0 {scene_lx:.12g} xlo xhi" in data
    assert "boundary p f f" in text and "move/mesh mesh chain linear 0.9 0 0" in text
    assert "processors 1 1 2" in text
    assert not re.search(r"^fix \S+ all gravity", text, re.M)          # zero gravity by default
    # every pair's derived numbers are recorded in comments
    for pe in p.pairs:
        assert f"{pe.a}-{pe.b}: e={pe.impact.e:g}" in text
    rec = get_engine("liggghts").input_of(rd)
    assert rec.dt == p.dt and rec.contact["kn"][0][0] == pytest.approx(p.kn[0, 0])


def test_residual_acceleration_knob(case, tmp_path):
    from granseg.cli.deck import render_deck
    _, deck = render_deck(case, "liggghts", "window", tmp_path / "g", t_dagger=0.5,
                          knobs={"residual_accel": "0 0.1 0"})
    assert re.search(r"^fix residual all gravity 0.1 vector 0 1 0$", deck.read_text(), re.M)
    with pytest.raises(GransegError, match="residual_accel"):
        render_deck(case, "liggghts", "window", tmp_path / "g2", knobs={"residual_accel": "up"})


def test_processor_grid_and_mpi_command(monkeypatch):
    assert processors_grid(1, (1, 1, 1)) == (1, 1, 1)
    assert processors_grid(2, (0.0384, 0.035, 0.043)) == (1, 1, 2)
    assert np.prod(processors_grid(6, (0.04, 0.03, 0.04))) == 6
    monkeypatch.delenv("GRANSEG_LIGGGHTS_COMMAND", raising=False)
    assert mpi_command(1) == ["liggghts"]
    cmd = mpi_command(2)
    assert cmd[:2] == ["mpirun", "--allow-run-as-root"] and cmd[-3:] == ["-np", "2", "liggghts"]
    monkeypatch.setenv("GRANSEG_LIGGGHTS_COMMAND", "srun liggghts")
    assert mpi_command(4) == ["srun", "liggghts"]


def test_missing_binary_names_the_package(monkeypatch):
    monkeypatch.setenv("GRANSEG_LIGGGHTS_COMMAND", "liggghts-not-installed-here")
    with pytest.raises(EngineNotFound, match="apt-get install liggghts"):
        get_engine("liggghts").check_available()


def test_error_diagnosis_finds_offending_line():
    deck = "units si\nfix oops all nonsense 1 2\n"
    screen = "LIGGGHTS (Version ...)\nunits si\nfix oops all nonsense 1 2\nERROR: Invalid fix style (x.cpp:1)\n"
    err, line, unstable = diagnose_output(screen, deck)
    assert err.startswith("ERROR: Invalid fix style") and line == "fix oops all nonsense 1 2" and not unstable
    err, _, unstable = diagnose_output("ERROR: Lost atoms: original 10 current 9 (thermo.cpp:1)\n", "")
    assert unstable


@pytest.mark.liggghts
def test_liggghts_error_is_reported_with_line(tmp_path):
    deck = tmp_path / "bad.in"
    deck.write_text("units si\natom_style sphere\nfix oops all nonsense 1 2\n")
    with pytest.raises(EngineError) as ei:
        run_liggghts(deck, tmp_path, tmp_path / "screen.txt", tmp_path / "log.lammps")
    msg = str(ei.value)
    assert "ERROR" in msg and "offending deck line: fix oops all nonsense 1 2" in msg


@pytest.mark.liggghts
def test_silent_abort_is_detected(tmp_path):
    deck = tmp_path / "short.in"
    deck.write_text("units si\n")          # ends without the completion marker, like a silent abort
    with pytest.raises(EngineError, match="stopped without finishing"):
        run_liggghts(deck, tmp_path, tmp_path / "screen.txt", tmp_path / "log.lammps")


def test_killed_run_is_reported(tmp_path, monkeypatch):
    # the launcher kills itself with SIGKILL, as the OOM killer or a scheduler would
    monkeypatch.setenv("GRANSEG_LIGGGHTS_COMMAND", "sh -c 'kill -9 $$' --")
    deck = tmp_path / "k.in"
    deck.write_text("units si\n")
    with pytest.raises(EngineError, match="killed by signal 9"):
        run_liggghts(deck, tmp_path, tmp_path / "screen.txt", tmp_path / "log.lammps")


@pytest.fixture(scope="module")
def window_run(case, tmp_path_factory):
    """A real LIGGGHTS window run of t-dagger 0.1 started from rest (grains at zero velocity)."""
    from granseg.geometry import window_scene
    from granseg.initial import make_initial_state
    from granseg.runner import run
    state = make_initial_state(case, window_scene(case), seed=10007)
    state = dataclasses.replace(state, v=np.zeros_like(state.v), omega=np.zeros_like(state.omega))
    out = tmp_path_factory.mktemp("win") / "run"
    rd = run(case, "liggghts", "window", t_dagger=0.1, out=out, seed=10007, state=state, progress=False,
             knobs={"output_dtdagger": 0.05, "vtk_every_frames": 1})
    return rd


@pytest.mark.liggghts
def test_window_run_moves_the_bed(case, window_run):
    rd = window_run
    assert rd.status == "complete" and rd.n_frames == 3
    t = rd.times
    assert t[0] == 0 and np.all(np.diff(t) > 0)
    assert t[-1] == pytest.approx(0.1 * case.time_scale, rel=1e-3)
    f0, f1 = rd.frame(0), rd.frame(-1)
    assert f1.n == f0.n and np.array_equal(f0.id, f1.id)
    assert np.all(f0.v == 0)
    Y = case.cell.Y
    top = f1.x[:, 1] > 0.75 * Y
    bottom = f1.x[:, 1] < 0.25 * Y
    # the chain drags the grains it touches along +x; the bed's mean velocity rises toward the chain
    assert f1.v[top, 0].mean() > 0.05 * case.U
    assert f1.v[top, 0].mean() > f1.v[bottom, 0].mean() + 0.03 * case.U
    assert f1.v[:, 0].mean() > 0
    # grains stay inside the gap and between the side walls
    assert np.all(f1.x[:, 1] > 0) and np.all(f1.x[:, 1] < Y) and np.all(np.abs(f1.x[:, 2]) < 0.5 * case.cell.Z)
    st = rd.record["stats"]
    assert st["particle_steps_per_s"] > 1e5
    assert (rd.vtk_dir / "particles_000000.vtu").exists()


@pytest.mark.liggghts
def test_chain_mesh_really_moves(case, window_run):
    """The chain rods' apexes in LIGGGHTS' mesh dump sit at the scene's rod axes advanced by U t (mod Lx)."""
    import pyvista as pv
    rd = window_run
    files = sorted(rd.vtk_dir.glob("liggghts_meshes_*.vtk"), key=lambda p: int(re.findall(r"\d+", p.name)[-1]))
    assert len(files) == 3
    lx, dt = rd.scene.Lx, get_engine("liggghts").input_of(rd).dt
    x0 = np.array(rd.scene.chain_x0)
    for f in (files[0], files[-1]):
        t = int(re.findall(r"\d+", f.name)[-1]) * dt
        p = pv.read(str(f)).points
        chain = p[p[:, 1] > 0.5 * case.cell.Y]
        apex = chain[np.abs(chain[:, 1] - chain[:, 1].min()) < 1e-7, 0]
        got = np.unique(np.round(np.mod(apex, lx), 6))
        want = np.sort(np.mod(x0 + case.U * t, lx))
        assert len(got) == len(want)
        assert np.allclose(np.sort(got), want, atol=1e-6)
    assert case.U * t > 1e-3     # the chain advanced by more than a millimetre


@pytest.mark.liggghts
def test_window_run_continues_from_restart(case, window_run):
    rd = window_run
    n0, t_last = rd.n_frames, rd.times[-1]
    from granseg.runner import extend
    extend(rd, 0.15, progress=False)
    assert rd.status == "complete"
    t = rd.times
    assert rd.n_frames == n0 + 1 and np.all(np.diff(t) > 0) and t[-1] > t_last
    # continuation starts where the run stopped: positions move by at most v dt over one frame interval
    a, b = rd.frame(n0 - 1), rd.frame(n0)
    dx = np.abs(b.x - a.x)
    dx[:, 0] = np.minimum(dx[:, 0], rd.scene.Lx - dx[:, 0])
    assert dx.max() < 2.0 * case.U * (b.t - a.t) + 1e-6
    with pytest.raises(GransegError, match="longer --duration"):
        extend(rd, 0.1, progress=False)


@pytest.mark.liggghts
def test_dump_parsing(window_run):
    dumps = sorted((window_run.path / "dump").glob("dump_*.txt"))
    step, cols = read_dump(dumps[-1])
    assert step > 0 and set("x y z vx vy vz omegax radius".split()) <= set(cols)
    assert np.all(np.diff(cols["id"]) > 0)


@pytest.mark.liggghts
def test_stopped_run_keeps_frames_and_continues(case, tmp_path):
    """A run stopped by its time limit (as by a kill) is marked failed, keeps the frames written so far, and can be
    continued from its last restart file."""
    from granseg.rundir import RunDir
    from granseg.runner import run
    out = tmp_path / "stopped"
    with pytest.raises(EngineError, match="time limit"):
        run(case, "liggghts", "window", t_dagger=2.0, out=out, seed=10007, progress=False,
            knobs={"output_dtdagger": 0.01, "restart_every_frames": 2, "vtk": False, "timeout": 6})
    rd = RunDir.open(out)
    assert rd.status == "failed" and "time limit" in rd.record["message"]
    n = rd.n_frames
    assert n >= 2 and np.all(np.diff(rd.times) > 0)
    assert rd.frame(-1).n == rd.frame(0).n
    # a kill during a restart write leaves the newest restart cut short: extend must pass over it
    restarts = sorted((out / "restart").glob("window_*.restart"), key=lambda p: int(re.findall(r"\d+", p.name)[-1]))
    last_step = int(re.findall(r"\d+", restarts[-1].name)[-1])
    cut = out / "restart" / f"window_{last_step + 10 ** 6}.restart"
    cut.write_bytes(restarts[-1].read_bytes()[:200])
    from granseg.runner import extend
    extend(rd, rd.times[-1] / case.time_scale + 0.02, progress=False)
    assert rd.status == "complete" and rd.n_frames > n and np.all(np.diff(rd.times) > 0)
    decks = [p.name for p in (out / "input").glob("window_continue_*.in")]
    assert len(decks) == 1 and decks[0] != f"window_continue_{last_step + 10 ** 6}.in"


def test_cli_deck_renders_without_running(tmp_path, capsys):
    from granseg.cli import main
    out = tmp_path / "deck"
    assert main(["deck", "test-I", "--engine", "liggghts", "--scene", "window", "--out", str(out),
                 "--duration", "0.2", "--set", "steps_per_contact=60"]) == 0
    assert (out / "input" / "window.in").is_file() and (out / "input" / "window_chain.stl").is_file()
    assert not list((out / "frames").glob("*.npz"))           # rendered, not run
    text = (out / "input" / "window.in").read_text()
    p = hooke_parameters(load_case("test-I"), {"steps_per_contact": 60})
    assert re.search(rf"^timestep {p.dt:.10g}$", text, re.M)
    assert main(["deck", "test-I", "--engine", "liggghts", "--out", str(tmp_path / "bad"),
                 "--set", "overlap_fraction=0.5"]) == 2
    assert "overlap_fraction" in capsys.readouterr().err


@pytest.mark.liggghts
@pytest.mark.parametrize("knobs, dv", [
    ({"residual_accel": "50 0 0"}, lambda t: 50.0 * t),
    ({"residual_jitter": 50.0, "residual_jitter_period": 0.004, "residual_jitter_dir": "1 0 0"},
     lambda t: 50.0 * 0.004 / (2 * np.pi) * (1 - np.cos(2 * np.pi * t / 0.004))),
])
def test_residual_acceleration_accelerates_the_bed(case, tmp_path, knobs, dv):
    """Grains at rest gain the mean velocity the residual acceleration (constant or sinusoidal g-jitter, here
    exaggerated and along the periodic x) gives them before they touch the (static) rods."""
    from granseg.geometry import window_scene
    from granseg.initial import make_initial_state
    from granseg.runner import run
    state = make_initial_state(case, window_scene(case), seed=10007)
    state = dataclasses.replace(state, v=np.zeros_like(state.v), omega=np.zeros_like(state.omega))
    rd = run(case, "liggghts", "window", t_dagger=0.025, out=tmp_path / "acc", seed=10007, state=state,
             progress=False, knobs=dict(knobs, window_chain="static", vtk=False))
    f = rd.frame(-1)
    assert f.v[:, 0].mean() == pytest.approx(dv(f.t), rel=0.01)


def test_track_deck_does_not_import_the_adapter():
    """The track deck and the shared IO stand on their own (no liggghts <-> liggghts_track import cycle): imported
    in a fresh interpreter, neither pulls in the adapter module."""
    import subprocess
    import sys
    code = ("import sys; import granseg.engines.liggghts_track, granseg.engines.liggghts_io; "
            "print('granseg.engines.liggghts' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_input_record_round_trip(case, tmp_path):
    """The typed input a deck records is read back equal through the adapter (the only reader of the record)."""
    from granseg.cli.deck import render_deck
    from granseg.engines.liggghts import LiggghtsInput
    rd, deck = render_deck(case, "liggghts", "window", tmp_path / "d", t_dagger=0.2)
    inp = get_engine("liggghts").input_of(rd)
    assert isinstance(inp, LiggghtsInput) and inp == LiggghtsInput.from_dict(inp.to_dict())
    assert rd.local(inp.deck) == deck and inp.track is None and inp.end_step > inp.start_step == 0
