"""The abstraction's vertices and edges: configurations, and ticks between them."""

from __future__ import annotations

from typing import Any, NamedTuple

from automaton.model import Value

INVALID = -1
"""The class of an invalid sample."""


class Config(NamedTuple):
    """A configuration: state index, saturated timer counts, remembered output values.

    ``memory`` has one entry per output: its value where some state holds it or a property
    reads ``prev`` of it, else None.
    """

    state: int
    counts: tuple[int, ...]
    memory: tuple[Value | None, ...]


class Edge(NamedTuple):
    """One tick from a configuration under a class (INVALID for an invalid sample)."""

    cls: int
    target: int  # index of the next configuration
    transition: int  # index in spec.transitions, -1 when the state stayed
    outputs: tuple[Value, ...]


def first_indices(values: list[Any]) -> list[int]:
    """The index of the first occurrence of each distinct value, ascending (in order of
    first appearance)."""
    # In C: a dict filled from the end keeps each value's first index.
    ends = range(len(values) - 1, -1, -1)
    return sorted(dict(zip(reversed(values), ends, strict=True)).values())
