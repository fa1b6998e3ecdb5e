"""Errors the user sees: one line that names the file and the problem."""

from __future__ import annotations

import os


class InputError(Exception):
    """Bad input: a file, a key or a value the user has to fix.

    ``str(err)`` is the one-line message shown to the user, ``"FILE: problem"``.
    """

    def __init__(self, problem: str, path: str | os.PathLike | None = None):
        self.problem = " ".join(str(problem).split())
        self.path = None if path is None else os.fspath(path)
        super().__init__(f"{self.path}: {self.problem}" if self.path else self.problem)

    def with_path(self, path: str | os.PathLike) -> InputError:
        """The same problem, attributed to ``path`` if no file was named yet."""
        return self if self.path else InputError(self.problem, path)


class Cancelled(Exception):
    """A long computation was stopped by its caller; nothing was changed."""
