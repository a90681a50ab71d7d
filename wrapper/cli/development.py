"""`granseg development RUN_DIR`: cross-sectional averaged volume fraction along a track run (Fig 3)."""
from __future__ import annotations

from ._common import analysis_out
from .profiles import add_window_arguments, print_notes


def register(sub):
    p = sub.add_parser("development", help="flow development along the track (Fig 3) -> development.csv, .png")
    add_window_arguments(p)
    p.add_argument("--bin-width", type=float, default=10.0, metavar="MM",
                   help="bin length along the channel mid-line [mm] (default 10)")
    p.set_defaults(func=_development)


def _development(args):
    from ..analysis.run import run_development, write_result
    from ..figures import plot_development
    res = run_development(args.run_dir, t_from_dagger=args.t_from, bin_width=args.bin_width * 1e-3,
                          n_blocks=args.blocks, t_to_dagger=args.t_to)
    out = analysis_out(args)
    csv, js = write_result(res, out, "development")
    png = plot_development(res.table, res.meta, out / "development.png")
    t = res.table
    win = t[(t.section == "lower straight") & (t.s >= res.meta["x1"]) & (t.s <= res.meta["x2"])]
    print(f"{res.meta['run']}: {res.meta['n_frames_used']} frames; nu along the loop {t.nu.min():.3f}-"
          f"{t.nu.max():.3f}, in the observation window {win.nu.mean():.3f}" if len(win) else "")
    print_notes(res)
    print(f"wrote {csv}, {js}, {png}")
    return 0
