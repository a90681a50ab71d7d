"""Output folders and their manifests: granseg never deletes or mixes with files it did not write."""
import os
import stat

import numpy as np
import pytest

from granseg.cases import load_case
from granseg.errors import OutputDirError
from granseg.outdir import MANIFEST, claim, foreign_entries, read_manifest, remove_owned
from granseg.rundir import RunDir


def _run(path, **kw):
    return RunDir.create(path, case=load_case("test-I"), engine="test", scene={}, **kw)


def test_new_folder_gets_a_manifest_of_what_granseg_writes(tmp_path):
    rd = _run(tmp_path / "r")
    man = read_manifest(rd.path)
    assert man["kind"] == "run"
    for name in ("record.json", "input", "frames", "vtk"):
        assert name in man["entries"]
    assert foreign_entries(rd.path) == []


def test_folder_with_user_files_is_refused_with_or_without_overwrite(tmp_path):
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep me")
    for ow in (False, True):
        with pytest.raises(OutputDirError, match="did not write.*notes.txt"):
            _run(user, overwrite=ow)
    assert (user / "notes.txt").read_text() == "keep me" and sorted(os.listdir(user)) == ["notes.txt"]


def test_overwrite_removes_only_what_the_manifest_lists(tmp_path):
    rd = _run(tmp_path / "r")
    (rd.path / "user.txt").write_text("a user's file dropped into a run")
    with pytest.raises(OutputDirError, match="user.txt"):
        _run(tmp_path / "r", overwrite=True)
    assert (rd.path / "user.txt").exists() and (rd.path / "record.json").exists()
    (rd.path / "user.txt").unlink()
    rd2 = _run(tmp_path / "r", overwrite=True)
    assert rd2.n_frames == 0


def test_existing_run_needs_overwrite(tmp_path):
    _run(tmp_path / "r")
    with pytest.raises(OutputDirError, match="--overwrite"):
        _run(tmp_path / "r")


def test_nested_output_folders_are_checked_recursively(tmp_path):
    top = claim(tmp_path / "demo", "demo")
    _run(top / "reference-window")
    assert read_manifest(top)["entries"]["reference-window"] == "dir"
    (top / "reference-window" / "x.ipynb").write_text("{}")
    assert foreign_entries(top) == ["reference-window/x.ipynb"]
    with pytest.raises(OutputDirError):
        remove_owned(top)
    (top / "reference-window" / "x.ipynb").unlink()
    remove_owned(top)
    assert os.listdir(top) == [MANIFEST]


@pytest.mark.parametrize("target", [".", "..", "~", "/"])
def test_working_directory_home_and_root_are_refused(tmp_path, monkeypatch, target):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path))
    with pytest.raises(OutputDirError, match="working directory|home|root"):
        claim(target, "run")
    assert os.listdir(tmp_path) == []


def test_a_file_or_a_path_under_a_file_is_refused(tmp_path):
    f = tmp_path / "f.txt"
    f.write_text("x")
    with pytest.raises(OutputDirError, match="existing file"):
        claim(f, "run")
    with pytest.raises(OutputDirError, match="under the existing file"):
        claim(f / "sub", "run")
    assert f.read_text() == "x"


def test_files_get_the_users_normal_permissions(tmp_path):
    mask = os.umask(0)
    os.umask(mask)
    rd = _run(tmp_path / "r")
    rd.write_frame(0.0, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), [0, 1], [1e-3, 1e-3])
    for p in (rd.record_path, rd.frame_paths()[0], rd.path / MANIFEST):
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~mask, p   # not mkstemp's 0600


def test_what_commands_write_into_a_run_is_its_own_and_overwrite_clears_it(tmp_path, monkeypatch):
    from granseg.cli import main
    monkeypatch.chdir(tmp_path)
    assert main(["run", "test-II", "--duration", "0.1", "--set", "output_dtdagger=0.02", "--out", "r"]) == 0
    assert main(["profiles", "r", "--slices", "6"]) == 0
    assert main(["theory", "test-II", "--out", "r/theory.csv"]) == 0
    entries = read_manifest(tmp_path / "r")["entries"]
    for name in ("profiles.csv", "profiles.json", "profiles.png", "theory.csv", "theory.summary.json"):
        assert name in entries, name
    assert foreign_entries(tmp_path / "r") == []
    (tmp_path / "mine.txt").write_text("mine")
    assert main(["run", "test-II", "--duration", "0.05", "--out", "r", "--overwrite"]) == 0
    assert not (tmp_path / "r" / "profiles.csv").exists() and (tmp_path / "mine.txt").exists()


def test_output_of_an_older_granseg_is_named_as_such(tmp_path):
    old = tmp_path / "old-run"
    old.mkdir()
    (old / "record.json").write_text('{"format": "granseg-run/1"}')
    with pytest.raises(OutputDirError, match="older granseg"):
        _run(old, overwrite=True)
    assert (old / "record.json").exists()
