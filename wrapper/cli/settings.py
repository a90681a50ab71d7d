"""`granseg settings [ENGINE]`: every engine setting (`--set KEY=VALUE`) with its default, allowed values, unit and
meaning, printed from the declared schema (wrapper/engines/settings.py)."""
from __future__ import annotations

from ..engines import engine_names


def register(sub):
    p = sub.add_parser("settings", help="list an engine's settings (--set KEY=VALUE): default, range, unit, meaning")
    p.add_argument("engine", nargs="?", choices=engine_names(), help="engine (default: all)")
    p.set_defaults(func=_settings)


def _settings(args):
    from ..engines import get_engine
    for i, name in enumerate([args.engine] if args.engine else engine_names()):
        eng = get_engine(name)
        if i:
            print()
        print(f"{name} settings (granseg run --engine {name} --set KEY=VALUE):")
        print(eng.schema.table())
    return 0
