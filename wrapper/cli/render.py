"""`granseg render RUN_DIR`: off-screen pictures and movies of a run directory (granseg.render)."""
from __future__ import annotations

import argparse
import sys

from ..errors import GransegError


def _size(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        # argparse turns this into a one-line usage error (exit status 2)
        raise argparse.ArgumentTypeError(f"expects WIDTHxHEIGHT in pixels, e.g. 1200x900, got {text!r}") from None
    return w, h


def register(sub):
    p = sub.add_parser(
        "render", help="render a run directory off-screen (PNG picture or GIF/MP4 movie)",
        description="Render one frame of a run directory (any engine) to a PNG, or a range of frames to an animated "
                    "GIF or MP4, off-screen with pyvista: spheres with their radii coloured by species or speed, "
                    "the rods, base planes and side walls, seen through the camera-side glass wall.")
    p.add_argument("run_dir", metavar="RUN_DIR", help="run directory written by `granseg run`")
    p.add_argument("--frame", default="last", metavar="N|last",
                   help="frame index for a picture (negative counts from the end; default: last)")
    p.add_argument("--color", choices=("species", "speed"), default="species",
                   help="colour spheres by species (legend) or by speed |v|/U (scalar bar); default species")
    p.add_argument("--out", metavar="PNG", help="picture path (default RUN_DIR/render/frame_NNNNNN_COLOR.png)")
    p.add_argument("--movie", metavar="OUT.gif|OUT.mp4",
                   help="write a movie instead of a picture (.gif via Pillow, .mp4 needs ffmpeg)")
    p.add_argument("--frames", metavar="A:B[:STEP]", help="frame range of the movie, Python slice style (default all)")
    p.add_argument("--fps", type=float, default=10.0, help="movie frames per second (default 10)")
    p.add_argument("--size", type=_size, metavar="WxH", help="picture size in pixels (default from the scene)")
    p.set_defaults(func=_render)


def _render(args):
    from ..render import render_frame, render_movie
    if args.movie:
        if args.out:
            raise GransegError("give either --out (a picture) or --movie (a movie), not both")
        from tqdm import tqdm
        bar = tqdm(total=None, unit="frame", desc="render", file=sys.stderr, disable=not sys.stderr.isatty())

        def progress(done, total):
            bar.total = total
            bar.update(done - bar.n)

        from ..outdir import out_file
        path = render_movie(args.run_dir, out_file(args.movie, "--movie"), frames=args.frames, color=args.color, fps=args.fps,
                            window_size=args.size, progress=progress)
        bar.close()
        print(f"wrote {path}")
        return 0
    if args.frames:
        raise GransegError("--frames selects a movie's range; add --movie OUT.gif, or use --frame N for a picture")
    from ..outdir import out_file
    path = render_frame(args.run_dir, args.frame, color=args.color, out=out_file(args.out) if args.out else None,
                        window_size=args.size)
    print(f"wrote {path}")
    return 0
