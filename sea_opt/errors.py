"""Error types shared by the library and the command line.

`UserError` is raised for anything a person can fix (a bad file, column, flag or config key).
The CLI prints its message without a traceback and exits with status 2.
"""

from __future__ import annotations


class UserError(ValueError):
    """Bad input from a person: a file, row, column, flag or config key; message names it."""


class ConfigError(UserError):
    """A study config key that is unknown, mistyped, missing or physically impossible."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, caught where the work could be saved; the message says what was written and
    how to continue."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message
