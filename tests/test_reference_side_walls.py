"""Reference DEM without side walls (Window(side_walls=False), knob `side_walls`): z becomes periodic with period Z.

Real kernel runs, a second each: a sphere flies through z = +-Z/2 untouched and wraps; two spheres touching across
the z boundary collide through the minimum image; the adapter passes the knob to the kernel."""
import math

import numpy as np
import pytest

from reference_dem import Window, simulate

RHO = 1220.0
R = 1.98e-3


def _window(side_walls):
    d = 3.2e-3
    return Window(Lx=8 * (d + 1.6e-3), Y=29e-3, Z=40e-3, d=d, U=0.9, chain_pitch=d,
                  stationary_pitch=d + 1.6e-3, side_walls=side_walls)


def _run(geo, x0, v0, t_end):
    n = len(x0)
    radius = np.full(n, R)
    mass = np.full(n, RHO * 4 / 3 * math.pi * R ** 3)
    wall = np.tile([0.9, 0.2, 0.3], (1, 4, 1))
    return simulate(np.array(x0, float), np.array(v0, float), np.zeros((n, 3)), radius, mass,
                    np.zeros(n, int), geo, np.tile([0.9, 0.1, 0.3], (1, 1, 1)), wall, t_end=t_end,
                    overlap_tolerance=0.01)


def test_periodic_flag_follows_side_walls():
    assert list(_window(True).periodic) == [1, 0, 0]
    assert list(_window(False).periodic) == [1, 0, 1]


@pytest.mark.parametrize("side", [+1, -1])
def test_sphere_passes_through_where_the_wall_was_and_wraps(side):
    v = [0.0, 0.0, side * 0.5]
    x = [0.01, 0.0145, side * (0.5 * 40e-3 - 3 * R)]
    T = 0.04                                   # 20 mm of flight: crosses z = side Z/2 and wraps
    res = _run(_window(False), [x], [v], T)
    assert res.ok, res.message
    assert res.stats["collisions"] == 0
    np.testing.assert_allclose(res.v[0], v, atol=1e-12)
    z_free = x[2] + v[2] * T                   # unwrapped position, beyond the old wall
    assert abs(z_free) > 0.5 * 40e-3
    assert res.x[0, 2] == pytest.approx(z_free - side * 40e-3, abs=1e-12)
    # with the walls the same sphere bounces back off the wall
    res_w = _run(_window(True), [x], [v], T)
    assert res_w.stats["collisions"] == 1 and np.sign(res_w.v[0, 2]) == -side


def test_spheres_collide_across_the_z_boundary():
    Z = 40e-3
    # centres 2R + 1 mm apart through the boundary at z = +-Z/2, approaching through it
    x = [[0.01, 0.0145, 0.5 * Z - R - 0.5e-3], [0.01, 0.0145, -0.5 * Z + R + 0.5e-3]]
    v = [[0.0, 0.0, 0.5], [0.0, 0.0, -0.5]]
    res = _run(_window(False), x, v, 0.003)
    assert res.ok, res.message
    assert res.stats["collisions"] == 1
    assert res.v[0, 2] < 0 < res.v[1, 2]      # head-on, restitution 0.9: both reverse
    assert res.v[0, 2] == pytest.approx(-0.9 * 0.5, rel=1e-9)


def test_adapter_knob_reaches_the_kernel(tmp_path):
    from granseg.cases import load_case
    from granseg.rundir import RunDir
    from granseg.runner import run
    case = load_case("test-II")
    out = run(case, "reference", "window", 0.5, tmp_path / "nowalls",
              knobs={"side_walls": "false", "vtk": False}, seed=1)
    rd = out if isinstance(out, RunDir) else RunDir.open(tmp_path / "nowalls")
    assert rd.record["status"] == "complete"
    assert rd.record["knobs"]["side_walls"] is False
    with pytest.raises(Exception, match="side_wall"):
        from granseg.engines import get_engine
        get_engine("reference").resolve_knobs({"side_wall": True})
