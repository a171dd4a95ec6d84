"""The ``risk:`` section of a spec (the risk matrix) and a requirement's ``control:``.

    risk:
      probabilities: [improbable, remote, occasional, probable, frequent]  # least first
      matrix:                     # one row per severity, one risk level per probability
        negligible:   [low, low, low, low, medium]
        ...
      acceptable: [low]           # risk levels acceptable without further control

Read by the loader's builder, whose helpers report every problem at FILE:LINE:COL.
"""

from __future__ import annotations

import difflib
from typing import Protocol

from ._source import Node
from .model import RISK_CONTROLS, SEVERITIES, RiskControl, RiskMatrix


class _Builder(Protocol):
    def err(self, node: Node | str, message: str, offset: int = 0) -> None: ...
    def mapping(self, node: Node | None, what: str) -> dict[str, Node] | None: ...
    def keys(self, node: Node, allowed: tuple[str, ...], what: str) -> None: ...
    def listing(self, node: Node | None, what: str) -> list[Node]: ...


def _closest(word: str, options: tuple[str, ...] | list[str]) -> str | None:
    close = difflib.get_close_matches(word, list(options), n=1)
    if close:
        return close[0]
    stem = word[:5].lower()
    return next((o for o in options if len(stem) == 5 and o.lower().startswith(stem)), None)


def _near(word: str, options: tuple[str, ...] | list[str]) -> str:
    close = _closest(word, options)
    return f" (did you mean {close!r}?)" if close else ""


def _words(
    b: _Builder, node: Node | None, parent: Node, what: str, *, distinct: bool = True
) -> list[str] | None:
    """A non-empty list of words (``distinct``: each once), or None after saying why not."""
    if node is None:
        b.err(parent, f"{what} is missing: write a list such as [low, medium, high]")
        return None
    items = b.listing(node, what)
    if not items:
        if node.kind == "list" or node.value is None:
            b.err(node, f"{what} must list at least one level")
        return None
    out: list[str] = []
    for item in items:
        if not isinstance(item.value, str) or not item.value.strip():
            b.err(item, f"{what}: a level is a word, got {item.value!r}")
            return None
        if distinct and item.value in out:
            b.err(item, f"{what} lists {item.value!r} twice")
            return None
        out.append(item.value)
    return out


def risk_matrix(b: _Builder, node: Node | None) -> RiskMatrix | None:
    """``risk: {probabilities, matrix, acceptable}``; None when absent or wrong."""
    if node is None:
        return None
    fields = b.mapping(node, "risk")
    if fields is None:
        return None
    b.keys(node, ("probabilities", "matrix", "acceptable"), "risk")
    probabilities = _words(b, fields.get("probabilities"), node, "risk probabilities")
    rows = fields.get("matrix")
    levels: dict[str, tuple[str, ...]] = {}
    if rows is None:
        b.err(node, "risk needs 'matrix:' (one row of risk levels per severity)")
    else:
        given = b.mapping(rows, "risk matrix") or {}
        meant: set[str] = set()  # a misspelt severity is one mistake, not also a missing row
        for severity, row in given.items():
            if severity not in SEVERITIES:
                meant.add(_closest(severity, SEVERITIES) or "")
                b.err(row, f"risk matrix: {severity!r} is not a severity"
                      f"{_near(severity, SEVERITIES)} (severities: {', '.join(SEVERITIES)})")
                continue
            words = _words(b, row, rows, f"risk matrix row {severity}", distinct=False)
            if words is None or probabilities is None:
                continue
            if len(words) != len(probabilities):
                b.err(row, f"risk matrix row {severity} has {len(words)} levels, one per "
                      f"probability needs {len(probabilities)} ({', '.join(probabilities)})")
                continue
            levels[severity] = tuple(words)
        missing = [s for s in SEVERITIES if s not in given and s not in meant]
        if given and missing:
            b.err(rows, f"risk matrix needs a row for every severity; missing: "
                  f"{', '.join(missing)}")
    known = sorted({w for row in levels.values() for w in row})
    acceptable = _words(b, fields.get("acceptable"), node, "risk acceptable")
    for item in b.listing(fields.get("acceptable"), "risk acceptable") if acceptable else []:
        if known and item.value not in known:
            b.err(item, f"risk acceptable: {item.value!r} is not a level of the matrix"
                  f"{_near(str(item.value), known)} (levels: {', '.join(known)})")
            acceptable = None
    if probabilities is None or acceptable is None or len(levels) != len(SEVERITIES):
        return None
    return RiskMatrix(tuple(probabilities), levels, tuple(acceptable))


def risk_control(b: _Builder, node: Node | None, what: str) -> RiskControl | None:
    """A requirement's ``control:``, one of :data:`RISK_CONTROLS` (None when absent)."""
    if node is None:
        return None
    for kind in RISK_CONTROLS:
        if node.kind == "scalar" and node.value == kind:
            return kind
    word = node.value if isinstance(node.value, str) else ""
    b.err(node, f"{what} control must be one of {', '.join(RISK_CONTROLS)}, got {node.value!r}"
          f"{_near(word, RISK_CONTROLS) if word else ''}")
    return None
