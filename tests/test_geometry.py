"""Scene geometry and meshes against the paper's numbers (section 4: L = 419 mm, Y = 29 mm, Z = 40 mm,
R_inner = 62 mm, d = 3.2 mm, s = 0 in the curves rising to 1.6 mm, 1.6 mm downstream; eq 21)."""
import math

import numpy as np
import pytest

from granseg.cases import Case, load_case
from granseg.cli import main
from granseg.errors import CaseError, GransegError
from granseg.geometry import loop_frame, spine_distance, stationary_spacing, track_scene, window_scene
from granseg.geometry.mesh import (chain_section_meshes, edge_report, read_stl, scene_meshes, triangle_normals,
                                   write_scene_meshes, write_stl)

MM = 1e-3


@pytest.fixture(scope="module")
def case():
    return load_case("test-I")


@pytest.fixture(scope="module")
def track(case):
    return track_scene(case)


def modified(case, **cell):
    d = case.to_dict()
    d["cell"].update(cell)
    return Case.from_dict(d)


# ------------------------------------------------------------------ window
def test_window_default_length_and_rods(case):
    w = window_scene(case)
    assert w.kind == "window"
    assert w.Lx == pytest.approx(38.4 * MM, abs=1e-12)          # 34 mm rounded to 4 x LCM(3.2, 4.8) mm
    assert (w.Y, w.Z, w.d) == (29 * MM, 40 * MM, 3.2 * MM)
    assert w.chain_pitch == pytest.approx(3.2 * MM) and w.stationary_pitch == pytest.approx(4.8 * MM)
    assert w.n_chain == 12 and w.n_stationary == 8
    assert np.allclose(w.chain_x0, (np.arange(12) + 0.5) * 3.2 * MM)
    assert np.allclose(w.stationary_x, (np.arange(8) + 0.5) * 4.8 * MM)
    assert "38.4 mm" in w.notes and "34 mm" in w.notes
    d = w.to_dict()
    assert d["kind"] == "window" and len(d["chain_x0"]) == 12


@pytest.mark.parametrize("n", [1, 2, 4, 16])
def test_window_periods_are_whole_multiples_of_both_pitches(case, n):
    w = window_scene(case, n_periods=n)
    assert w.Lx == pytest.approx(n * 9.6 * MM, abs=1e-12)
    for p in (w.chain_pitch, w.stationary_pitch):
        assert abs(w.Lx / p - round(w.Lx / p)) < 1e-9
    assert w.n_chain == 3 * n and w.n_stationary == 2 * n


def test_window_chain_motion_wraps(case):
    w = window_scene(case)
    x = w.chain_x(0.5 * w.chain_pitch / w.U)
    assert np.all((x >= 0) & (x < w.Lx))
    assert np.allclose(np.sort(x), np.arange(1, 13) * 3.2 * MM)


def test_window_bad_input(case):
    with pytest.raises(CaseError, match="n_periods"):
        window_scene(case, n_periods=0)
    with pytest.raises(CaseError, match="common multiple"):
        window_scene(modified(case, s_straight=1.2345e-3))


def test_bumpiness_eq21_paper_numbers(case):
    w = window_scene(case)
    r_AB = (1.59 + 1.98) * MM
    assert w.theta_chain == pytest.approx(math.asin(3.2 / (3.2 + 3.57)))
    assert w.theta_stationary == pytest.approx(math.asin(4.8 * MM / (3.2 * MM + r_AB)))
    assert math.degrees(w.theta_stationary) == pytest.approx(45.15, abs=0.01)
    assert math.degrees(w.theta_chain) == pytest.approx(28.21, abs=0.01)


# ------------------------------------------------------------------ track
def test_track_chain_loop_whole_pitches(case, track):
    t = track
    assert t.kind == "track"
    assert t.n_chain * t.chain_pitch == pytest.approx(t.perimeter, rel=1e-12)
    assert t.n_chain == 384
    assert abs(t.Rc - 62 * MM) <= 0.5 * t.chain_pitch / math.pi + 1e-12     # nearest whole count
    assert t.R_outer == pytest.approx(t.Rc + 29 * MM)
    assert "Rc =" in t.notes and "adjusted" in t.notes


def test_track_path_is_continuous_and_unit_speed(track):
    t = track
    s = np.linspace(0.0, t.perimeter, 20001)
    p = t.path_point(s)
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert np.allclose(step, s[1] - s[0], rtol=1e-4)                         # arclength parametrisation
    assert np.allclose(p[0], p[-1], atol=1e-12) and np.allclose(p[0], [0.0, -t.Rc])
    tg = t.path_tangent(s[:-1] + 0.5 * (s[1] - s[0]))
    fd = np.diff(p, axis=0) / (s[1] - s[0])
    assert np.allclose(tg, fd, atol=1e-3)
    assert np.allclose(t.path_point(t.L), [t.L, -t.Rc]) and np.allclose(t.path_tangent(1e-3), [1, 0])
    # upper straight runs -x (counter-clockwise loop seen from +z)
    assert np.allclose(t.path_tangent(t.L + math.pi * t.Rc + 1e-3), [-1, 0])
    rho, _ = spine_distance(p, t.L)
    assert np.allclose(rho, t.Rc)


def test_track_chain_advances_U_t(track):
    t = track
    dt = 0.37 * t.chain_pitch / t.U
    ds = np.mod(t.chain_s(dt) - t.chain_s0, t.perimeter)
    assert np.allclose(ds, t.U * dt)
    xy, tg, nm, reg = t.chain_rods(0.0)
    assert xy.shape == (384, 2) and np.all(np.bincount(reg, minlength=4) > 0)
    lower = reg == 0
    assert np.allclose(xy[lower, 1], -t.Rc) and np.allclose(nm[lower], [0, -1])


def test_stationary_spacing_schedule(case, track):
    t, c = track, case.cell
    st = np.isfinite(t.stationary_xi)
    reg = t.stationary_region
    lower = np.nonzero(reg == 0)[0]
    xi = t.stationary_xi[lower]
    assert np.allclose(t.stationary_xy[lower, 1], -t.R_outer)
    gaps = np.diff(xi) - c.d
    mid = xi[:-1] + 0.5 * np.diff(xi)
    ramp = mid < t.ramp_length
    # ramp: gap = schedule at the gap midpoint, rising monotonically from ~s_curve to ~s_straight
    expect = c.s_curve + (c.s_straight - c.s_curve) * mid[ramp] / t.ramp_length
    assert np.allclose(gaps[ramp], expect, atol=1e-12)
    assert np.all(np.diff(gaps[ramp]) > 0) and gaps[ramp][0] < 0.05 * MM and gaps[ramp][-1] > 1.5 * MM
    assert abs(t.ramp_length - 0.5 * c.L) < 0.2 * 0.5 * c.L
    # downstream: exactly 1.6 mm, including the window and the gap to the next curve
    assert np.allclose(gaps[~ramp], 1.6 * MM, atol=1e-12)
    assert t.stationary_gap[lower[-1]] == pytest.approx(1.6 * MM, abs=1e-12)
    win = (xi > c.x1 - 5 * MM) & (xi < c.x2 + 5 * MM)
    assert np.allclose(np.diff(xi[win]), 4.8 * MM)
    assert t.ramp_length < c.x1
    # nominal schedule helper agrees at the ends
    assert stationary_spacing(0.0, c) == pytest.approx(0.0) and stationary_spacing(0.3, c) == pytest.approx(1.6 * MM)
    # curves: closely spaced (s = 0 rounded up to a whole rod count), never overlapping
    curve = ~st
    assert np.sum(curve) == 2 * t.n_curve_rods
    assert 0 <= t.s_curve_eff < 0.1 * MM
    assert np.allclose(t.stationary_gap[curve][:-1][np.diff(np.nonzero(curve)[0]) == 1], t.s_curve_eff, atol=1e-12)
    assert t.stationary_gap.min() > -1e-12
    # the upper straight mirrors the lower one (flow runs -x there, upstream end at x = L)
    upper = np.nonzero(reg == 2)[0]
    assert np.allclose(t.stationary_xy[upper, 0], c.L - xi) and np.allclose(t.stationary_xy[upper, 1], t.R_outer)
    rho, _ = spine_distance(t.stationary_xy, c.L)
    assert np.allclose(rho, t.R_outer)


def test_track_bumpiness_per_region(case, track):
    th = track.theta
    assert th["straight_downstream"] == pytest.approx(case.theta(1.6 * MM))
    assert th["chain"] == pytest.approx(case.theta(0.0))
    assert th["chain"] <= th["curves"] < th["straight_downstream"]


def test_window_must_lie_in_downstream_half(case):
    with pytest.raises(CaseError, match="downstream half"):
        track_scene(modified(case, x1=0.10, x2=0.134))


def test_loop_frame_regions():
    p, t, n, reg = loop_frame(np.array([0.1, 1.3, 2.0, 3.0]), 1.0, 0.2)
    assert list(reg) == [0, 1, 2, 3]
    assert np.allclose(np.sum(t * n, axis=1), 0.0)


# ------------------------------------------------------------------ meshes
def test_window_meshes_dimensions_normals_and_topology(case):
    w = window_scene(case)
    m = scene_meshes(w)
    assert set(m) == {"chain", "stationary", "side_camera", "side_far"}
    V, F = m["chain"]
    assert np.allclose(V.min(0), [0, w.Y - 0.5 * w.d, -0.5 * w.Z]) and np.allclose(V.max(0), [w.Lx, w.Y, 0.5 * w.Z])
    assert np.all(triangle_normals(V, F)[:, 1] < 0)           # facing the grains, below the chain
    assert len(F) == 2 * 12 * 8                               # 12 touching rods x 8 facets x 2 triangles
    V, F = m["stationary"]
    assert np.allclose(V.min(0), [0, 0, -0.5 * w.Z]) and np.allclose(V.max(0), [w.Lx, 0.5 * w.d, 0.5 * w.Z])
    assert np.all(triangle_normals(V, F)[:, 1] > 0)
    assert np.allclose(triangle_normals(*m["side_camera"])[:, 2], -1)
    assert np.allclose(triangle_normals(*m["side_far"])[:, 2], 1)
    for name in ("chain", "stationary"):
        V, F = m[name]
        rep = edge_report(F)
        assert rep["consistent"] and rep["nonmanifold_edges"] == 0
        # free edges only on the side-wall planes and the periodic planes: a crack-free sheet
        e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        key, cnt = np.unique(np.sort(e, 1), axis=0, return_counts=True)
        bv = V[np.unique(key[cnt == 1])]
        on_edge = (np.abs(np.abs(bv[:, 2]) - 0.5 * w.Z) < 1e-12) | (bv[:, 0] < 1e-12) | (bv[:, 0] > w.Lx - 1e-12)
        assert np.all(on_edge)


def test_window_chain_mesh_wraps_when_moved(case):
    from granseg.geometry.mesh import window_meshes
    w = window_scene(case)
    V, F = window_meshes(w, t=0.3 * w.chain_pitch / w.U)["chain"]
    assert V[:, 0].min() == pytest.approx(0.0, abs=1e-12) and V[:, 0].max() == pytest.approx(w.Lx, abs=1e-12)
    assert edge_report(F)["consistent"]
    assert np.all(triangle_normals(V, F)[:, 1] < 0)


def test_track_meshes_normals_face_grains(track):
    t = track
    m = scene_meshes(t)
    assert set(m) == {"chain_rods", "inner_wall", "stationary", "side_camera", "side_far"}
    for name, sign in (("chain_rods", 1.0), ("inner_wall", 1.0), ("stationary", -1.0)):
        V, F = m[name]
        c = V[F].mean(axis=1)
        _, e = spine_distance(c[:, :2], t.L)
        dots = np.sum(triangle_normals(V, F)[:, :2] * e, axis=1) * sign
        # every facet faces the grains; only slivers bridging 19 um gaps between curve rods are steep
        assert np.all(dots > 0), name
        from granseg.geometry.mesh import triangle_areas
        assert np.all(triangle_areas(V, F)[dots < 0.15] < 1e-6), name
        rep = edge_report(F)
        assert rep["consistent"] and rep["nonmanifold_edges"] == 0
    V, F = m["stationary"]
    rho, _ = spine_distance(V[:, :2], t.L)
    assert rho.max() == pytest.approx(t.R_outer, abs=0.05 * MM) and rho.min() == pytest.approx(t.R_outer - 1.6 * MM, abs=1e-9)
    # closed band: free edges only on the side-wall planes, and those planes cover them
    rep = edge_report(F)
    assert rep["boundary_edges"] == 2 * len(V) // 2
    for side, zs in (("side_camera", 0.5 * t.Z), ("side_far", -0.5 * t.Z)):
        Vs, Fs = m[side]
        assert np.allclose(Vs[:, 2], zs)
        rho_s, _ = spine_distance(Vs[:, :2], t.L)
        assert rho_s.min() < t.Rc - 1e-3 and rho_s.max() > t.R_outer + 1e-3
    V, F = m["chain_rods"]
    assert len(F) == 384 * 8 * 2


def test_chain_sections_partition_the_rods(track):
    secs = chain_section_meshes(track, t=0.0)
    assert list(secs) == ["I", "II", "III", "IV"]
    total = sum(len(F) for _, F in secs.values())
    assert total == 384 * 8 * 2
    V, _ = secs["I"]
    assert np.all((V[:, 0] > -track.d) & (V[:, 0] < track.L + track.d)) and np.all(V[:, 1] < 0)


def test_stl_round_trip(tmp_path, case):
    w = window_scene(case)
    V, F = scene_meshes(w)["stationary"]
    p = tmp_path / "s.stl"
    write_stl(p, V, F)
    V2, F2 = read_stl(p)
    assert len(F2) == len(F)
    a = np.sort(np.round(V[F].reshape(len(F), -1), 7), axis=0)
    b = np.sort(np.round(V2[F2].reshape(len(F2), -1), 7), axis=0)
    assert np.allclose(a, b, atol=1e-7)                         # float32 in the file
    assert np.all(triangle_normals(V2, F2)[:, 1] > 0)           # orientation survives
    with open(p, "rb") as fh:
        head = fh.read(84)
    assert int.from_bytes(head[80:84], "little") == len(F)      # binary STL


def test_cli_mesh_track_writes_checked_stl(tmp_path, capsys):
    assert main(["mesh", "test-I", "--scene", "track", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Rc =" in out and "384" in out
    V, F = read_stl(tmp_path / "test-I_track_stationary.stl")
    t = track_scene(load_case("test-I"))
    assert V[:, 0].min() == pytest.approx(-t.R_outer, abs=1e-6)
    assert V[:, 0].max() == pytest.approx(419 * MM + t.R_outer, abs=1e-6)
    assert V[:, 2].min() == pytest.approx(-20 * MM, abs=1e-7) and V[:, 2].max() == pytest.approx(20 * MM, abs=1e-7)
    assert np.abs(V[:, 1]).max() == pytest.approx(t.R_outer, abs=0.05 * MM)
    V, F = read_stl(tmp_path / "test-I_track_chain_rods.stl")
    assert np.abs(V[:, 1]).max() == pytest.approx(t.Rc + 1.6 * MM, abs=1e-6)
    assert main(["mesh", "test-I", "--scene", "window", "--n-periods", "0", "--out", str(tmp_path)]) == 2


def test_write_scene_meshes_names(tmp_path, case):
    paths = write_scene_meshes(case, window_scene(case), tmp_path)
    assert sorted(p.name for p in paths.values()) == sorted(
        f"test-I_window_{n}.stl" for n in ("chain", "stationary", "side_camera", "side_far"))
    with pytest.raises(GransegError, match="n_arc"):
        scene_meshes(window_scene(case), n_arc=1)


def test_adapter_pieces_match_the_scene(track):
    from granseg.geometry.mesh import chain_rods_mesh, loop_wall_mesh, stationary_rods_mesh
    V, F = stationary_rods_mesh(track, n_seg=6)
    assert len(F) == track.n_stationary * 6 * 2
    c = V[F].mean(axis=1)
    _, e = spine_distance(c[:, :2], track.L)
    assert np.all(np.sum(triangle_normals(V, F)[:, :2] * e, axis=1) < 0)          # face inward, to the grains
    V, F = chain_rods_mesh(track, t=0.0, rods=np.arange(10))
    assert len(F) == 10 * 8 * 2
    for R, facing, sign in ((track.Rc, "out", 1), (track.R_outer, "in", -1)):
        V, F = loop_wall_mesh(track, R, facing=facing)
        rho, e = spine_distance(V[:, :2], track.L)
        assert np.allclose(rho, R)
        c = V[F].mean(axis=1)
        _, e = spine_distance(c[:, :2], track.L)
        assert np.all(sign * np.sum(triangle_normals(V, F)[:, :2] * e, axis=1) > 0.99)
    with pytest.raises(GransegError, match="facing"):
        loop_wall_mesh(track, track.Rc, facing="up")


def test_committed_reference_meshes_match_the_generator():
    """meshes/ holds the generator's window output for every built-in case; regenerate with `granseg mesh CASE
    --scene window --out meshes` when the geometry changes."""
    from pathlib import Path
    from granseg.cases import list_cases
    root = Path(__file__).resolve().parents[1] / "meshes"
    for name, _ in list_cases():
        scene = window_scene(load_case(name))
        for piece, (V, F) in scene_meshes(scene).items():
            path = root / f"{name}_window_{piece}.stl"
            assert path.is_file(), f"{path} missing: run granseg mesh {name} --scene window --out meshes"
            V2, F2 = read_stl(path)
            a = np.sort(np.round(V[F].reshape(len(F), -1), 6), axis=0)
            b = np.sort(np.round(V2[F2].reshape(len(F2), -1), 6), axis=0)
            assert a.shape == b.shape and np.allclose(a, b, atol=2e-6), f"{path} is stale: regenerate it"
