"""The reference engine's output on the track fit for the camera: the observed series (the observation region's
spheres at the camera rate, observed/images_NNNNNN.npz) beside full frames at a coarse interval.

Real runs on a reduced track (L = 0.1 m, Z = 12 mm): the camera and the observation-region fractions read from the
observed series equal those read from full frames written at the camera rate by a run on the same stops; the
series holds exactly the region's spheres of every image; `extend` appends to frames and images bit for bit, also
after a kill left a chunk past the last frame; a series asked of the window is refused before anything is written.
"""
import time

import numpy as np
import pandas as pd
import pytest

from granseg.cases import load_case
from granseg.engines.reference import merged_times, observed_mask
from granseg.errors import GransegError, RunDirError
from granseg.geometry import track_scene
from granseg.initial import make_initial_state
from granseg.rundir import RunDir

# denser than tests/test_reference_track.py's bed, so that the camera's strips hold tracked spheres
SMALL = {"cell": {"L": 0.1, "Z": 0.012, "x1": 0.06, "x2": 0.088, "image_width": 0.02},
         "species": {"A": {"nu": 0.15}, "B": {"nu": 0.03}}}


@pytest.fixture(scope="module")
def case():
    return load_case("test-II", SMALL)


@pytest.fixture(scope="module")
def state(case):
    return make_initial_state(case, track_scene(case), seed=3)


@pytest.fixture(scope="module")
def pair(case, state, tmp_path_factory):
    """Two runs of 16 camera periods on the same stops: A writes frames every 8 camera periods and the observed series
    (the defaults' layout), B writes full frames at the camera rate."""
    from granseg.runner import run
    root = tmp_path_factory.mktemp("obs")
    per = 1.0 / case.F
    td = 16 * per / case.time_scale        # 16 camera periods (about t-dagger 1), on both frame grids
    a = run(case, "reference", "track", t_dagger=td, out=root / "a", state=state, progress=False,
            knobs={"output_interval": 8 * per, "vtk": False})
    b = run(case, "reference", "track", t_dagger=td, out=root / "b", state=state, progress=False,
            knobs={"output_interval": per, "observed_interval": 0, "vtk": False})
    return RunDir.open(a.path), RunDir.open(b.path)


def test_camera_on_the_observed_series_equals_full_frames(case, pair):
    from granseg.analysis.observed import observed_fractions
    from granseg.analysis.run import run_camera
    a, b = pair
    assert a.observed_series() is not None and b.observed_series() is None
    ca = run_camera(a.path, t_from_dagger=0.0)
    cb = run_camera(b.path, t_from_dagger=0.0)
    assert ca.meta["source"] == "observed series" and cb.meta["source"] == "frames"
    assert ca.meta["n_images"] == cb.meta["n_images"] == 17
    assert ca.meta["tracked"] == cb.meta["tracked"] > 200 and ca.meta["lost"] == cb.meta["lost"]
    # the same stops give the same trajectory: the statistics are equal exactly, not just within round-off
    pd.testing.assert_frame_equal(ca.table, cb.table, check_exact=True)
    fa, fb = observed_fractions(a.path, t_from_dagger=0.0), observed_fractions(b.path, t_from_dagger=0.0)
    assert fa.n_frames == fb.n_frames == 17
    assert np.array_equal(fa.nu, fb.nu) and np.array_equal(fa.se, fb.se)
    # A's own frames are too sparse for the camera, and say so
    with pytest.raises(RunDirError, match="observed_interval"):
        run_camera(a.path, t_from_dagger=0.0, source="frames")
    with pytest.raises(RunDirError, match="no observed series"):
        run_camera(b.path, t_from_dagger=0.0, source="observed")


def test_series_holds_exactly_the_region_of_every_image(case, pair):
    a, b = pair
    plan = a.record["observed"]
    scene = a.scene
    assert plan["interval_s"] == pytest.approx(1.0 / case.F)
    assert plan["x_lo"] == pytest.approx(scene.x1 - 2 * case.species[1].radius)
    series = a.observed_series()
    assert series.n_chunks == a.n_frames == 3 and series.n_images == plan["n_images"] == 17
    assert series.t_last == a.frame(-1).t
    frames = {round(f.t, 12): f for f in b.iter_frames()}
    for img in series.images():
        fr = min(frames.values(), key=lambda f: abs(f.t - img.t))
        assert abs(fr.t - img.t) < 1e-9 / case.F
        m = observed_mask(plan, fr.x)
        assert np.array_equal(img.id, fr.id[m])
        assert np.allclose(img.x, fr.x[m], rtol=0, atol=1e-12)
        assert np.allclose(img.v, fr.v[m], rtol=1e-6, atol=1e-9)      # float32 on disk
        assert np.array_equal(img.species, fr.species[m])
        assert 30 < img.n < len(fr.x) // 3


KNOBS = {"output_dtdagger": 0.5, "vtk": False}


@pytest.fixture(scope="module")
def straight(case, state, tmp_path_factory):
    """An uninterrupted t-dagger 2 run (5 frames, 33 images)."""
    from granseg.runner import run
    b = run(case, "reference", "track", t_dagger=2.0, out=tmp_path_factory.mktemp("straight") / "b", state=state,
            progress=False, knobs=KNOBS)
    return RunDir.open(b.path)


def _same_as(ra, rb):
    """Frames and images of ra equal those of rb, bit for bit."""
    assert ra.n_frames == rb.n_frames == 5
    sa, sb = ra.observed_series(), rb.observed_series()
    assert sa.n_chunks == sb.n_chunks == 5 and ra.record["observed"]["n_images"] == sb.n_images == 33
    assert np.array_equal(sa.times, sb.times)
    for ia, ib in zip(sa.images(), sb.images()):
        assert ia.t == ib.t and np.array_equal(ia.id, ib.id) and np.array_equal(ia.x, ib.x)
    fa, fb = ra.frame(-1), rb.frame(-1)
    assert np.array_equal(fa.x, fb.x) and np.array_equal(fa.v, fb.v)


def test_extend_appends_frames_and_images_exactly(case, state, straight, tmp_path):
    """t-dagger 1, a stale chunk past the last frame (a kill between writing a chunk and its frame), extend to 2:
    frames and images equal those of an uninterrupted t-dagger 2 run, bit for bit."""
    from granseg.runner import extend, run
    a = run(case, "reference", "track", t_dagger=1.0, out=tmp_path / "a", state=state, progress=False, knobs=KNOBS)
    stale = a.observed_dir / "images_000003.npz"
    stale.write_bytes((a.observed_dir / "images_000002.npz").read_bytes())
    assert RunDir.open(a.path).observed_series().n_chunks == 3     # ignored: frame 3 is not there
    extend(RunDir.open(a.path), 2.0, progress=False)
    _same_as(RunDir.open(a.path), straight)


def test_interrupted_run_keeps_both_series_consistent_and_extends_exactly(case, state, straight, tmp_path):
    """Ctrl-C (SIGINT to this process) once frame 1 is on disk: the record says interrupted and how far the images
    got, every frame has its chunk and no image lies past the last frame; extend then equals the straight run."""
    import os
    import signal
    import threading
    from granseg.runner import extend, run
    out = tmp_path / "i"

    def press_ctrl_c():
        while not (out / "frames" / "frame_000001.npz").exists():
            time.sleep(0.005)
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=press_ctrl_c, daemon=True).start()
    with pytest.raises(KeyboardInterrupt):
        run(case, "reference", "track", t_dagger=2.0, out=out, state=state, progress=False, knobs=KNOBS)
    r = RunDir.open(out)
    assert r.record["status"] == "interrupted" and 2 <= r.n_frames < 5
    series = r.observed_series()
    assert series.n_chunks == r.n_frames == r.record["observed"]["n_chunks"]
    assert series.t_last == r.record["observed"]["t_last"] <= r.frame(-1).t
    assert series.n_images == r.record["observed"]["n_images"]
    extend(r, 2.0, progress=False)
    _same_as(RunDir.open(out), straight)


def test_merged_times_share_a_stop():
    t, is_f, is_i = merged_times([0.0, 0.016, 0.032], np.arange(17) * 0.002, 1e-12)
    assert len(t) == 17 and is_f.sum() == 3 and is_i.all()
    assert t[8] == 0.016 and np.all(np.diff(t) > 0)


def test_observed_series_on_the_window_is_refused(case, tmp_path):
    from granseg.runner import run
    with pytest.raises(GransegError, match="observed_interval.*--scene track"):
        run(case, "reference", "window", t_dagger=0.5, out=tmp_path / "w", progress=False,
            knobs={"observed_interval": 0.002})
    assert not (tmp_path / "w").exists()
