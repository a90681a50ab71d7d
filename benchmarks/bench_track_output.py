"""What the camera's output costs on the whole track (reference DEM): bytes on disk per t-dagger of the full frames
and of the observed series (the observation region at the camera rate, docs/track.md "Output for the camera"),
spheres per image, and the kernel's extra stops (steps, CPU time) against a run without the series.

Both runs go through `granseg.runner.run` (the adapter, as `granseg run CASE --scene track`) from one initial state
(`make_initial_state`, seed 1: a cold start), VTK off, frames every output_dtdagger (the default, 0.5: frames_bytes_per_tdagger assumes it); A with the
observed series (the default), B with `observed_interval=0`, interleaved A B A B when --repeats 2. CPU time is this
process's (time.process_time); the machine may be shared: compare A with B, not with other runs.

    .venv/bin/python benchmarks/bench_track_output.py                  # Test II, t-dagger 1
    .venv/bin/python benchmarks/bench_track_output.py --case test-I
Writes benchmarks/results/track_output_<case>.json.
"""
import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path


def _bytes(folder):
    return sum(p.stat().st_size for p in Path(folder).glob("*.npz")) if Path(folder).exists() else 0


def _one(case, state, t_dagger, out, observed):
    from granseg.rundir import RunDir
    from granseg.runner import run
    knobs = {"vtk": False}
    if not observed:
        knobs["observed_interval"] = 0
    c0, w0 = time.process_time(), time.perf_counter()
    run(case, "reference", "track", t_dagger=t_dagger, out=out, state=state, progress=False, knobs=knobs)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    rd = RunDir.open(out)
    st = rd.record["stats"]
    frames = rd.frames_dir
    row = dict(observed=observed, cpu_s=cpu, wall_s=wall, steps=st.get("steps"), n_frames=rd.n_frames,
               frames_bytes=_bytes(frames), frame_bytes_each=_bytes(frames) / max(1, rd.n_frames))
    # kernel_state.npz is in frames/ too: count the frame files alone
    row["frames_bytes"] = sum(p.stat().st_size for p in frames.glob("frame_*.npz"))
    row["frame_bytes_each"] = row["frames_bytes"] / max(1, rd.n_frames)
    series = rd.observed_series()
    if series is not None:
        sizes = [im.n for im in series.images()]
        row.update(n_images=series.n_images, observed_bytes=_bytes(rd.observed_dir),
                   spheres_per_image_mean=sum(sizes) / len(sizes), spheres_per_image_max=max(sizes))
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", default="test-II")
    ap.add_argument("--tdagger", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    from granseg.cases import load_case
    from granseg.geometry import track_scene
    from granseg.initial import make_initial_state
    case = load_case(args.case)
    scene = track_scene(case)
    t0 = time.perf_counter()
    state = make_initial_state(case, scene, seed=args.seed)
    t_state = time.perf_counter() - t0
    work = Path(tempfile.mkdtemp(prefix="granseg_bench_track_output_"))
    rows = []
    try:
        _one(case, state, 0.01, work / "warm", True)            # numba cache load, not counted
        for r in range(args.repeats):
            for observed in (True, False):
                out = work / f"{'a' if observed else 'b'}{r}"
                rows.append(_one(case, state, args.tdagger, out, observed))
                shutil.rmtree(out)
                print(json.dumps(rows[-1]))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    a = [x for x in rows if x["observed"]]
    b = [x for x in rows if not x["observed"]]
    td = args.tdagger
    summary = dict(
        case=args.case, n_spheres=len(state.x), t_dagger=td, initial_state_s=t_state, camera_F_hz=case.F,
        images_per_tdagger=case.F * case.time_scale,
        # per t-dagger of a long run: per image (chunk overheads included) x images per t-dagger; per frame x
        # frames per t-dagger (a short run's frame and image at t = 0 would count double)
        observed_bytes_per_image=a[0]["observed_bytes"] / a[0]["n_images"],
        observed_bytes_per_tdagger=a[0]["observed_bytes"] / a[0]["n_images"] * case.F * case.time_scale,
        frames_bytes_per_tdagger=a[0]["frame_bytes_each"] / 0.5,
        full_frames_at_camera_rate_bytes_per_tdagger=a[0]["frame_bytes_each"] * case.F * case.time_scale,
        spheres_per_image_mean=a[0]["spheres_per_image_mean"],
        steps_ratio_observed_over_none=sum(x["steps"] for x in a) / sum(x["steps"] for x in b),
        cpu_ratio_observed_over_none=sum(x["cpu_s"] for x in a) / sum(x["cpu_s"] for x in b),
        note="cold start (initial state, not developed flow); the machine was shared: CPU ratios are noisy",
        runs=rows)
    print(json.dumps({k: v for k, v in summary.items() if k != "runs"}, indent=1))
    out = Path(args.out or Path(__file__).parent / "results" / f"track_output_{args.case}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
