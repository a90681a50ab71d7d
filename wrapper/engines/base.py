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
    #: declared settings (list of granseg.engines.settings.Setting); `resolve_knobs` validates through them
    settings: list = []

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

    @property
    def schema(self):
        """The engine's declared settings plus the limits every engine has (granseg.engines.settings)."""
        from .settings import COMMON, merged
        return merged(self.name, self.settings, COMMON)

    @property
    def default_knobs(self):
        return self.schema.defaults()

    def resolve_knobs(self, knobs=None):
        """Every setting, typed: the declared defaults updated by `knobs` (strings from `--set` or Python values),
        each checked against its declaration, then the engine's cross-checks (`check_knobs`). An unknown name is an
        error naming the nearest known one. Everything that can be checked without the case is checked here."""
        k = self.schema.resolve(knobs)
        self.check_knobs(k)
        return k

    def knobs_given(self, knobs=None):
        """The user's settings only, converted and checked (the run record's `knobs_set`)."""
        return self.schema.check(knobs)

    def check_knobs(self, knobs):
        """Checks that involve several settings; raise GransegError naming them. `knobs` is resolved."""

    def uses_own_launcher(self):
        """True when the user gives the engine's command through `command_env` (e.g. srun on a cluster)."""
        return bool(self.command_env and os.environ.get(self.command_env, "").strip())

    def check_cores(self, knobs, oversubscribe=False):
        """Refuse more ranks/threads (setting 'np') than this machine's cores unless `oversubscribe`; no check when
        the user's own launcher is given through `command_env` (it places the ranks)."""
        n = knobs.get("np")
        cores = os.cpu_count() or 1
        if n is None or oversubscribe or self.uses_own_launcher() or int(n) <= cores:
            return
        raise GransegError(f"--np {n} (setting 'np') is more than the {cores} cores of this machine: the ranks would "
                           f"share cores and run slower; fix: use --np {cores} or fewer, or pass --oversubscribe to "
                           f"run anyway (or give your launcher in {self.command_env})")

    def estimate(self, case, scene, n_spheres, duration_s, knobs):
        """Size of a run before it starts: dict with n_frames, output_bytes (frames + VTK files) and, where the
        engine's speed is known, time_s (wall time on one core) and mem_bytes. Engines refine this."""
        return {}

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
