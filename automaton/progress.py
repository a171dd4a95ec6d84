"""A progress display for long commands: one bar per named task on stderr.

taskvet's command lines (``taskvet report``, ``taskvet perception train|eval|...``) share it, so
it lives in the package every other one may import. rich is imported only when the display is
shown.

    >>> with progress_display(False) as progress:   # disabled: a callback that does nothing
    ...     progress("check", 1, 2)
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["ProgressCallback", "progress_display"]

#: ``progress(task, done, total)``: ``task`` names the bar, created on its first call.
ProgressCallback = Callable[[str, float, float], None]


def _ignore(task: str, done: float, total: float) -> None:
    """The callback of a disabled display."""


@contextmanager
def progress_display(enabled: bool = True) -> Iterator[ProgressCallback]:
    """Rich progress bars on stderr (description, bar, done/total, elapsed time), one per task
    name in the order they first report; yields the callback that advances them."""
    if not enabled:
        yield _ignore
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    tasks: dict[str, Any] = {}
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=False,
    ) as bars:

        def advance(task: str, done: float, total: float) -> None:
            if task not in tasks:
                tasks[task] = bars.add_task(task, total=max(total, 1))
            bars.update(tasks[task], completed=done, total=max(total, 1))

        yield advance
