"""The engines cross-check on the whole track (`granseg crosscheck --scene track`, granseg.crosscheck.crosscheck_track).

The comparison of development curves on made-up tables (no engine); then real runs on a reduced track (L = 0.1 m,
Z = 12 mm, a sparse bed: 763 spheres), reference DEM and LIGGGHTS (coarse step, steps_per_contact = 5, so that it
takes seconds) from one initial state for t-dagger 0.5: the two engines agree on the development curve and on the
observation region's velocity profiles, and a LIGGGHTS chain that does not move is caught by the same comparison.
"""
import numpy as np
import pandas as pd
import pytest

from granseg.cli import main
from granseg.crosscheck import compare_development, summarize_development
from granseg.errors import GransegError

SMALL_TOML = """base = "test-II"
[cell]
L = 0.1
Z = 0.012
x1 = 0.06
x2 = 0.088
image_width = 0.02
[species.A]
nu = 0.05
[species.B]
nu = 0.01
"""
LIGGGHTS = ["--set", "liggghts.steps_per_contact=5", "--set", "liggghts.np=1", "--set", "liggghts.vtk=false",
            "--set", "liggghts.output_dtdagger=0.05", "--set", "reference.vtk=false",
            "--set", "reference.output_dtdagger=0.05"]


def _dev(nu, se, s=None):
    n = len(nu)
    s = np.arange(n) * 0.01 if s is None else s
    d = {"s": s, "section": ["lower straight"] * n}
    for q, f in (("nu", 1.0), ("nu_A", 0.8), ("nu_B", 0.2)):
        d[q], d[q + "_se"] = f * np.asarray(nu), f * np.asarray(se)
    return pd.DataFrame(d)


def test_compare_development_in_units_of_the_combined_error():
    rng = np.random.default_rng(0)
    nu, se = 0.3 + 0.01 * rng.standard_normal(40), np.full(40, 0.002)
    same = summarize_development(compare_development(_dev(nu, se), _dev(nu, se)))
    assert same.agree.all() and np.allclose(same.rms_z, 0.0)
    # shifted by 5 combined errors (sqrt(2) * se): rms z = 5, not agreeing
    off = summarize_development(compare_development(_dev(nu + 5 * np.sqrt(2) * se, se), _dev(nu, se)))
    assert np.allclose(off.rms_z, 5.0) and not off.agree.any()
    # bins with no error (never changed) carry no z
    cmp = compare_development(_dev(nu, np.r_[se[:-1], 0.0]), _dev(nu, np.r_[se[:-1], 0.0]))
    assert cmp[cmp.bin == 39].z.isna().all()
    with pytest.raises(GransegError, match="bins"):
        compare_development(_dev(nu, se), _dev(nu[:-1], se[:-1]))


@pytest.mark.liggghts
def test_track_crosscheck_from_one_state_agrees_and_catches_a_stopped_chain(tmp_path, capsys):
    case_file = tmp_path / "small.toml"
    case_file.write_text(SMALL_TOML)
    # the reference kernels compiled (or read from numba's cache) first, as the benchmark does: the cost below is
    # of the stepping, not of a cold JIT compile in this process
    from granseg.cases import load_case
    from granseg.runner import run
    run(load_case(str(case_file)), "reference", "track", t_dagger=0.05, out=tmp_path / "warm", knobs={"vtk": False},
        progress=False)
    out = tmp_path / "cc"
    assert main(["crosscheck", str(case_file), "--scene", "track", "--engines", "reference,liggghts",
                 "--duration", "0.5", "--slices", "8", "--out", str(out), *LIGGGHTS]) == 0
    printed = capsys.readouterr().out
    assert "development curve: liggghts vs reference" in printed and "cost ratio liggghts / reference" in printed
    for name in ("crosscheck_summary.csv", "crosscheck_development.csv", "crosscheck_development_summary.csv",
                 "crosscheck_cost.json", "crosscheck_verdict.txt", "crosscheck.png", "crosscheck_development.png"):
        assert (out / name).is_file(), name
    # one initial state: both runs start from the same spheres
    a, b = (np.load(out / e / "input" / "initial.npz") for e in ("reference", "liggghts"))
    assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["v"], b["v"])
    dev = pd.read_csv(out / "crosscheck_development_summary.csv")
    assert set(dev.quantity) == {"nu", "nu_A", "nu_B"} and dev.agree.all() and (dev.n_points > 10).all()
    prof = pd.read_csv(out / "crosscheck_summary.csv").set_index(["species", "quantity"])
    for q in ("u_over_U", "ux_rms_over_U"):
        assert prof.loc[("mixture", q), "rms_z"] < 2.0
    import json
    cost = json.loads((out / "crosscheck_cost.json").read_text())
    assert cost["reference"]["n_spheres"] == cost["liggghts"]["n_spheres"] == len(a["x"])
    assert all(c["cpu_per_sphere_per_tdagger"] > 0 for c in cost.values())
    # the soft engine's thousands of steps per contact against a handful of hard-sphere steps: clearly dearer
    assert cost["liggghts"]["cpu_per_sphere_per_tdagger"] > 2 * cost["reference"]["cpu_per_sphere_per_tdagger"]

    # the same comparison catches a chain that does not move (the reference run is reused: same inputs)
    from granseg.cases import load_case
    from granseg.crosscheck import crosscheck_track
    knobs = {"reference": {"vtk": False, "output_dtdagger": 0.05},
             "liggghts": {"steps_per_contact": 5, "np": 1, "vtk": False, "output_dtdagger": 0.05, "chain": "static"}}
    res = crosscheck_track(load_case(case_file), ["reference", "liggghts"], 0.5, out, knobs=knobs, n_slices=8,
                           progress=False)
    assert getattr(res.runs["reference"], "reused", False) and not getattr(res.runs["liggghts"], "reused", False)
    summ = res.summary.set_index(["species", "quantity"])
    assert summ.loc[("mixture", "u_over_U"), "rms_z"] > 2.0 and not res.agree
    assert any("beyond 3 errors: u_over_U" in v or "u_over_U [mixture]" in v for v in res.verdict)


def test_track_crosscheck_refuses_bad_options_before_writing(tmp_path):
    out = tmp_path / "x"
    for extra in (["--scene", "track", "--replicas", "2"], ["--scene", "track", "--bin-width", "-1"],
                  ["--scene", "box"], ["--scene", "track", "--engines", "reference,reference"]):
        assert main(["crosscheck", "test-II", "--out", str(out), *extra]) == 2, extra
        assert not out.exists()
