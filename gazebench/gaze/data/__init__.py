"""Gaze datasets: loaders for real on-disk formats and writers of synthetic data in them.

Every loader reports bad input as a `DatasetError`: a `ValueError` whose message is one line
naming the file (and the line or member) and what is wrong, which the CLI prints and exits 2
on. With `on_error="skip"` a loader counts and logs bad rows or frames instead (`ErrorPolicy`).
"""

from __future__ import annotations

import logging

ON_ERROR_CHOICES = ("raise", "skip")
# Individual warnings after this many are summarised, so a badly broken file cannot flood logs.
_MAX_LOGGED_SKIPS = 20


class DatasetError(ValueError):
    """A missing or malformed dataset file; the message is one line naming file and line."""


class ErrorPolicy:
    """Raise on a bad row or frame (`on_error="raise"`), or count it and log a warning ("skip")."""

    def __init__(self, on_error: str, logger: logging.Logger) -> None:
        if on_error not in ON_ERROR_CHOICES:
            raise ValueError(
                f"on_error must be one of {', '.join(ON_ERROR_CHOICES)}, got {on_error!r}"
            )
        self.on_error = on_error
        self.logger = logger
        self.skipped = 0
        self.reports = 0

    def handle(self, message: str, count: int = 1) -> None:
        """Report one problem that costs `count` rows or frames."""
        if self.on_error == "raise":
            raise DatasetError(message)
        self.skipped += count
        self.reports += 1
        if self.reports <= _MAX_LOGGED_SKIPS:
            self.logger.warning("skipped: %s", message)
        elif self.reports == _MAX_LOGGED_SKIPS + 1:
            self.logger.warning("further problems are skipped without a warning each")


__all__ = ["DatasetError", "ErrorPolicy", "ON_ERROR_CHOICES"]
