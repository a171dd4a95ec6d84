"""One parameter's axis: the edges where a verdict may change, and the cells between them.

A parameter is exact (a rational, as the spec writes it), but a real input is compared with
its nearest double. So an axis has two kinds of edge:

* an **exact** edge at a rational ``r``: ``v < r`` against ``v >= r`` (``below=False``), or
  ``v <= r`` against ``v > r`` (``below=True``); the two together make ``{r}`` a cell;
* a **double** edge before the double ``o`` ordinals after the nearest double of ``r``: the
  values whose nearest double is below it against those at or above it. In rationals it sits
  at the midpoint between two neighbouring doubles, on the side round-half-to-even puts it.

The reference ``r`` of an edge is a constant or another parameter (then the edge moves with
that parameter's value, and the cells are cylindrical over the parameters before it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction

from automaton.analysis import from_ordinal, ordinal

__all__ = [
    "Bound",
    "Cell",
    "Edge",
    "cells_between",
    "decimal",
    "nearest_double_ordinal",
]


def nearest_double_ordinal(v: Fraction) -> int:
    """The ordinal of the double a real input is compared with for the exact value ``v``."""
    return ordinal(float(v))


def _start_of(o: int) -> tuple[Fraction, bool]:
    """Where the values rounding to double ``o`` begin: ``(m, below)``, ``below`` when ``m``
    itself rounds to the double before."""
    here, before = from_ordinal(o), from_ordinal(o - 1)
    m = (Fraction(here) + Fraction(before)) / 2
    return m, float(m) == before


def decimal(v: Fraction) -> str:
    """The exact decimal of ``v`` ("0.125", "2", "-0.5"); ``"p/q"`` when none is finite."""
    den = v.denominator
    twos = fives = 0
    while den % 2 == 0:
        den //= 2
        twos += 1
    while den % 5 == 0:
        den //= 5
        fives += 1
    if den != 1:
        return f"{v.numerator}/{v.denominator}"
    digits = max(twos, fives)
    scaled = abs(v) * 10**digits
    assert scaled.denominator == 1
    text = str(scaled.numerator).rjust(digits + 1, "0")
    whole, frac = (text[:-digits], text[-digits:].rstrip("0")) if digits else (text, "")
    sign = "-" if v < 0 else ""
    return f"{sign}{whole}.{frac}" if frac else f"{sign}{whole}"


@dataclass(frozen=True, slots=True)
class Edge:
    """A place on an axis where cells meet (see the module docstring)."""

    ref: str  # a decimal constant or a parameter's name
    doubles: int | None = None  # None: exact; k: before the k-th double after ref's
    below: bool = False  # exact edges: ref belongs to the cell below

    def value_of(self, point: Mapping[str, Fraction]) -> Fraction:
        return point[self.ref] if self.ref in point else Fraction(self.ref)

    def position(self, point: Mapping[str, Fraction]) -> tuple[Fraction, bool]:
        """``(m, below)``: the rational where the edge is, and whether m is on its lower side."""
        r = self.value_of(point)
        if self.doubles is None:
            return r, self.below
        return _start_of(nearest_double_ordinal(r) + self.doubles)

    def is_above(self, v: Fraction, point: Mapping[str, Fraction]) -> bool:
        """Whether ``v`` lies on the upper side of the edge."""
        if self.doubles is not None:
            o = nearest_double_ordinal(self.value_of(point)) + self.doubles
            return nearest_double_ordinal(v) >= o
        r = self.value_of(point)
        return v > r if self.below else v >= r


@dataclass(frozen=True, slots=True)
class Bound:
    """One end of a cell on an axis: an edge, or the box's own end (``edge`` None)."""

    edge: Edge | None
    value: Fraction  # the box end, when edge is None (else 0: an edge moves with the point)

    def to_json(self, lower: bool) -> dict[str, object]:
        end = "lo" if lower else "hi"
        if self.edge is None:
            return {end: decimal(self.value), f"{end}_closed": True}
        e = self.edge
        out: dict[str, object] = {end: e.ref}
        if e.doubles is None:
            out[f"{end}_closed"] = (not e.below) if lower else e.below
        else:
            out[f"{end}_closed"] = lower  # lower: from that double on; upper: before it
            out[f"{end}_doubles"] = e.doubles
        return out

    def text(self) -> str:
        if self.edge is None:
            return decimal(self.value)
        e = self.edge
        if e.doubles is None:
            return e.ref
        sign = "+" if e.doubles >= 0 else "-"
        return f"dbl({e.ref}){sign}{abs(e.doubles)}"

    def admits(self, v: Fraction, point: Mapping[str, Fraction], lower: bool) -> bool:
        if self.edge is None:
            return v >= self.value if lower else v <= self.value
        above = self.edge.is_above(v, point)
        return above if lower else not above


@dataclass(frozen=True, slots=True)
class Cell:
    """The values of one parameter between two bounds, and a representative among them."""

    lo: Bound
    hi: Bound
    representative: Fraction

    def contains(self, v: Fraction, point: Mapping[str, Fraction]) -> bool:
        return self.lo.admits(v, point, True) and self.hi.admits(v, point, False)


def cells_between(
    lo: Fraction, hi: Fraction, edges: set[Edge], point: Mapping[str, Fraction]
) -> list[Cell]:
    """The cells of ``[lo, hi]`` cut at ``edges`` (placed where ``point`` puts them)."""
    placed: dict[tuple[Fraction, bool], Edge] = {}
    for e in sorted(edges, key=_naming_order):  # constants name a shared place first
        key = e.position(point)
        m, below = key
        if lo < m < hi or (m == lo and below) or (m == hi and not below):
            placed.setdefault(key, e)
    order = sorted(placed)
    starts: list[tuple[Fraction, bool, Bound]] = [(lo, False, Bound(None, lo))]
    starts += [(m, b, Bound(placed[(m, b)], Fraction(0))) for m, b in order]
    out = []
    for k, (m, below, bound) in enumerate(starts):
        if k + 1 < len(starts):
            m2, below2, bound2 = starts[k + 1]
        else:
            m2, below2, bound2 = hi, True, Bound(None, hi)
        lo_in = not below  # the cell starts at m inclusive unless m belongs below
        if m == m2 and not (lo_in and below2):
            continue
        out.append(Cell(bound, bound2, _representative(m, lo_in, m2, below2)))
    return out


def _naming_order(e: Edge) -> tuple[bool, str, int, bool]:
    return (not _is_number(e.ref), e.ref, -99 if e.doubles is None else e.doubles, e.below)


def _is_number(ref: str) -> bool:
    try:
        Fraction(ref)
    except ValueError:
        return False
    return True


def _representative(lo: Fraction, lo_in: bool, hi: Fraction, hi_in: bool) -> Fraction:
    """A short decimal inside the cell (its only value when the cell is a point)."""
    if lo == hi:
        return lo
    mid = (lo + hi) / 2
    for digits in range(0, 80):
        scale = 10**digits
        for candidate in (Fraction(math.floor(mid * scale), scale), Fraction(round(mid * scale),
                                                                               scale)):
            if lo < candidate < hi:
                return candidate
    return mid
