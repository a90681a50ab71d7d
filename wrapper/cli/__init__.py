"""The `granseg` command. Each topic is a module in this package exposing `register(subparsers)`; the
sub-command it registers sets `func(args) -> int` via `set_defaults`. Modules are discovered, so adding a
command never edits this file."""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from ..errors import GransegError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors, like every other granseg error: what is wrong and the fix (exit 2)."""

    def error(self, message):
        print(f"granseg: error: {self.prog}: {message} -- fix: see `{self.prog} --help`", file=sys.stderr)
        sys.exit(2)


def _unknown_options(parser, args, extra):
    """One-line error for arguments the command does not take, suggesting the nearest option names."""
    import difflib
    command = parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and getattr(args, "command", None) in action.choices:
            command = action.choices[args.command]
    known = [o for a in command._actions for o in a.option_strings]
    hints = []
    for word in extra:
        if word.startswith("-"):
            near = difflib.get_close_matches(word.split("=", 1)[0], known, n=1, cutoff=0.6)
            if near:
                hints.append(f"{near[0]} (for {word})")
    fix = f"did you mean {', '.join(hints)}?" if hints else f"see `{command.prog} --help`"
    print(f"granseg: error: {command.prog}: unrecognized arguments: {' '.join(extra)} -- fix: {fix}",
          file=sys.stderr)
    return 2


def build_parser():
    parser = _Parser(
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
    from ..engines.process import signals_interrupt
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        return _unknown_options(parser, args, extra)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    # SIGTERM and SIGHUP (the terminal closing) stop a command like Ctrl-C: the run records "interrupted"
    with signals_interrupt():
        try:
            return int(args.func(args) or 0)
        except GransegError as exc:
            print(f"granseg: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt as exc:
            print(interrupt_message(exc), file=sys.stderr)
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


def interrupt_message(exc):
    """The one line printed for an interrupt: which run was recorded how, the frames kept, and how to go on
    (`granseg extend` only for engines that have it)."""
    # Ctrl-C goes without saying; name SIGTERM / SIGHUP (the signal handlers pass its name)
    from ..engines.process import interrupt_signal
    sig = interrupt_signal(exc)
    head = f"granseg: interrupted{' by ' + sig if sig else ''}"
    run = getattr(exc, "granseg_run", None)
    if run is None:
        return head
    try:
        n = run.n_frames
        times = run.times if n else []
        ts = run.case.time_scale
        kept = f"{n} frame{'' if n == 1 else 's'} kept"
        if n:
            kept += f" (t-dagger {times[0] / ts:.4g} to {times[-1] / ts:.4g})"
        msg = f"{head}: {run.path} recorded as {run.status}; {kept}"
        from ..engines import get_engine
        engine = get_engine(run.record.get("engine", ""))
        can = engine.can_extend(run)
        t_dagger = run.record.get("t_dagger")
        if n and can and t_dagger:
            msg += f"; continue with: granseg extend {run.path} --duration {float(t_dagger):g}"
        elif n:
            msg += "; `granseg profiles` analyses them"
        return msg
    except Exception:   # noqa: BLE001 -- the interrupt is the news; a damaged record must not hide it
        return f"{head}: {run.path}"


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
