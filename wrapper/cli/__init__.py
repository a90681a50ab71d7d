"""The `granseg` command. Each topic is a module in this package exposing `register(subparsers)`; the
sub-command it registers sets `func(args) -> int` via `set_defaults`. Modules are discovered, so adding a
command never edits this file."""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from ..errors import GransegError


def build_parser():
    parser = argparse.ArgumentParser(
        prog="granseg",
        description="Granular segregation in the race-track shear cell: cases, meshes, engine runs (reference DEM, "
                    "LIGGGHTS, YADE), profiles, kinetic theory, figures. SI units; case files in TOML.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        if hasattr(module, "register"):
            module.register(sub)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except GransegError as exc:
        print(f"granseg: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("granseg: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        if not exc.filename:
            raise
        # a file-system failure on a path (full disk, permissions, a folder that is a file): one line naming it
        print(f"granseg: error: {exc.filename}: {exc.strerror or exc} -- fix: check that path (free space, "
              "permissions, and that its folders are folders)", file=sys.stderr)
        return 2
    finally:
        from ..outdir import adopt_watched
        adopt_watched()     # list what this command wrote into output folders in their manifests


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
