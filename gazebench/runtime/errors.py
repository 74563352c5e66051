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
