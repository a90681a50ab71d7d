"""The small protocol every engine adapter follows (after ASE's FileIOCalculator).

    write_input(run, case, scene, state, duration_s, knobs)   render deck/script and inputs into run.input_dir
    execute(run, progress)                                     run the engine (external process or in-process)
    read_results(run)                                          convert engine output into run frames, record stats

The command of an external engine can be overridden by an environment variable (`command_env`), e.g.
GRANSEG_LIGGGHTS_COMMAND="mpirun -np 4 liggghts" or "srun liggghts" on a cluster.
"""
from __future__ import annotations

import os
import shlex
import shutil

from ..errors import EngineNotFound, GransegError


class Engine:
    name = ""
    scenes = ("window",)
    command_env = None          # environment variable overriding the command line
    default_command = None      # e.g. "liggghts"
    install_hint = ""           # how to install the binary
    #: tunable settings with their defaults; `resolve_knobs` rejects unknown names
    default_knobs: dict = {}

    # ---- command line ----
    def command(self):
        """The command as a list, from `command_env` if set, else `default_command`."""
        raw = os.environ.get(self.command_env or "", "").strip() or self.default_command
        return shlex.split(raw) if raw else []

    def check_available(self):
        """Raise EngineNotFound (naming the install fix) unless the engine can run here."""
        cmd = self.command()
        if not cmd:
            return
        missing = [c for c in (cmd[0], self.default_command) if c and shutil.which(c) is None]
        if missing:
            via = f" (from ${self.command_env})" if os.environ.get(self.command_env or "") else ""
            raise EngineNotFound(f"engine '{self.name}': command '{missing[0]}'{via} not found on PATH. "
                                 f"Fix: {self.install_hint or 'install it'}"
                                 + (f", or set {self.command_env} to the full command" if self.command_env else ""))

    def version(self):
        """Engine version string for the run record."""
        return ""

    def resolve_knobs(self, knobs=None):
        """Defaults updated by `knobs`; an unknown knob is an error naming the known ones."""
        out = dict(self.default_knobs)
        for k, v in (knobs or {}).items():
            if k not in out:
                raise GransegError(f"engine '{self.name}' has no setting '{k}'; known settings: "
                                   f"{', '.join(sorted(out)) or 'none'}")
            default = out[k]
            if isinstance(default, bool) and isinstance(v, str):
                v = v.lower() in ("1", "true", "yes", "on")
            elif isinstance(default, (int, float)) and not isinstance(default, bool) and isinstance(v, str):
                try:
                    v = type(default)(float(v)) if isinstance(default, int) and float(v).is_integer() else float(v)
                except ValueError:
                    raise GransegError(f"engine '{self.name}' setting '{k}' needs a number, got {v!r}") from None
            out[k] = v
        return out

    def check_scene(self, scene_kind):
        if scene_kind not in self.scenes:
            raise GransegError(f"engine '{self.name}' does not simulate the '{scene_kind}' scene; it supports "
                               f"{', '.join(self.scenes)}")

    # ---- protocol ----
    def write_input(self, run, case, scene, state, duration_s, knobs):
        raise NotImplementedError

    def execute(self, run, progress=True):
        raise NotImplementedError

    def read_results(self, run):
        raise NotImplementedError
