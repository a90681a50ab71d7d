import json

import numpy as np
import pytest

from granseg.cases import load_case
from granseg.errors import RunDirError
from granseg.rundir import RunDir


def _frame(n, rng):
    return dict(x=rng.random((n, 3)), v=rng.normal(size=(n, 3)), omega=rng.normal(size=(n, 3)),
                species=rng.integers(0, 2, n), radius=np.full(n, 1.6e-3), ids=np.arange(n))


def test_create_write_open(tmp_path):
    case = load_case("test-II")
    rd = RunDir.create(tmp_path / "r", case=case, engine="test", scene={"kind": "window", "Lx": 0.0384},
                       knobs={"a": 1}, seed=7)
    rng = np.random.default_rng(0)
    frames = [_frame(10, rng) for _ in range(3)]
    for k, f in enumerate(frames):
        rd.write_frame(0.1 * k, **f)
    assert json.loads((tmp_path / "r" / "record.json").read_text())["status"] == "running"
    rd.finish("complete", stats={"steps": 5})
    r2 = RunDir.open(tmp_path / "r")
    assert r2.is_complete and r2.n_frames == 3 and r2.record["stats"]["steps"] == 5
    assert r2.case == case and r2.record["scene"]["Lx"] == 0.0384
    np.testing.assert_allclose(r2.times, [0.0, 0.1, 0.2])
    f1 = r2.frame(1)
    np.testing.assert_array_equal(f1.x, frames[1]["x"])
    assert f1.species.dtype == np.int8
    assert [f.t for f in r2.iter_frames(t_min=0.05)] == [0.1, 0.2]
    assert r2.write_vtk_particles(0, f1).exists()


def test_unfinished_run_keeps_frames(tmp_path):
    rd = RunDir.create(tmp_path / "r", case=load_case("test-I"), engine="test", scene={})
    rd.write_frame(0.0, **_frame(4, np.random.default_rng(1)))
    # a killed run: no finish(); leftover temporary files must not count as frames
    (rd.frames_dir / ".frame_000001.npz.abc.tmp").write_bytes(b"partial")
    r2 = RunDir.open(tmp_path / "r")
    assert r2.status == "running" and r2.n_frames == 1
    assert r2.frame(-1).n == 4


def test_refuses_overwrite_and_bad_dirs(tmp_path):
    RunDir.create(tmp_path / "r", case=load_case("test-I"), engine="test", scene={})
    with pytest.raises(RunDirError):
        RunDir.create(tmp_path / "r", case=load_case("test-I"), engine="test", scene={})
    with pytest.raises(RunDirError, match="no record.json"):
        RunDir.open(tmp_path)
    with pytest.raises(RunDirError, match="not a directory"):
        RunDir.open(tmp_path / "missing")
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "record.json").write_text('{"format": "other"}')
    with pytest.raises(RunDirError, match="format"):
        RunDir.open(tmp_path / "x")
    empty = RunDir.create(tmp_path / "e", case=load_case("test-I"), engine="test", scene={})
    with pytest.raises(RunDirError, match="no frames"):
        empty.frame(0)


def test_overwrite_replaces_the_whole_run(tmp_path):
    case = load_case("test-I")
    rd = RunDir.create(tmp_path / "r", case=case, engine="test", scene={})
    rd.write_frame(0.0, **_frame(3, np.random.default_rng(2)))
    (tmp_path / "r" / "dump").mkdir()
    (tmp_path / "r" / "dump" / "stale.dump").write_text("old engine output")
    rd2 = RunDir.create(tmp_path / "r", case=case, engine="test", scene={}, overwrite=True)
    assert rd2.n_frames == 0 and not (tmp_path / "r" / "dump").exists()
