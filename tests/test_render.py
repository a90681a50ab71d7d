"""Off-screen rendering of run directories (granseg.render, `granseg render`).

Synthetic run directories are written with RunDir.create / write_frame (two species on a lattice, species A in the
lower half of the gap, B in the upper half) and rendered for real with pyvista/VTK off-screen; the pictures are
checked through their pixels."""
from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from granseg.cases import load_case
from granseg.cli import main
from granseg.errors import GransegError, RunDirError
from granseg.geometry import Scene
from granseg.rundir import RunDir
from granseg import render as R

SIZE = (480, 440)


@pytest.fixture(autouse=True)
def _fast(monkeypatch):
    # Supersampling only smooths edges; the checks below do not need it and it quadruples the cost.
    monkeypatch.setenv("GRANSEG_RENDER_FAST", "1")


def window_dict(case, n_periods=2):
    """Scene dict of a periodic window (contracts.md fields), built from the case alone."""
    c = case.cell
    p_c, p_s = c.d + c.s_chain, c.d + c.s_straight
    period = math.lcm(round(p_c * 1e7), round(p_s * 1e7)) / 1e7
    Lx = n_periods * period
    return dict(kind="window", Lx=Lx, Y=c.Y, Z=c.Z, d=c.d, U=case.U, chain_pitch=p_c, stationary_pitch=p_s,
                chain_x0=list((np.arange(round(Lx / p_c)) + 0.5) * p_c),
                stationary_x=list((np.arange(round(Lx / p_s)) + 0.5) * p_s))


def lattice(case, Lx):
    """Sphere centres (N, 3) on a cubic lattice in the gap; species 0 (A) below y = Y/2, 1 (B) above."""
    c = case.cell
    rB = case.species[1].radius
    h = 2.2 * rB
    xs = np.arange(h / 2, Lx - rB, h)
    ys = np.arange(c.d / 2 + rB + 2e-4, c.Y - c.d / 2 - rB, h)
    zs = np.arange(-c.Z / 2 + rB + 1e-4, c.Z / 2 - rB, h)
    x = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), -1).reshape(-1, 3)
    species = (x[:, 1] > c.Y / 2).astype(np.int8)
    return x, species


@pytest.fixture(scope="module")
def case():
    return load_case("test-II")


def make_window_run(path, case, n_frames=3, dt=1.3e-3):
    scene = window_dict(case)
    run = RunDir.create(path, case=case, engine="synthetic", scene=scene, seed=1, command=["test"])
    x, sp = lattice(case, scene["Lx"])
    radius = np.where(sp == 0, case.species[0].radius, case.species[1].radius)
    v = np.zeros_like(x)
    v[:, 0] = case.U * x[:, 1] / case.cell.Y          # linear shear: 0 at the stationary wall, U at the chain
    for k in range(n_frames):
        run.write_frame(k * dt, x, v, np.zeros_like(x), sp, radius)
    run.finish("complete")
    return run


@pytest.fixture(scope="module")
def window_run(tmp_path_factory, case):
    return make_window_run(tmp_path_factory.mktemp("render") / "run", case)


def load_rgb(path):
    return np.asarray(Image.open(path).convert("RGB"), dtype=float)


def scene_band(img):
    """The rows between the title band and the legend / scalar-bar band (whose colours would mix in)."""
    return img[R._TITLE_PX: img.shape[0] - R._LEGEND_PX]


def colour_mask(img, rgb, cos_min=0.98, min_level=0.15):
    """Pixels whose colour is a lit (scaled) version of `rgb`: direction within acos(cos_min) and not black."""
    p = img.reshape(-1, 3)
    c = np.asarray(rgb, float)
    nrm = np.linalg.norm(p, axis=1) + 1e-9
    cos = p @ c / (nrm * np.linalg.norm(c))
    return ((cos > cos_min) & (nrm > min_level * 255 * np.linalg.norm(c))).reshape(img.shape[:2])


def test_picture_shows_both_species_in_place(window_run, tmp_path):
    out = R.render_frame(window_run, "last", out=tmp_path / "f.png", window_size=SIZE)
    img = load_rgb(out)
    assert img.shape == (SIZE[1], SIZE[0], 3)
    # not blank: many distinct colours and real contrast
    assert img.std() > 20 and len(np.unique(img.reshape(-1, 3), axis=0)) > 200
    img = scene_band(img)
    a, b = (colour_mask(img, R.SPECIES_COLORS[k]) for k in (0, 1))
    assert a.mean() > 0.03 and b.mean() > 0.03, (a.mean(), b.mean())
    # A fills the lower half of the gap, B the upper: seen through the glass with y up, A's pixels lie lower
    # (larger row index) and both share the same columns.
    rows = np.arange(img.shape[0])[:, None]
    assert (rows * a).sum() / a.sum() > (rows * b).sum() / b.sum() + 0.15 * img.shape[0]
    # the two colours are not confused: almost no pixel passes both tests
    assert (a & b).sum() == 0


def test_default_output_and_frame_last(window_run):
    n = window_run.n_frames
    assert R.resolve_frame_index(window_run, "last") == n - 1
    assert R.resolve_frame_index(window_run, -1) == n - 1
    assert R.resolve_frame_index(window_run, "0") == 0
    with pytest.raises(GransegError, match="out of range.*0..2"):
        R.resolve_frame_index(window_run, n)
    with pytest.raises(GransegError, match="--frame must be an integer or 'last'"):
        R.resolve_frame_index(window_run, "first")


def test_cli_frame_last(window_run, tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("GRANSEG_RENDER_FAST")           # the published path, with supersampling
    out = tmp_path / "cli.png"
    assert main(["render", str(window_run.path), "--frame", "last", "--out", str(out), "--size", "320x300"]) == 0
    assert "wrote" in capsys.readouterr().out
    img = load_rgb(out)
    assert img.shape == (300, 320, 3) and colour_mask(img, R.SPECIES_COLORS[1]).any()


def test_empty_run_directory_errors_clearly(case, tmp_path, capsys):
    run = RunDir.create(tmp_path / "empty", case=case, engine="synthetic", scene=window_dict(case))
    with pytest.raises(RunDirError, match="no frames to render"):
        R.render_frame(run, "last")
    with pytest.raises(RunDirError, match="no frames to render"):
        R.render_movie(run, tmp_path / "m.gif")
    assert main(["render", str(run.path)]) == 2
    err = capsys.readouterr().err
    assert "no frames to render" in err and "Traceback" not in err
    assert main(["render", str(tmp_path / "missing")]) == 2
    assert "not a directory" in capsys.readouterr().err


def test_bad_options_name_the_setting(window_run, tmp_path):
    with pytest.raises(GransegError, match="--color must be one of species, speed"):
        R.render_frame(window_run, 0, color="mass", out=tmp_path / "x.png")
    with pytest.raises(GransegError, match="--out must end in .png"):
        R.render_frame(window_run, 0, out=tmp_path / "x.jpg")
    with pytest.raises(GransegError, match="--movie must end in .gif or .mp4"):
        R.render_movie(window_run, tmp_path / "x.avi")
    with pytest.raises(GransegError, match="selects no frame"):
        R.parse_frame_range("2:1", 3)
    with pytest.raises(GransegError, match="A:B or A:B:STEP"):
        R.parse_frame_range("5", 3)
    assert R.parse_frame_range(None, 3) == [0, 1, 2]
    assert R.parse_frame_range("-2:", 3) == [1, 2]
    assert R.parse_frame_range("::2", 5) == [0, 2, 4]


def test_window_rods_move_with_the_chain_and_wrap(case):
    """Chain rods sit at x0 + U t mod Lx: their mesh keeps the area of n whole rods however they straddle the
    periodic ends, stays inside [0, Lx], and shifts by U t; the stationary rods do not move."""
    sc = window_dict(case)
    Lx, d, Z, Y = sc["Lx"], sc["d"], sc["Z"], sc["Y"]
    m, r = R.ROD_RESOLUTION, d / 2
    one_rod = m * 2 * r * math.sin(math.pi / (2 * m)) * Z + 2 * m * 0.5 * r * r * math.sin(math.pi / m)
    p_c = sc["chain_pitch"]
    t = 0.37 * p_c / sc["U"]                       # a rod now straddles x = 0 / x = Lx
    for tt in (0.0, t):
        meshes = R.scene_meshes(Scene.from_dict(sc), tt)
        chain, stat = meshes["chain rods"][0], meshes["stationary rods"][0]
        # (VTK's clipper stores single-precision points: tolerances of ~1e-7 relative)
        assert chain.area == pytest.approx(len(sc["chain_x0"]) * one_rod, rel=1e-6)
        assert stat.area == pytest.approx(len(sc["stationary_x"]) * one_rod, rel=1e-6)
        b = chain.bounds
        assert b[0] >= -1e-9 and b[1] <= Lx + 1e-9 and b[2] == pytest.approx(Y - r) and b[3] == pytest.approx(Y)
    # cap points at z = +Z/2 on the rods' bulge (y = Y - r) mark the axes: they moved by U t = 0.37 pitch
    def tips(tt):
        pts = R.scene_meshes(Scene.from_dict(sc), tt)["chain rods"][0].points
        return np.unique(np.round(pts[(np.abs(pts[:, 1] - (Y - r)) < 1e-8) & (pts[:, 2] > 0), 0], 8))

    assert np.allclose(np.sort(np.mod(tips(0.0) + 0.37 * p_c, Lx)), tips(t), atol=1e-8)


def test_speed_colouring_follows_the_shear(window_run, tmp_path):
    out = R.render_frame(window_run, 0, color="speed", out=tmp_path / "s.png", window_size=SIZE)
    img = scene_band(load_rgb(out))
    # viridis: slow spheres (near the stationary wall, bottom) are purple, fast ones (near the chain) green-yellow
    sat = img.max(axis=2) - img.min(axis=2) > 40          # coloured spheres, not the grey walls or white margins
    h = img.shape[0]
    top, bottom = sat[: h // 2], sat[h // 2:]
    g_top = img[: h // 2][top][:, 1].mean()
    g_bot = img[h // 2:][bottom][:, 1].mean()
    assert top.sum() > 1000 and bottom.sum() > 1000 and g_top > g_bot + 30


def test_gif_movie_has_every_frame_and_the_chain_moves(window_run, tmp_path):
    out = R.render_movie(window_run, tmp_path / "m.gif", frames="0:3", window_size=(320, 300), fps=5)
    with Image.open(out) as im:
        assert im.n_frames == 3 and im.size == (320, 300) and im.info["duration"] == 200
        first = scene_band(np.asarray(im.convert("RGB"), float))
        im.seek(2)
        last = scene_band(np.asarray(im.convert("RGB"), float))
    assert colour_mask(last, R.SPECIES_COLORS[0]).any() and colour_mask(last, R.SPECIES_COLORS[1]).any()
    # The spheres do not move in this run, the chain does (0.73 pitch between frames 0 and 2): the chain band at
    # the top of the scene changes, the stationary band at the bottom does not.
    band = max(3, int(0.12 * first.shape[0]))
    top = np.abs(first[:band] - last[:band]).max(axis=2) > 30
    bottom = np.abs(first[-band:] - last[-band:]).max(axis=2) > 30
    assert top.sum() > 100 and bottom.sum() < 5, (top.sum(), bottom.sum())


def test_mp4_movie_where_ffmpeg_exists(window_run, tmp_path):
    if R.find_ffmpeg() is None:
        with pytest.raises(GransegError, match="needs an ffmpeg executable"):
            R.render_movie(window_run, tmp_path / "m.mp4", window_size=(240, 220))
        pytest.skip("no ffmpeg here (install Debian's ffmpeg or imageio-ffmpeg); the error path was checked")
    out = R.render_movie(window_run, tmp_path / "m.mp4", window_size=(241, 221))   # odd size: padded to even
    data = out.read_bytes()
    assert len(data) > 1000 and b"ftyp" in data[:64]


def test_track_run_renders(case, tmp_path):
    from granseg.geometry import track_scene
    sc = track_scene(case)
    run = RunDir.create(tmp_path / "track", case=case, engine="synthetic", scene=sc)
    # a few spheres in the lower straight, A near the stationary (outer) wall, B near the chain
    xs = np.linspace(0.05, sc.L - 0.05, 40)
    y_a, y_b = -(sc.Rc + 0.75 * sc.Y), -(sc.Rc + 0.25 * sc.Y)
    x = np.concatenate([np.column_stack([xs, np.full(40, y_a), np.zeros(40)]),
                        np.column_stack([xs, np.full(40, y_b), np.zeros(40)])])
    sp = np.repeat(np.array([0, 1], np.int8), 40)
    rad = np.where(sp == 0, case.species[0].radius, case.species[1].radius)
    run.write_frame(0.1, x, np.zeros_like(x), np.zeros_like(x), sp, rad)
    out = R.render_frame(run, "last", out=tmp_path / "t.png", window_size=(900, 400))
    img = scene_band(load_rgb(out))
    a, b = (colour_mask(img, R.SPECIES_COLORS[k]) for k in (0, 1))
    assert a.sum() > 50 and b.sum() > 50
    rows = np.arange(img.shape[0])[:, None]
    assert (rows * a).sum() / a.sum() > (rows * b).sum() / b.sum()     # outer wall of the lower straight is lower
    assert colour_mask(img, R.WINDOW_BOX_COLOR, cos_min=0.99).sum() > 20  # the observation window is marked


def test_periodic_spheres_show_on_both_sides():
    Lx, r = 0.01, 1e-3
    x = np.array([[Lx - 0.5 * r, 0.01, 0.0], [0.005, 0.01, 0.0], [0.3 * r + Lx, 0.02, 0.0]])   # last: unwrapped
    xo, ro, sp = R.periodic_spheres(x, np.full(3, r), Lx, np.array([0, 1, 1], np.int8))
    assert len(xo) == 5 and np.all(ro == r)
    assert np.allclose(np.sort(xo[:, 0]), np.sort([Lx - 0.5 * r, -0.5 * r, 0.005, 0.3 * r, Lx + 0.3 * r]))
    assert sorted(sp.tolist()) == [0, 0, 1, 1, 1]


def test_headless_backend_choice(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("VTK_DEFAULT_OPENGL_WINDOW", raising=False)
    assert R.configure_offscreen() in ("vtkEGLRenderWindow", "vtkOSOpenGLRenderWindow")
    monkeypatch.delenv("VTK_DEFAULT_OPENGL_WINDOW")
    monkeypatch.setattr(R.ctypes.util, "find_library", lambda name: None)
    with pytest.raises(GransegError, match="libegl1 libegl-mesa0 libgl1-mesa-dri"):
        R.configure_offscreen()


def test_unstable_frame_still_renders_and_bad_species_is_named(case, tmp_path):
    scene = window_dict(case)
    run = RunDir.create(tmp_path / "bad", case=case, engine="synthetic", scene=scene)
    x, sp = lattice(case, scene["Lx"])
    x[:3] = np.nan                                    # what an exploded run can leave behind
    rad = np.where(sp == 0, case.species[0].radius, case.species[1].radius)
    run.write_frame(0.0, x, np.zeros_like(x), np.zeros_like(x), sp, rad)
    img = scene_band(load_rgb(R.render_frame(run, 0, out=tmp_path / "b.png", window_size=SIZE)))
    assert colour_mask(img, R.SPECIES_COLORS[0]).mean() > 0.02
    run.write_frame(0.1, np.nan_to_num(x), np.zeros_like(x), np.zeros_like(x), sp + 1, rad)   # species 1, 2
    with pytest.raises(RunDirError, match=r"species values \[2\].*0 = A and 1 = B"):
        R.render_frame(run, 1, out=tmp_path / "c.png", window_size=SIZE)


def test_too_small_picture_is_refused(window_run, tmp_path, capsys):
    assert main(["render", str(window_run.path), "--size", "100x100", "--out", str(tmp_path / "x.png")]) == 2
    assert "height >= 210" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["render", str(window_run.path), "--size", "big"])
    assert exc.value.code == 2 and "--size: expects WIDTHxHEIGHT" in capsys.readouterr().err


def test_run_without_scene_geometry_draws_the_spheres(case, tmp_path):
    run = RunDir.create(tmp_path / "bare", case=case, engine="synthetic", scene={})
    x, sp = lattice(case, 0.02)
    rad = np.where(sp == 0, case.species[0].radius, case.species[1].radius)
    run.write_frame(0.0, x, np.zeros_like(x), np.zeros_like(x), sp, rad)
    img = scene_band(load_rgb(R.render_frame(run, "last", out=tmp_path / "bare.png", window_size=SIZE)))
    assert colour_mask(img, R.SPECIES_COLORS[0]).mean() > 0.03 and colour_mask(img, R.SPECIES_COLORS[1]).mean() > 0.03
    with pytest.raises(GransegError, match="writable path"):
        R.render_frame(run, 0, out=tmp_path / "bare.png" / "sub" / "x.png", window_size=SIZE)
