"""`granseg camera RUN_DIR`: the virtual camera of section 5 -> camera.csv and Fig 4/5-style plots."""
from __future__ import annotations

from ._common import analysis_out
from .profiles import add_window_arguments, print_errors, print_notes


def register(sub):
    p = sub.add_parser("camera", help="virtual camera (section 5): strip statistics like the experiment's images")
    add_window_arguments(p)
    p.add_argument("--strips", type=int, default=10, help="strips across the image (default 10, as the paper)")
    p.add_argument("--depth", type=float, default=None, metavar="MM",
                   help="visibility depth from the window [mm] (default r_AB)")
    p.add_argument("--source", choices=("auto", "observed", "frames"), default="auto",
                   help="what to read: the run's observed series (the observation region at the camera rate, reference "
                        "track runs) when it has one, else its frames (auto, default); or force one")
    p.add_argument("--no-interior", action="store_true",
                   help="do not overlay the interior center-averaged profiles on the plots")
    p.set_defaults(func=_camera)


def _camera(args):
    from ..analysis.run import run_camera, run_profiles, write_result
    from ..figures import plot_camera_fluctuations, plot_camera_phi
    depth = None if args.depth is None else args.depth * 1e-3
    res = run_camera(args.run_dir, t_from_dagger=args.t_from, n_strips=args.strips, depth=depth,
                     n_blocks=args.blocks, t_to_dagger=args.t_to, source=args.source)
    out = analysis_out(args)
    csv, js = write_result(res, out, "camera")
    interior = None
    if not args.no_interior:
        interior = run_profiles(args.run_dir, t_from_dagger=args.t_from, n_blocks=args.blocks,
                                t_to_dagger=args.t_to).table
    p4 = plot_camera_fluctuations(res.table, res.meta, out / "camera_fluctuations.png", interior=interior)
    p5 = plot_camera_phi(res.table, res.meta, out / "camera_phi.png", interior=interior)
    m = res.meta
    if interior is not None:
        from ..analysis.compare import camera_vs_interior
        cvi = camera_vs_interior(res.table, interior)
        print("camera vs interior (section 4: the camera's phi represents the interior):")
        print(cvi.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    what = "image(s) of the observed series" if m.get("source") == "observed series" else "frame(s)"
    print(f"{m['run']}: {m['n_images']} camera images at F = {m['F']:g} Hz (every {m['frame_stride']} {what}), "
          f"{m['tracked']} displacements tracked, {m['lost']} lost (moved more than a radius)")
    print_errors(res, quantities=("area_fraction", "phi", "ux_rms_over_U", "uy_rms_over_U"))
    print_notes(res)
    print(f"wrote {csv}, {js}, {p4}, {p5}")
    return 0
