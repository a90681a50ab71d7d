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
