"""User-facing errors: one line, exit code 2, no traceback (DESIGN: users get clear errors)."""

from __future__ import annotations


class GazebenchError(Exception):
    """An error caused by the user's input. The CLI prints it as one line and exits 2."""

    exit_code = 2


class ConfigError(GazebenchError):
    """A config value is invalid. The message names the field and what is allowed."""


class CheckpointError(GazebenchError):
    """A checkpoint is missing, corrupt or of the wrong kind."""


def one_line(message: str) -> str:
    """Collapse a message to one line so an error never spans the terminal."""
    return " ".join(str(message).split())


class TrainingStopped(Exception):
    """A run that cannot go on (a non-finite loss, a failed checkpoint write). Not bad input:
    the CLI prints one line, keeps the run dir with its last good checkpoint, and exits 1."""

    exit_code = 1


class NonFiniteError(TrainingStopped):
    """A loss or gradient became NaN or Inf; the message names the step and the loss term."""


class CheckpointWriteError(TrainingStopped):
    """Writing a checkpoint failed (e.g. ENOSPC); the previous checkpoint is left as it was."""
