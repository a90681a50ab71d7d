"""Engine adapters: one small module per engine, all following `base.Engine`."""
from __future__ import annotations

import importlib

from ..errors import GransegError

#: engine name -> "module:Class"; modules are imported only when used
REGISTRY = {
    "reference": "granseg.engines.reference:ReferenceEngine",
    "liggghts": "granseg.engines.liggghts:LiggghtsEngine",
    "yade": "granseg.engines.yade:YadeEngine",
}


def engine_names():
    return list(REGISTRY)


def get_engine(name):
    """An instance of the named engine adapter."""
    if name not in REGISTRY:
        raise GransegError(f"unknown engine '{name}'; choose one of {', '.join(REGISTRY)}")
    mod, cls = REGISTRY[name].split(":")
    try:
        module = importlib.import_module(mod)
    except ModuleNotFoundError as exc:
        if exc.name == mod:
            raise GransegError(f"engine '{name}' is not available in this build ({mod} missing)") from None
        raise
    return getattr(module, cls)()
