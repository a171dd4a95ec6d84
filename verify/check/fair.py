"""Runs that satisfy assumptions: fair lassos, and the events a monitor sees on them.

A run is infinite. Under assumptions, a property is judged on the runs that satisfy every one
of them, and on those only. For a property whose violation is a finite prefix (an invariant, a
bounded response, a precedence) this means: a violating prefix counts only when it extends to
an infinite run that satisfies the assumptions; for a reachability property, the witness is
such a run. Both are one search: the abstraction times the property's monitor (a
deterministic machine whose step says whether the tick is its *event*: a violation, or the
target reached), then a lasso of that product that satisfies ``F event`` and the assumptions
(:func:`fair_lasso`). A lasso is a concrete run: its prefix and its loop replay through the
supervisor, and repeating the loop satisfies every assumption.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from automaton import expr as ex
from verify.check.abstraction import Abstraction, Edge
from verify.check.lasso import Lasso, lasso
from verify.logic.ltl import TRUE, Atom, Binary, Formula, Unary, state_formula
from verify.logic.properties import Assumption

__all__ = [
    "EVENT",
    "FairSplit",
    "MonitorStep",
    "Monitored",
    "fair_event",
    "fair_lasso",
    "monitored",
    "satisfiable",
    "split",
]

EVENT = Atom("the property's event", ex.Name("<event>"))
"""The atom that is true on the tick where the monitor of :func:`fair_event` sees its event."""

MonitorStep = Callable[[Any, int, int], tuple[Any, bool]]
"""``step(memory, configuration, edge index)``: the next memory and whether the tick is the
monitor's event."""

AtomValues = Callable[[Atom, int], Sequence[bool]]


class FairSplit(NamedTuple):
    """Assumptions sorted by how the lasso search uses them."""

    justice: list[Formula]  # G F p: the loop has a tick where p holds
    persistence: list[Formula]  # F G p: every tick of the loop has p
    conjoined: list[Formula]  # the others, in order: part of the formula searched
    responses: list[tuple[Formula, Formula]]  # those of the form G (p -> F q), as (p, q)
    rest: list[Formula]  # the conjoined ones that are not responses


def split(assumptions: Sequence[Assumption]) -> FairSplit:
    """Justice (``G F p``) and persistence (``F G p``) over state formulas become loop
    conditions; every other assumption is conjoined with the formula searched."""
    out = FairSplit([], [], [], [], [])
    for x in assumptions:
        f = x.formula
        inner = f.arg.arg if isinstance(f, Unary) and isinstance(f.arg, Unary) else None
        if inner is not None and state_formula(inner) and (f.op, f.arg.op) == ("G", "F"):
            out.justice.append(inner)
        elif inner is not None and state_formula(inner) and (f.op, f.arg.op) == ("F", "G"):
            out.persistence.append(inner)
        else:
            out.conjoined.append(f)
            pair = _response_pair(f)
            if pair is None:
                out.rest.append(f)
            else:
                out.responses.append(pair)
    return out


def _response_pair(f: Any) -> tuple[Any, Any] | None:
    """``(p, q)`` when ``f`` is ``G (p -> F q)`` with state formulas p and q."""
    if not (isinstance(f, Unary) and f.op == "G" and isinstance(f.arg, Binary)):
        return None
    body = f.arg
    if body.op != "->" or not state_formula(body.left):
        return None
    right = body.right
    if isinstance(right, Unary) and right.op == "F" and state_formula(right.arg):
        return body.left, right.arg
    return None


def fair_lasso(
    a: Abstraction,
    formula: Formula,
    atom_values: AtomValues,
    assumptions: Sequence[Assumption],
) -> Lasso | None:
    """The shortest lasso of a run of ``a`` that satisfies ``formula`` and every assumption;
    None when there is none."""
    s = split(assumptions)
    target = formula
    for f in s.conjoined:
        target = Binary("and", f, target)
    if s.responses:
        # First with each G (p -> F q) as a loop condition: more runs than the assumption
        # allows, so no lasso proves there is none; a lasso is confirmed by the exact search.
        loose = formula
        for f in s.rest:
            loose = Binary("and", f, loose)
        if lasso(a, loose, atom_values, s.justice, s.persistence, s.responses) is None:
            return None
    return lasso(a, target, atom_values, s.justice, s.persistence)


class _Done:
    """The memory of a monitor after its event: nothing more to see."""

    def __repr__(self) -> str:
        return "DONE"


_DONE = _Done()


class Monitored(NamedTuple):
    """The abstraction times a monitor: one configuration per (configuration, memory)."""

    product: Abstraction
    base: list[int]  # the configuration of ``a`` each product configuration stands for
    events: list[list[bool]]  # per product configuration and edge: the monitor's event


def monitored(a: Abstraction, start: Any, step: MonitorStep) -> Monitored:
    """The reachable part of ``a`` times the monitor ``step`` started at ``start``,
    breadth-first; after its event the monitor stops (its memory is done)."""
    index: dict[tuple[int, Any], int] = {(0, start): 0}
    nodes: list[tuple[int, Any]] = [(0, start)]
    edges: list[list[Edge]] = []
    events: list[list[bool]] = []
    parent: list[tuple[int, int]] = [(-1, -1)]
    queue = deque([0])
    while queue:
        n = queue.popleft()
        cfg, memory = nodes[n]
        out: list[Edge] = []
        seen: list[bool] = []
        for k, edge in enumerate(a.edges[cfg]):
            m2, event = (_DONE, False) if memory is _DONE else step(memory, cfg, k)
            key = (edge.target, _DONE if event else m2)
            if key not in index:
                index[key] = len(nodes)
                nodes.append(key)
                parent.append((n, k))
                queue.append(index[key])
            out.append(edge._replace(target=index[key]))
            seen.append(event)
        edges.append(out)
        events.append(seen)
    base = [cfg for cfg, _ in nodes]
    product = dataclasses.replace(
        a,
        configs=[a.configs[b] for b in base],
        edges=edges,
        parent=parent,
        work=None,
        origin=None,
        patch=None,
    )
    return Monitored(product, base, events)


def fair_event(
    a: Abstraction,
    start: Any,
    step: MonitorStep,
    atom_values: AtomValues,
    assumptions: Sequence[Assumption],
) -> tuple[Lasso, int] | None:
    """The shortest lasso of a run that satisfies every assumption and on which the monitor
    ``step`` (from ``start``) sees its event, with the tick of that event; None when no such
    run exists. ``atom_values`` gives the atoms of ``a``'s configurations."""
    m = monitored(a, start, step)

    def values(atom: Atom, node: int) -> Sequence[bool]:
        return m.events[node] if atom == EVENT else atom_values(atom, m.base[node])

    found = fair_lasso(m.product, Unary("F", EVENT), values, assumptions)
    if found is None:
        return None
    path, _loop = found
    edges = m.product.edges
    tick = next(k for k, (n, edge) in enumerate(path) if m.events[n][edges[n].index(edge)])
    return found, tick


def satisfiable(
    a: Abstraction, atom_values: AtomValues, assumptions: Sequence[Assumption]
) -> Lasso | None:
    """A lasso of a run that satisfies every assumption, or None when no run does."""
    return fair_lasso(a, TRUE, atom_values, assumptions)
