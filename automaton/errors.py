"""Exceptions of taskvet, named after outcomes.

Every error taskvet raises on purpose derives from :class:`TaskvetError`, so a caller (and the
``taskvet`` command) can catch one base and print the message without a traceback. Messages say
what was wrong, echo the bad value, and say what to do next.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = [
    "MissingExtraError",
    "Problem",
    "SpecError",
    "TaskvetError",
    "TraceError",
    "UnsupportedSpecError",
]


class TaskvetError(Exception):
    """Base of every error taskvet raises on purpose."""


class Problem(NamedTuple):
    """One thing wrong with a spec, located in its source.

    ``str(problem)`` renders as ``FILE:LINE:COL: message @ $.path`` (lines and columns from 1).
    """

    file: str
    line: int
    column: int
    path: str
    message: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.column}: {self.message} @ {self.path}"


class SpecError(TaskvetError, ValueError):
    """A spec could not be loaded; :attr:`problems` lists every problem found, in source order."""

    def __init__(self, problems: list[Problem] | tuple[Problem, ...]) -> None:
        self.problems: tuple[Problem, ...] = tuple(
            sorted(problems, key=lambda p: (p.file, p.line, p.column, p.path, p.message))
        )
        n = len(self.problems)
        head = f"{n} problem{'s' if n != 1 else ''} in spec"
        super().__init__(head + ":\n" + "\n".join(str(p) for p in self.problems))


class TraceError(TaskvetError, ValueError):
    """A trace could not be read at all (a missing file, bytes that are not UTF-8).

    A malformed *line* is not an error: it becomes an invalid sample, which the supervisor turns
    into its ``on_invalid`` state.
    """


class MissingExtraError(TaskvetError, ImportError):
    """An optional part of taskvet was asked for, but its extra is not installed.

    The message names what was asked for and the ``pip install 'taskvet[EXTRA]'`` that adds it.
    """

    def __init__(self, what: str, extra: str) -> None:
        self.what = what
        self.extra = extra
        super().__init__(f"{what}; install the extra with: pip install 'taskvet[{extra}]'")


class UnsupportedSpecError(TaskvetError, ValueError):
    """The spec is valid, but an analysis (batch run, abstraction) cannot handle a part of it."""
