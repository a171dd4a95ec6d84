"""The box of parameter values to tune over: ``NAME=LO:HI`` items, or the spec's constraints.

Without items, every parameter that the spec's ``constraints:`` bound on both sides (through
chains such as ``0 < T_l < T_h < 1``) is tuned over the closure of those bounds; the strict
ends then show as regions where ``parameter_constraints`` fails. A parameter bounded on one
side only keeps its value and is listed in :func:`default_box`'s notes.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Sequence
from fractions import Fraction

from automaton import Spec, TaskvetError
from automaton import expr as ex
from automaton.analysis import Codegen, comparisons

__all__ = ["BoxError", "box_from", "default_box"]

_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\Z")


class BoxError(TaskvetError, ValueError):
    """A ``--param`` item that names no parameter or is not ``NAME=LO:HI``."""


def box_from(spec: Spec, items: Sequence[str]) -> dict[str, tuple[Fraction, Fraction]]:
    """The box of ``--param NAME=LO:HI`` items (decimals, LO <= HI), in their order."""
    box: dict[str, tuple[Fraction, Fraction]] = {}
    for item in items:
        name, sep, rest = item.partition("=")
        name = name.strip()
        lo_text, colon, hi_text = rest.partition(":")
        if not sep or not colon or not name:
            raise BoxError(f"--param {item!r}: write NAME=LO:HI, e.g. --param T_h=0.3:0.95")
        if name not in spec.parameters:
            close = difflib.get_close_matches(name, list(spec.parameters), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            known = ", ".join(spec.parameters) or "none"
            raise BoxError(f"--param {item!r}: {spec.file} has no parameter {name!r}{hint} "
                           f"(its parameters: {known})")
        if name in box:
            raise BoxError(f"--param {item!r}: {name} is given twice")
        bounds = []
        for text in (lo_text.strip(), hi_text.strip()):
            if not _DECIMAL.match(text):
                raise BoxError(f"--param {item!r}: {text!r} is not a decimal number; write "
                               f"{name}=LO:HI with decimals, e.g. {name}=0:1")
            bounds.append(Fraction(text))
        lo, hi = bounds
        if lo > hi:
            raise BoxError(f"--param {item!r}: LO {lo_text.strip()} is above HI "
                           f"{hi_text.strip()}; write {name}={hi_text.strip()}:{lo_text.strip()}")
        box[name] = (lo, hi)
    return box


def default_box(spec: Spec) -> tuple[dict[str, tuple[Fraction, Fraction]], list[str]]:
    """The box the constraints give, and one note per parameter they leave unbounded."""
    gen = Codegen(spec)
    params = list(spec.parameters)
    lower: dict[str, set[Fraction]] = {p: set() for p in params}
    upper: dict[str, set[Fraction]] = {p: set() for p in params}
    below: dict[str, set[str]] = {p: set() for p in params}  # p < q (or <=): q in below[p]
    for e, _text in spec.constraints:
        for a, op, b in comparisons(e):
            if op in (">", ">="):
                a, b = b, a
            elif op not in ("<", "<="):
                continue
            pa = a.id if isinstance(a, ex.Name) and a.id in spec.parameters else None
            pb = b.id if isinstance(b, ex.Name) and b.id in spec.parameters else None
            ca = None if pa or ex.names(a) else Fraction(gen.expr(a).const)
            cb = None if pb or ex.names(b) else Fraction(gen.expr(b).const)
            if pa and pb:
                below[pa].add(pb)
            elif pa and cb is not None:
                upper[pa].add(cb)
            elif pb and ca is not None:
                lower[pb].add(ca)
    for _ in params:  # bounds flow along chains: p < q < 1 bounds p by 1
        for p in params:
            for q in below[p]:
                upper[p] |= upper[q]
                lower[q] |= lower[p]
    box: dict[str, tuple[Fraction, Fraction]] = {}
    notes = []
    for p in params:
        if lower[p] and upper[p]:
            box[p] = (max(lower[p]), min(upper[p]))
        else:
            side = "above" if lower[p] else ("below" if upper[p] else "on either side")
            notes.append(f"{p} keeps its value {spec.parameters[p].value}: the constraints do "
                         f"not bound it {side}; tune it with --param {p}=LO:HI")
    return box, notes
