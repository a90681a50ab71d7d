"""The one workflow (granseg.workflow.run_workflow): runs -> profiles -> theory at the measured fractions ->
comparison -> figure, on run directories of synthetic frames; a stage that fails and is recorded leaves out what
depends on it; and engine statistics read through RunStats for old and new records."""
from contextlib import contextmanager

import numpy as np
import pytest

from granseg.analysis.run import run_profiles
from granseg.cases import load_case
from granseg.errors import GransegError, RunDirError
from granseg.rundir import RunDir
from granseg.workflow import run_workflow
from test_analysis_run import write_gas_run


def test_theory_at_the_mean_measured_fractions_comparisons_and_figure(tmp_path):
    write_gas_run(tmp_path / "a", fresh=True, seed=1)
    write_gas_run(tmp_path / "b", fresh=True, seed=2, n=240)
    wf = run_workflow({"a": tmp_path / "a", "b": RunDir.open(tmp_path / "b")}, n_slices=10, theory=True,
                      compare="first", figure=tmp_path / "fig.png")
    pa, pb = wf.profiles["a"], wf.profiles["b"]
    # the typed results are the analysis' meta
    assert pa.nubar == (pa.meta["nubar_A"], pa.meta["nubar_B"]) and pa.engine == "synthetic"
    assert pa.t_from_dagger == pa.meta["t_from_dagger"] and pa.t_to_dagger == pa.meta["t_to_dagger"]
    assert pa.partial is False and pa.knobs_set == {}
    assert pa.nubar[0] > pb.nubar[0]   # fewer spheres in b
    assert wf.theory.source == "measured"
    assert wf.theory.nu == pytest.approx(((pa.nubar[0] + pb.nubar[0]) / 2, (pa.nubar[1] + pb.nubar[1]) / 2),
                                         rel=1e-12)
    assert wf.theory.result.summary["nu_species"] == pytest.approx(wf.theory.nu, rel=1e-12)
    assert set(wf.vs_theory) == {"a", "b"} and list(wf.vs_run) == [("b", "a")]
    table = wf.rms_table()
    assert list(table.reference.unique()) == ["theory", str(pa.meta["run"])]
    assert (table.run == str(tmp_path / "b")).sum() == len(wf.vs_theory["b"]) + len(table[table.reference != "theory"])
    assert wf.figure == tmp_path / "fig.png" and wf.figure.stat().st_size > 10_000
    # profiles given as they are are not recomputed; the theory then needs its case
    with pytest.raises(GransegError, match="case="):
        run_workflow({"a": pa}, theory=True)
    again = run_workflow({"a": pa}, theory=True, case=load_case("test-II"), nu=(0.2, 0.05))
    assert again.profiles["a"] is pa and again.theory.source == "given" and again.theory.nu == (0.2, 0.05)


def test_a_recorded_failure_leaves_out_what_needs_it(tmp_path):
    write_gas_run(tmp_path / "g", fresh=True)
    failed = []

    @contextmanager
    def step(stage, label):
        try:
            yield
        except RunDirError:
            failed.append((stage, label))

    wf = run_workflow({"missing": tmp_path / "nosuch", "g": tmp_path / "g"}, n_slices=10, theory=True,
                      compare=[("g", "missing")], figure=tmp_path / "f.png", step=step)
    assert failed == [("run", "missing")] and list(wf.profiles) == ["g"] and wf.vs_run == {}
    assert wf.theory.nu == pytest.approx(wf.profiles["g"].nubar) and wf.figure is not None
    # no run left: the theory at the case's window fractions, and no figure of nothing
    failed.clear()
    wf = run_workflow({"missing": tmp_path / "nosuch"}, theory=True, case=load_case("test-II"),
                      figure=tmp_path / "none.png", step=step)
    case = load_case("test-II")
    assert failed == [("run", "missing")] and wf.theory.source == "case"
    assert wf.theory.nu == (case.species[0].nu_window, case.species[1].nu_window)
    assert wf.figure is None and not (tmp_path / "none.png").exists()
    assert set(k for k, _ in wf.timings) == {"run", "theory"}


def test_engine_statistics_through_runstats_old_and_new_records(tmp_path):
    from granseg.bench.metrics import engine_speed, run_stats
    g = write_gas_run(tmp_path / "g", n_frames=4)
    old = {"wall_time_s": 2.0, "synthetic_steps": 400, "loop_time_s": 1.5, "n_grains": 300}
    g.update(stats=old)
    st = run_stats(RunDir.open(g.path))
    assert (st.steps, st.engine_wall_s, st.n_spheres) == (400, 1.5, 300)
    sp = engine_speed(RunDir.open(g.path))
    assert sp["steps"] == 400 and sp["particle_steps_per_s"] == pytest.approx(400 * 300 / 2.0)
    # the schema engines write now wins over the old keys
    g.update(stats={**old, "steps": 7, "engine_wall_s": 0.5, "n_spheres": 300})
    st = run_stats(RunDir.open(g.path))
    assert (st.steps, st.engine_wall_s) == (7, 0.5)
    g.update(stats={"wall_time_s": 1.0})
    assert run_stats(RunDir.open(g.path)).steps is None and np.isnan(engine_speed(RunDir.open(g.path))["steps"])
    assert run_profiles(g.path).engine == "synthetic"
