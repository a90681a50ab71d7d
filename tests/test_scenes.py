"""Typed scenes (granseg.geometry.Scene): the registry, the exact record round trip, rebuilding from old records,
and the fully periodic box as a third scene that initial states, profiles and pictures handle with no other edit."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image

from granseg.analysis import run_camera, run_development, run_profiles
from granseg.cases import WALL_KEYS, load_case
from granseg.errors import GransegError, RunDirError
from granseg.geometry import BoxScene, Scene, TrackScene, WindowScene, track_scene, window_scene
from granseg.geometry.mesh import scene_meshes, write_scene_meshes
from granseg.initial import clearances, make_initial_state
from granseg.rundir import RunDir


@pytest.fixture(scope="module")
def case():
    return load_case("test-II")


@pytest.fixture(scope="module")
def scenes(case):
    return {k: Scene.build(k, case) for k in ("window", "track", "box")}


def _same(a, b):
    """Field-by-field equality of two scene objects (arrays bit for bit, nan == nan)."""
    assert type(a) is type(b)
    for name in a.__dataclass_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), name
        else:
            assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), name


@pytest.mark.parametrize("kind", ["window", "track", "box"])
def test_round_trip_through_json_is_exact(scenes, kind, tmp_path, case):
    sc = scenes[kind]
    d = sc.to_dict()
    back = Scene.from_dict(json.loads(json.dumps(d, allow_nan=False)))    # strict JSON, as on disk
    _same(sc, back)
    assert back.to_dict() == d and back.kind == kind
    # through a run directory: the record keeps the dict, RunDir.scene gives the object
    rd = RunDir.create(tmp_path / kind, case=case, engine="test", scene=sc)
    opened = RunDir.open(rd.path)
    assert opened.record["scene"] == d
    _same(sc, opened.scene)


def test_registry_builds_by_kind_and_names_the_kinds(case, scenes):
    assert Scene.kinds()[:3] == ("window", "track", "box")
    assert isinstance(scenes["window"], WindowScene) and isinstance(scenes["track"], TrackScene)
    assert Scene.build("window", case, n_periods=2).Lx == pytest.approx(window_scene(case, n_periods=2).Lx)
    with pytest.raises(GransegError, match="unknown scene 'ring'; choose 'window', 'track', 'box'"):
        Scene.build("ring", case)
    with pytest.raises(RunDirError, match="scene kind 'ring' is unknown.*fix"):
        Scene.from_dict({"kind": "ring"})
    with pytest.raises(RunDirError, match="lacks a valid field.*rerun the case"):
        Scene.from_dict({"kind": "track", "L": 1.0})
    with pytest.raises(RunDirError, match="no scene geometry"):
        Scene.from_dict({})


def test_old_track_record_without_arclengths_rebuilds_them(scenes):
    """Records written before stationary_s / stationary_xi were stored: the loop parametrisation is inverted."""
    sc = scenes["track"]
    d = sc.to_dict()
    del d["stationary_s"], d["stationary_xi"]
    back = Scene.from_dict(d)
    np.testing.assert_allclose(back.stationary_s, sc.stationary_s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.stationary_xi, sc.stationary_xi, rtol=0, atol=1e-12)
    assert np.array_equal(np.isnan(back.stationary_xi), np.isnan(sc.stationary_xi))


def test_old_window_record_without_derived_fields(case):
    w = window_scene(case, n_periods=2)
    d = {k: v for k, v in w.to_dict().items() if k not in ("period", "n_periods", "theta_chain", "notes")}
    back = Scene.from_dict(d)
    assert back.period == w.period and back.n_periods == 2 and math.isnan(back.theta_chain)


def test_scene_behaviour(case, scenes):
    w, t, b = scenes["window"], scenes["track"], scenes["box"]
    assert w.impact_keys == WALL_KEYS and t.impact_keys == WALL_KEYS and b.impact_keys == ()
    assert w.default_nu(case) == ((case.species[0].nu_window, case.species[1].nu_window), "nu_window")
    assert t.default_nu(case) == ((case.species[0].nu, case.species[1].nu), "nu")
    assert b.default_nu(case) == w.default_nu(case)
    # the box is the window's size, without rods
    assert (b.Lx, b.Ly, b.Lz) == (w.Lx, case.cell.Y, case.cell.Z)
    assert b.volume == pytest.approx(w.volume, rel=1e-12) and b.free_volume == b.volume and w.free_volume < w.volume
    x = np.array([[0.01, 0.0, 0.0], [0.01, 0.5 * w.Y, 0.0], [0.01, 2 * w.Y, 0.0]])
    np.testing.assert_allclose(w.shear_velocity(x)[:, 0], [0.0, 0.5 * w.U, w.U])
    assert not b.shear_velocity(x).any()
    # track: the lower straight maps onto the window frame, the upper straight is outside the averaged region
    xt = np.array([[0.5 * (t.x1 + t.x2), -t.Rc - 0.25 * t.Y, 0.0], [0.5 * (t.x1 + t.x2), t.Rc + 0.25 * t.Y, 0.0]])
    xo, m = t.to_observation(xt)
    assert m.tolist() == [True, False] and xo[0, 1] == pytest.approx(0.75 * t.Y)
    np.testing.assert_allclose(t.shear_velocity(xt[:1]), [[0.75 * t.U, 0.0, 0.0]], atol=1e-12)
    assert t.observation.x_range == (t.x1, t.x2) and t.observation.period is None
    # box: wrapped into the box, z centred like the window's
    xo, m = b.to_observation(np.array([[-0.1 * b.Lx, 1.5 * b.Ly, 0.25 * b.Lz]]))
    np.testing.assert_allclose(xo, [[0.9 * b.Lx, 0.5 * b.Ly, -0.25 * b.Lz]])
    assert m.all() and b.observation.period == b.Lx and b.observation.y_period == b.Ly
    # meshes: the box has no boundaries; the window's set is the one that STL writing uses
    assert scene_meshes(b) == {} and set(scene_meshes(w)) == {"chain", "stationary", "side_camera", "side_far"}


def test_initial_state_in_the_box(case, scenes, tmp_path):
    b = scenes["box"]
    s = make_initial_state(case, b, seed=3)
    (nu_A, nu_B), _ = b.default_nu(case)
    vol = [sp.volume for sp in case.species]
    assert s.meta["scene"] == "box"
    for k, nu in enumerate((nu_A, nu_B)):
        assert np.sum(s.species == k) == round(nu * b.volume / vol[k])
    L = np.array([b.Lx, b.Ly, b.Lz])
    assert np.all((s.x >= 0) & (s.x < L))
    cl = clearances(s, b)
    g = s.meta["gap_m"]
    # overlaps removed across every periodic face (minimum image), no walls or rods to keep clear of
    assert cl["pairs"] > 0.85 * g and cl["walls"] == math.inf and cl["rods"] == math.inf
    # no shear: the mean velocity is only the fluctuations' (std 0.1 U each), far below the window's U/2
    assert abs(s.v[:, 0].mean()) < 0.05 * case.U
    assert make_initial_state(case, b, seed=3).x.tobytes() == s.x.tobytes()


def _box_run(case, b, path, n_frames=4):
    s = make_initial_state(case, b, seed=5)
    rd = RunDir.create(path, case=case, engine="synthetic", scene=b, seed=5, command=["test"])
    dt = 1.0 / case.F
    for k in range(n_frames):
        # drift along x across the periodic face: the box wraps it
        rd.write_frame(k * dt, s.x + [k * 0.3 * b.Lx, 0.0, 0.0], s.v, s.omega, s.species, s.radius)
    rd.finish("complete")
    return rd, s


def test_profiles_and_camera_of_a_box_run(case, scenes, tmp_path):
    b = scenes["box"]
    rd, s = _box_run(case, b, tmp_path / "box")
    res = run_profiles(rd.path, n_slices=8, n_blocks=2)
    # the slices tile the periodic box: every sphere's volume is counted once, also those cut by y = 0 / Ly
    for k in (0, 1):
        total = np.sum(4 / 3 * np.pi * s.radius[s.species == k] ** 3)
        assert res.nubar[k] == pytest.approx(total / b.volume, rel=1e-9)
    assert res.meta["scene"] == "box" and res.engine == "synthetic" and not res.partial
    assert res.t_to_dagger == pytest.approx(3 / case.F / case.time_scale)
    mix = res.table[res.table.species == "mixture"]
    assert np.all(mix["count"] > 0)
    cam = run_camera(rd.path, n_blocks=2)
    assert cam.meta["n_images"] >= 2 and cam.meta["x_range"] == [0.0, b.Lx]
    with pytest.raises(RunDirError, match="'box' run; flow development needs a full-track run"):
        run_development(rd.path)


def test_box_run_renders(case, scenes, tmp_path, monkeypatch):
    from granseg import render as R
    monkeypatch.setenv("GRANSEG_RENDER_FAST", "1")
    b = scenes["box"]
    rd, _ = _box_run(case, b, tmp_path / "box", n_frames=2)
    out = R.render_frame(rd, "last", out=tmp_path / "b.png", window_size=(400, 400))
    img = np.asarray(Image.open(out).convert("RGB"), dtype=float)[R._TITLE_PX: 400 - R._LEGEND_PX]
    for k in (0, 1):
        c = np.array(R.SPECIES_COLORS[k]) * 255
        cos = (img @ c) / (np.linalg.norm(img, axis=2) * np.linalg.norm(c) + 1e-9)
        assert ((cos > 0.97) & (img.max(axis=2) > 60)).mean() > 0.02
    assert R._bounds(rd, []) == (0.0, b.Lx, 0.0, b.Ly, 0.0, b.Lz)
    # meshes of a box: nothing to write
    assert write_scene_meshes(case, b, tmp_path / "m") == {}


def test_track_record_alone_rebuilds_the_track(case, tmp_path):
    """A track run's scene comes back from its record, with no case: a changed chain phase is kept."""
    import dataclasses
    t = track_scene(case)
    t2 = dataclasses.replace(t, chain_s0=t.chain_s0 + 0.3 * t.chain_pitch)
    rd = RunDir.create(tmp_path / "t", case=case, engine="test", scene=t2)
    back = RunDir.open(rd.path).scene
    assert np.array_equal(back.chain_s0, t2.chain_s0)
    np.testing.assert_array_equal(back.chain_rods(0.1)[0], t2.chain_rods(0.1)[0])


def test_vtk_boundaries_come_from_the_one_mesh_set(case, scenes, tmp_path):
    import meshio
    from granseg.geometry.mesh import write_vtk_boundaries
    w = scenes["window"]
    p = write_vtk_boundaries(tmp_path / "b.vtu", w, t=0.3 * w.chain_pitch / w.U)
    m = meshio.read(p)
    parts = scene_meshes(w, t=0.3 * w.chain_pitch / w.U)
    part = m.cell_data["part"][0]
    assert [int((part == k).sum()) for k in range(len(parts))] == [len(F) for _, F in parts.values()]
    assert write_vtk_boundaries(tmp_path / "none.vtu", scenes["box"]) is None
    assert not (tmp_path / "none.vtu").exists()


def test_cli_profiles_and_status_of_a_box_run(case, scenes, tmp_path, capsys):
    from granseg.cli import main
    rd, _ = _box_run(case, scenes["box"], tmp_path / "box")
    assert main(["status", str(rd.path)]) == 0
    assert "scene box" in capsys.readouterr().out
    assert main(["profiles", str(rd.path), "--slices", "8", "--blocks", "2", "--out", str(tmp_path / "p")]) == 0
    out = capsys.readouterr().out
    assert "nubar_A = " in out and (tmp_path / "p" / "profiles.csv").is_file()


def test_box_is_a_scene_of_the_reference_engine_end_to_end(case, tmp_path, monkeypatch):
    """The periodic box came to the reference DEM as one scene class plus one adapter method (prepare_box):
    `run`, `extend` (bit for bit the uninterrupted run), `profiles` and `render` work on it through the CLI."""
    from granseg.cli import main
    monkeypatch.setenv("GRANSEG_RENDER_FAST", "1")
    monkeypatch.chdir(tmp_path)
    common = ["--scene", "box", "--engine", "reference", "--set", "output_dtdagger=0.05", "--set", "vtk=false"]
    assert main(["run", "test-II", *common, "--duration", "0.3", "--out", "whole"]) == 0
    assert main(["run", "test-II", *common, "--duration", "0.15", "--out", "part"]) == 0
    assert main(["extend", "part", "--duration", "0.3"]) == 0
    whole, part = RunDir.open("whole"), RunDir.open("part")
    assert isinstance(part.scene, BoxScene) and part.status == "complete"
    assert np.array_equal(part.times, whole.times) and whole.n_frames == 7
    for i in range(whole.n_frames):
        a, b = part.frame(i), whole.frame(i)
        assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("x", "v", "omega", "id"))
    # inelastic spheres in a box without walls or shear: no boundary feeds energy, so they cool
    f0, f1 = whole.frame(0), whole.frame(-1)
    assert np.mean(np.sum(f1.v ** 2, 1)) < np.mean(np.sum(f0.v ** 2, 1))
    assert part.record["stats"]["steps"] > 0
    assert main(["profiles", "whole", "--from", "0", "--slices", "5", "--blocks", "2", "--out", "p"]) == 0
    assert (tmp_path / "p" / "profiles.csv").is_file()
    assert main(["render", "whole", "--out", "box.png"]) == 0
    assert Image.open(tmp_path / "box.png").size[0] > 100
