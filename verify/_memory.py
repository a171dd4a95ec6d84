"""Python's cyclic collector held off while a search builds many objects that outlive it."""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


@contextmanager
def collector_paused() -> Iterator[None]:
    """Run the block (or the decorated function) with the cyclic garbage collector off, and
    turn it back on after if it was on. A breadth-first search keeps every edge it makes;
    the collector, started by their number alone, would traverse them again and again and
    free nothing (they form no cycles), for a tenth of a campaign's time. Reference counting
    still frees everything else at once."""
    was_on = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_on:
            gc.enable()
