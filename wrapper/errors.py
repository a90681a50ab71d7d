"""Errors a user can act on. The CLI prints the message of any GransegError and exits with status 2."""


class GransegError(Exception):
    """Base of every error granseg reports to a user (no traceback)."""


class CaseError(GransegError):
    """A case value is invalid: names the field, what is wrong, and the fix."""

    def __init__(self, field, problem, fix=""):
        self.field, self.problem, self.fix = field, problem, fix
        msg = f"case field '{field}': {problem}"
        if fix:
            msg += f" -- fix: {fix}"
        super().__init__(msg)


class EngineNotFound(GransegError):
    """An engine binary is missing."""


class EngineError(GransegError):
    """An engine failed while running (message carries the log excerpt)."""


class RunDirError(GransegError):
    """A run directory is missing, unfinished, empty or of an unknown format."""


class OutputDirError(RunDirError):
    """An output folder cannot be used: it holds files granseg did not write, is the working directory, a file,
    not writable, or already holds a result (without --overwrite)."""


class InstabilityError(GransegError):
    """A run went unstable: names what happened and the setting (knob) to change."""

    def __init__(self, what, knob, advice=""):
        self.what, self.knob = what, knob
        msg = f"run stopped: {what}. Change the setting '{knob}'"
        if advice:
            msg += f" ({advice})"
        super().__init__(msg)


class TheoryError(GransegError):
    """The kinetic-theory solver did not converge or got invalid input."""
