"""Helpers shared by CLI modules (not a command)."""
from __future__ import annotations

from ..errors import GransegError


def add_case_argument(p):
    p.add_argument("case", help="built-in case name (see `granseg cases`) or path to a TOML case file")


def parse_knobs(items):
    """['key=value', ...] -> dict (values stay strings; the engine converts and validates them)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise GransegError(f"--set expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def parse_engine_knobs(items):
    """['ENGINE.KEY=VALUE', ...] -> {engine: {key: value}} (values stay strings; each engine validates them)."""
    out = {}
    for k, v in parse_knobs(items).items():
        if "." not in k:
            raise GransegError(f"--set {k}={v}: give the engine too, e.g. --set reference.{k}={v}")
        eng, key = k.split(".", 1)
        out.setdefault(eng, {})[key] = v
    return out


def analysis_out(args):
    """Folder for an analysis command's outputs: --out-dir (claimed as an output folder: new, empty, or written by
    granseg) or, by default, the run directory itself. Call it after the analysis has succeeded."""
    from pathlib import Path
    if getattr(args, "out_dir", None):
        from ..outdir import claim
        return claim(args.out_dir, "analysis", option="--out-dir")
    return Path(args.run_dir)


def add_execution_arguments(p):
    """--scheduler / --cluster / --workers: where the runs of an ensemble or a sweep go (granseg.execution)."""
    g = p.add_argument_group("execution (Dask)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="address of a running Dask scheduler, e.g. tcp://HOST:8786 (default: a local cluster)")
    g.add_argument("--cluster", default=None, metavar="FILE",
                   help="TOML file describing a batch-system cluster (SLURM, PBS, ...) for dask-jobqueue; see "
                        "docs/ensembles.md")
    g.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: one per core)")


def execution_from(args):
    """The granseg.execution.Execution of parsed --scheduler / --cluster / --workers, checked (and a --scheduler
    reached once), before anything is written."""
    from ..execution import Execution
    return Execution(scheduler=args.scheduler, cluster=args.cluster, workers=args.workers).probe()
