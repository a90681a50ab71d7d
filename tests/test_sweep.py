"""`granseg sweep`: a 2 x 2 grid with 2 replicas of short reference-window runs on the local Dask cluster, resumed
after one replica is removed; a point that fails at run time is reported and the others go on; --vary parsing and
the headline numbers on known tables."""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from granseg.analysis.headline import NAMES, combine_headlines, headline_of_table, positions
from granseg.errors import GransegError
from granseg.sweep import parse_vary

SHORT = ["--periods", "2", "--duration", "2", "--workers", "2"]


def granseg(args, cwd):
    cmd = [sys.executable, "-c", "import sys; from granseg.cli import main; sys.exit(main())", *args]
    return subprocess.run(cmd, cwd=str(cwd), env=dict(os.environ), capture_output=True, text=True, timeout=600,
                          stdin=subprocess.DEVNULL)


def last_sweep_outcomes(point_dir):
    rec = json.loads((point_dir / "ensemble.json").read_text())
    return [o["status"] for o in [e for e in rec["history"] if e["event"] == "sweep"][-1]["outcomes"]]


def test_sweep_2x2_with_replicas_and_resume(tmp_path):
    args = ["sweep", "test-II", "--vary", "species.B.nu_window=0.03,0.05", "--vary", "pairs.acrylic-acrylic.e=0.9,0.8",
            "--replicas", "2", *SHORT, "--out", "sw"]
    res = granseg(args, tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    out = tmp_path / "sw"
    df = pd.read_csv(out / "results.csv")
    assert len(df) == 4
    assert sorted(zip(df["species.B.nu_window"], df["pairs.acrylic-acrylic.e"])) == \
        [(0.03, 0.8), (0.03, 0.9), (0.05, 0.8), (0.05, 0.9)]
    assert (df.status == "complete").all() and (df.n_replicas == 2).all() and (df.error == "replica").all()
    for n in NAMES:
        assert np.isfinite(df[n]).all(), n
        assert np.isfinite(df["theory_" + n]).all(), n
    assert (df.phi_B_mid_se > 0).all()
    # the mean volume fraction follows the varied composition; the theory is solved at the measured one
    assert (df.groupby("species.B.nu_window").nu_mean.mean().diff().dropna() > 0.01).all()
    assert np.allclose(df.nu_mean, df.theory_nu_mean, rtol=1e-3)
    # between-replica error of the mean of 2 = |a - b| / 2, from the replicas' own profiles
    p0 = out / "points" / df.point[0]
    from granseg.analysis.headline import headline
    from granseg.analysis.run import run_profiles
    h = [headline(run_profiles(p0 / f"replica-00{i}")) for i in (0, 1)]
    assert math.isclose(df.slip_cold_se[0], abs(h[0]["slip_cold"] - h[1]["slip_cold"]) / 2, rel_tol=1e-6)
    for f in ("vs-species.B.nu_window.png", "vs-pairs.acrylic-acrylic.e.png", "map-seg_B.png"):
        assert (out / "plots" / f).stat().st_size > 10_000, f
    # resume: remove one replica; only that one runs again, the other seven are reused
    victim = out / "points" / df.point[1]
    shutil.rmtree(victim / "replica-001")
    res = granseg(args, tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    statuses = {p.name: last_sweep_outcomes(p) for p in (out / "points").iterdir() if p.is_dir()}
    assert statuses.pop(victim.name) == ["reused", "complete"]
    assert all(s == ["reused", "reused"] for s in statuses.values()), statuses
    df2 = pd.read_csv(out / "results.csv")
    keep = df.point != victim.name
    pd.testing.assert_frame_equal(df[keep].reset_index(drop=True), df2[keep].reset_index(drop=True))
    assert df2.status[1] == "complete" and df2.n_replicas[1] == 2
    # another sweep into the same folder is refused before anything is written
    before = sorted((str(p), p.stat().st_mtime_ns) for p in out.rglob("*"))
    other = list(args)
    other[other.index("--replicas") + 1] = "3"
    res = granseg(other, tmp_path)
    assert res.returncode == 2 and "another sweep" in res.stderr, res.stderr[-2000:]
    assert sorted((str(p), p.stat().st_mtime_ns) for p in out.rglob("*")) == before


def test_a_failing_point_is_reported_and_the_others_go_on(tmp_path):
    # speed_limit_U passes every check but stops the run at its first step: the initial speeds are above it
    res = granseg(["sweep", "test-II", "--vary", "speed_limit_U=20,0.01", *SHORT, "--out", "sw"], tmp_path)
    assert res.returncode == 1, res.stderr[-3000:]
    assert "Traceback" not in res.stderr
    assert "p001-speed_limit_U=0.01 not complete" in res.stdout and "speed_limit" in res.stdout
    df = pd.read_csv(tmp_path / "sw" / "results.csv")
    assert list(df.status) == ["complete", "incomplete"]
    assert df.error[0] == "block" and df.n_replicas[0] == 1 and np.isfinite(df.seg_B[0])
    assert df.n_replicas[1] == 0 and np.isnan(df.seg_B[1]) and "failed" in df.notes[1]


def test_parse_vary_types_and_kinds():
    v = parse_vary(["species.B.nu_window=0.03,0.05", "skin=1,1.2", "pairs.acrylic-acrylic.e=0.9"])
    assert [x.kind for x in v] == ["case", "setting", "case"]
    assert v[0].values == [0.03, 0.05] and v[1].values == ["1", "1.2"] and v[2].texts == ["0.9"]
    for bad, word in ((["experiment.U"], "KEY=V1"), (["experiment.U=1,,2"], "empty"), (["experiment.U=1,1"], "twice"),
                      (["experiment.U=1", "experiment.U=2"], "twice"), (["cell=1"], "field"), ([], "--vary")):
        with pytest.raises(GransegError, match=word):
            parse_vary(bad)
    with pytest.raises(GransegError, match="--set"):
        parse_vary(["skin=1,2"], {"skin": "1"})


def _table(n=10):
    """A profiles table: phi_A rising, phi_B falling across the gap, u = y/Y, T = 1 + y/Y; the theory's domain
    (y_th >= 0 up to Y - offset) starts 0.12 Y from each wall."""
    y = (np.arange(n) + 0.5) / n
    rows = []
    for sp, phi in (("A", 0.8 + 0.4 * y), ("B", 1.6 - 1.2 * y), ("mixture", np.full(n, np.nan))):
        d = pd.DataFrame({"slice": np.arange(n), "species": sp, "y_lo": y - 0.5 / n, "y_hi": y + 0.5 / n, "y": y,
                          "y_over_Y": y, "y_th": y - 0.12, "count": 5, "phi": phi, "phi_se": 0.01, "u_over_U": y,
                          "u_over_U_se": 0.02, "T_dagger": 1 + y, "T_dagger_se": 0.1, "nu": 0.3, "nu_se": 0.01})
        rows.append(d)
    t = pd.concat(rows, ignore_index=True)
    return t


def test_headline_picks_the_right_slices():
    t = _table()
    h = headline_of_table(t)
    # the first / last slices wholly inside [0.12, 0.88]: 0.2-0.3 and 0.7-0.8
    assert math.isclose(h["phi_B_cold"], 1.6 - 1.2 * 0.25)
    assert math.isclose(h["phi_A_chain"], 0.8 + 0.4 * 0.75) and math.isclose(h["phi_B_mid"], 1.6 - 1.2 * 0.55)
    assert math.isclose(h["seg_B"], 1.2 * (0.75 - 0.25)) and math.isclose(h["seg_B_se"], 0.01 * math.sqrt(2))
    assert math.isclose(h["slip_cold"], 0.05) and math.isclose(h["slip_chain"], 0.05)
    assert math.isclose(h["T_ratio"], 1.95 / 1.05)
    assert math.isclose(h["T_ratio_se"], 1.95 / 1.05 * math.hypot(0.1 / 1.95, 0.1 / 1.05))
    assert math.isclose(h["nu_mean"], 0.3) and math.isclose(h["nu_mean_se"], 0.01 / math.sqrt(10))
    assert positions(t)["phi_B_cold"] == pytest.approx(0.25)
    # slices too coarse to lie inside: the first / last whose centres do
    coarse = _table(2)
    assert positions(coarse)["phi_A_cold"] == pytest.approx(0.25)
    assert positions(coarse)["phi_A_chain"] == pytest.approx(0.75)
    m, kind = combine_headlines([{**h, "seg_B": 1.0}, {**h, "seg_B": 2.0}, {**h, "seg_B": 3.0}])
    assert kind == "replica" and m["seg_B"] == 2.0 and math.isclose(m["seg_B_se"], 1.0 / math.sqrt(3))
    assert m["slip_cold_se"] == pytest.approx(0.0, abs=1e-15)
    assert combine_headlines([h])[1] == "block"


def test_theory_headline_at_the_simulation_positions():
    from granseg.analysis.headline import theory_headline
    from granseg.cases import load_case
    case = load_case("test-II")
    y = np.linspace(0.2, 0.8, 61)
    th = pd.DataFrame({"y_over_Y": y, "phi_A": y, "phi_B": 2 - y, "u_over_U": y, "T_dagger": 1 + y, "nu": 0.3})
    h = theory_headline(th, case, {"phi_A_cold": 0.1, "phi_B_cold": 0.1, "phi_A_chain": 0.7, "phi_B_chain": 0.7,
                                   "u_cold": 0.3, "u_chain": 0.9, "T_cold": 0.3, "T_chain": 0.7})
    assert set(h) == set(NAMES)
    assert h["phi_A_cold"] == pytest.approx(0.2)          # outside the domain: its edge
    assert h["phi_A_chain"] == pytest.approx(0.7) and h["phi_B_mid"] == pytest.approx(1.5)
    assert h["seg_B"] == pytest.approx(1.8 - 1.3)
    assert h["slip_cold"] == pytest.approx(0.3) and h["slip_chain"] == pytest.approx(0.2)
    assert h["T_ratio"] == pytest.approx(1.7 / 1.3) and h["nu_mean"] == pytest.approx(0.3)
    # default: the domain's edges ((d + r_AB)/2 from the rod-axis planes), within the profile's own range
    edge = 0.5 * (case.cell.d + case.r_AB) / case.cell.Y
    assert theory_headline(th, case)["phi_A_cold"] == pytest.approx(max(edge, 0.2))
