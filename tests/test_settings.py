"""The settings schema (wrapper/engines/settings.py) and how engines and the runner use it."""
from __future__ import annotations

import math
import os

import pytest

from granseg.engines import engine_names, get_engine
from granseg.engines.settings import COMMON, Schema, Setting, check_duration, check_seed
from granseg.errors import GransegError

S = Schema("demo", [
    Setting("flag", "bool", True, "a switch"),
    Setting("tol", "float", 0.01, "a tolerance", gt=0, lt=0.5),
    Setting("count", "int", 10, "a count", ge=1),
    Setting("every", "float", None, "an interval", "s", gt=0, optional=True),
    Setting("mode", "choice", "a", "a mode", choices=("a", "b")),
    Setting("g", "vector3", (0.0, 0.0, 0.0), "a vector", "m/s^2"),
])


@pytest.mark.parametrize("word,value", [("true", True), ("TRUE", True), ("1", True), ("yes", True), ("On", True),
                                        ("false", False), ("0", False), ("no", False), ("OFF", False),
                                        (True, True), (False, False), (1, True), (0, False)])
def test_booleans_accept_the_documented_words(word, value):
    assert S.resolve({"flag": word})["flag"] is value


@pytest.mark.parametrize("word", ["maybe", "", "2", "tru", "y", 2, 0.5, None])
def test_other_booleans_are_errors_naming_the_words(word):
    with pytest.raises(GransegError, match=r"'flag'.*true/false, 1/0, yes/no, on/off"):
        S.resolve({"flag": word})


@pytest.mark.parametrize("raw,typed", [("0.2", 0.2), (0.2, 0.2), ("1e-3", 1e-3), (" 0.49 ", 0.49)])
def test_numbers_convert(raw, typed):
    assert S.resolve({"tol": raw})["tol"] == typed


@pytest.mark.parametrize("raw", ["0", 0, "0.5", "-1", "nan", "inf", "-inf", "abc", True, [0.1]])
def test_numbers_outside_the_range_or_not_finite_are_errors(raw):
    with pytest.raises(GransegError, match=r"'tol'.*fix: use e\.g\. --set tol=0\.01"):
        S.resolve({"tol": raw})


def test_integers_must_be_whole_and_come_back_as_int():
    assert S.resolve({"count": "20"})["count"] == 20 and isinstance(S.resolve({"count": "2e1"})["count"], int)
    assert isinstance(S.resolve({"count": 3.0})["count"], int)
    for bad in ("2.5", 2.5, "0", "nan"):
        with pytest.raises(GransegError, match="'count'"):
            S.resolve({"count": bad})


def test_optional_settings_take_none_and_keep_their_range():
    assert S.resolve({})["every"] is None
    assert S.resolve({"every": "none"})["every"] is None
    assert S.resolve({"every": "0.25"})["every"] == 0.25
    with pytest.raises(GransegError, match="'every'.*--set every=none"):
        S.resolve({"every": "0"})


def test_choices_and_vectors():
    assert S.resolve({"mode": "b"})["mode"] == "b"
    with pytest.raises(GransegError, match="'mode'.*a, b"):
        S.resolve({"mode": "c"})
    assert S.resolve({"g": "0, 0.1 0"})["g"] == (0.0, 0.1, 0.0)
    assert S.resolve({"g": [0, 0, -9.81]})["g"] == (0.0, 0.0, -9.81)
    for bad in ("0 1", "0 0 nan", "a b c", 3.0):
        with pytest.raises(GransegError, match="'g'"):
            S.resolve({"g": bad})


def test_unknown_setting_names_the_nearest_and_the_known_ones():
    with pytest.raises(GransegError, match=r"no setting 'tols' \(did you mean 'tol'\?\); known settings: count, every"):
        S.resolve({"tols": 1})
    with pytest.raises(GransegError) as exc:
        S.resolve({"zzzz": 1})
    assert "did you mean" not in str(exc.value)


def test_check_returns_only_the_user_values_typed():
    assert S.check({"flag": "no", "count": "3"}) == {"flag": False, "count": 3}
    assert S.resolve({"flag": "no"}) == {**S.defaults(), "flag": False}


def test_a_setting_declared_twice_differently_is_refused():
    with pytest.raises(ValueError):
        Schema("x", [Setting("a", "int", 1, "one"), Setting("a", "int", 2, "two")])


@pytest.mark.parametrize("name", engine_names())
def test_every_engine_default_passes_its_own_schema_and_is_listed(name):
    eng = get_engine(name)
    resolved = eng.resolve_knobs()
    assert resolved == eng.schema.resolve(eng.schema.defaults())   # defaults are valid and stable
    for s in COMMON:
        assert s.name in resolved
    table = eng.schema.table()
    for s in eng.schema:
        assert s.name in table and s.meaning in table
        assert s.meaning and s.kind


def test_defaults_have_one_home():
    from reference_dem.simulate import OVERLAP_TOLERANCE
    import inspect
    from reference_dem import simulate
    assert get_engine("reference").default_knobs["overlap_tolerance"] == OVERLAP_TOLERANCE == 0.01
    assert inspect.signature(simulate).parameters["overlap_tolerance"].default == OVERLAP_TOLERANCE
    # the settings LIGGGHTS' window and track decks share are declared once (the same objects)
    from granseg.engines import liggghts, liggghts_track
    shared = {s.name: s for s in liggghts.SHARED_SETTINGS}
    for s in liggghts_track.TRACK_SETTINGS:
        if s.name in shared:
            assert s is shared[s.name]


def test_duration_and_seed_checks():
    assert check_duration("2.5") == 2.5 and check_duration(None) is None
    for bad in ("nan", float("inf"), 0, -1, "x"):
        with pytest.raises(GransegError, match="--duration"):
            check_duration(bad)
    assert check_seed(0) == 0
    for bad in (-5, 1.5, True, 2 ** 64):
        with pytest.raises(GransegError, match="--seed"):
            check_seed(bad)


def test_cores_check_and_its_exceptions(monkeypatch):
    eng = get_engine("liggghts")
    cores = os.cpu_count() or 1
    monkeypatch.delenv("GRANSEG_LIGGGHTS_COMMAND", raising=False)
    eng.check_cores({"np": cores})
    with pytest.raises(GransegError, match="--oversubscribe"):
        eng.check_cores({"np": cores + 1})
    eng.check_cores({"np": cores + 1}, oversubscribe=True)
    monkeypatch.setenv("GRANSEG_LIGGGHTS_COMMAND", "srun liggghts")   # the user's own launcher places the ranks
    eng.check_cores({"np": cores + 1})


def test_knobs_set_is_recorded_typed_and_read_back(tmp_path):
    """The record keeps the user's settings as given (typed) next to the resolved ones; analysis reads them."""
    from granseg.analysis.single import _knobs_set
    from granseg.cases import load_case
    from granseg.runner import run
    rd = run(load_case("test-II"), "reference", t_dagger=0.5, out=tmp_path / "r", progress=False,
             knobs={"vtk": "no", "output_dtdagger": "0.25"}, command=["granseg", "run", "--set", "vtk=maybe"])
    assert rd.record["knobs_set"] == {"vtk": False, "output_dtdagger": 0.25}
    assert rd.record["knobs"]["vtk"] is False and rd.record["knobs"]["overlap_tolerance"] == 0.01
    assert _knobs_set(rd.record) == {"vtk": False, "output_dtdagger": 0.25}   # not re-parsed from the command
    assert rd.record["estimate"]["n_spheres"] == rd.record["stats"]["n_spheres"]
    assert rd.record["estimate"]["n_frames"] >= rd.n_frames
    old = {k: v for k, v in rd.record.items() if k != "knobs_set"}   # a run recorded before knobs_set existed
    assert _knobs_set(old) == {}          # analysis does not parse CLI syntax out of the stored command


def test_output_estimate_is_an_upper_bound_of_a_real_run(tmp_path):
    """The reference DEM's output estimate is within a factor 1.5 above what a short run writes."""
    from granseg.cases import load_case
    from granseg.runner import run
    rd = run(load_case("test-II"), "reference", t_dagger=1.0, out=tmp_path / "r", progress=False,
             knobs={"output_dtdagger": "0.1"})
    written = sum(p.stat().st_size for d in (rd.frames_dir, rd.vtk_dir) for p in d.iterdir())
    est = rd.record["estimate"]["output_bytes"]
    assert written <= est <= 1.5 * written, (written, est)
    assert math.isfinite(rd.record["estimate"]["time_s"])


def test_huge_case_is_refused_before_packing_and_large_one_is_announced(tmp_path, capsys):
    from granseg.cases import load_case
    from granseg.runner import build_scene, check_size
    case = load_case("test-II")
    eng = get_engine("reference")
    scene = build_scene(case, "window")
    k = eng.resolve_knobs({"max_spheres": 1000})
    with pytest.raises(GransegError, match="max_spheres"):
        check_size(eng, case, scene, 1001, 1.0, k)
    est = check_size(eng, case, scene, 200_000, 0.01, eng.resolve_knobs())
    line = capsys.readouterr().err.strip()
    assert "200,000 spheres" in line and "memory" in line and "of simulation" in line
    assert est["mem_bytes"] > 0 and est["time_s"] > 0


def test_failure_advice_is_true_for_a_coarse_tolerance(tmp_path):
    """Test II at overlap_tolerance 0.3 stops with overlaps among spheres in contact; the advice must be to lower
    the tolerance (it runs at the default 0.01), not that a smaller step does not cure it."""
    from granseg.cases import load_case
    from granseg.errors import InstabilityError
    from granseg.runner import run
    case = load_case("test-II")
    with pytest.raises(InstabilityError) as exc:
        run(case, "reference", t_dagger=2.0, out=tmp_path / "coarse", progress=False,
            knobs={"overlap_tolerance": "0.3", "vtk": "false"})
    msg = str(exc.value)
    assert "'overlap_tolerance'" in msg and "a smaller step does help" in msg and "does not cure" not in msg
    rd = run(case, "reference", t_dagger=2.0, out=tmp_path / "default", progress=False, knobs={"vtk": "false"})
    assert rd.status == "complete"


def test_failure_advice_at_the_default_tolerance_still_blames_clustering():
    from reference_dem.simulate import FAIL_COLLAPSE, FAIL_OVERLAP, _failure_message
    k = dict(overlap_tolerance=0.01, overlap_fail_factor=4.0, overlap_limit=0.1, collapse_rate=0.3, speed_limit=1.0)
    what, knob, advice = _failure_message(FAIL_OVERLAP, 3, 0.05, k, persistent=0.2)
    assert "clustering" in what and "does not cure" in advice
    what, knob, advice = _failure_message(FAIL_OVERLAP, 3, 0.5, dict(k, overlap_tolerance=0.05), persistent=0.2)
    assert knob == "overlap_tolerance" and "does help" in advice
    what, knob, advice = _failure_message(FAIL_COLLAPSE, 3, 1.0, dict(k, overlap_tolerance=0.05))
    assert knob == "overlap_tolerance" and "lower it" in advice
    assert _failure_message(FAIL_COLLAPSE, 3, 1.0, k)[1] == "collapse_rate"


def test_settings_command_lists_every_setting_from_the_schema(capsys):
    from granseg.cli import main
    assert main(["settings", "liggghts"]) == 0
    out = capsys.readouterr().out
    for s in get_engine("liggghts").schema:
        assert f"  {s.name} " in out and s.meaning in out
    assert "overlap_fraction" in out and "default 0.005" in out and "> 0 and < 0.2" in out
