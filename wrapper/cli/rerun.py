"""`granseg rerun RUN_DIR --out NEW`: rebuild a run from its record alone (same case, engine, scene, seed, settings
and extensions); the reference DEM and serial LIGGGHTS give bit-identical frames."""
from __future__ import annotations


def register(sub):
    p = sub.add_parser("rerun", help="rebuild a run from its record alone into a new run directory (the reference "
                                     "DEM and serial LIGGGHTS reproduce its frames bit for bit)")
    p.add_argument("run_dir", help="run directory written by `granseg run`")
    p.add_argument("--out", required=True, help="new run directory")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run directory granseg wrote")
    p.set_defaults(func=_rerun)


def _rerun(args):
    from ..ensemble import is_ensemble
    from ..errors import GransegError
    if is_ensemble(args.run_dir):
        raise GransegError(f"{args.run_dir} is an ensemble, not one run; fix: rerun one replica (e.g. granseg rerun "
                           f"{args.run_dir}/replica-000 --out NEW), or run the ensemble's command again to finish it")
    from ..rundir import RunDir
    from ..runner import rerun
    src = RunDir.open(args.run_dir)
    rd = rerun(src, args.out, overwrite=args.overwrite)
    print(f"{rd.path}: {rd.status}, {rd.n_frames} frames (rebuilt from {src.path})")
    return 0
