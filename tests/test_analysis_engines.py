"""Analysis of a real (short) reference-DEM run of the Test II window: conservation, driven shear, and the virtual
camera representing the interior (section 4)."""

import numpy as np
import pytest

from granseg.analysis import camera_vs_interior, run_camera, run_profiles
from granseg.cases import load_case
from granseg.runner import run


@pytest.fixture(scope="module")
def ref_run(tmp_path_factory):
    case = load_case("test-II")
    out = tmp_path_factory.mktemp("ref") / "win"
    rd = run(case, "reference", scene_kind="window", t_dagger=4.0, out=out,
             knobs={"output_interval": 1.0 / case.F, "vtk": False}, progress=False)
    return case, rd


def test_profiles_of_a_reference_run(ref_run):
    case, rd = ref_run
    res = run_profiles(rd.path, n_slices=16)
    fr = rd.frame(0)
    Lx = rd.scene.Lx
    # every sphere lies between the base planes y = 0 and y = Y: the sliced volume fractions hold all of it
    for s, nub in ((0, res.nubar[0]), (1, res.nubar[1])):
        vol = np.sum(4 / 3 * np.pi * fr.radius[fr.species == s] ** 3)
        assert nub == pytest.approx(vol / (Lx * case.cell.Y * case.cell.Z), rel=1e-9)
    mix = res.table[res.table.species == "mixture"]
    u = mix.u_over_U.values[2:-2]
    assert u[0] < 0.3 and u[-1] > 0.5 and np.all(np.diff(u) > -0.05)    # driven by the chain at y = Y
    assert np.all(mix.sqrtT_over_U.values[2:-2] > 0.01)


def test_camera_of_a_reference_run_represents_the_interior(ref_run):
    case, rd = ref_run
    cam = run_camera(rd.path)
    assert cam.meta["frame_stride"] == 1 and cam.meta["lost_fraction"] < 0.1
    cvi = camera_vs_interior(cam.table, run_profiles(rd.path).table).set_index(["species", "quantity"])
    # the majority species' phi seen through the window follows the interior's (section 4)
    assert cvi.loc[("A", "phi"), "rms_diff"] < 0.15
    assert cvi.loc[("A", "ux_rms_over_U"), "rms_diff"] < 0.05
