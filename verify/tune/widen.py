"""Every longer timeout at once: the verdicts of a duration parameter's long cells from three
folded graphs instead of one check per cell.

A duration ``P`` compared with one timer (``band > M_tol``) puts the timer's top region at a
count ``c`` that grows with ``P`` (``floor(M_tol / period) + 1``), and each ``c`` is a different
graph. When nothing else compares the timer with a count above ``K`` (``band > 0``: ``K`` is 0),
the counts from ``K + 1`` to ``c - 1`` are alike for every guard and property, and only how many
of them a run passes tells the graphs apart. :class:`~verify.check.abstraction.Widening` folds
them into one count ``w = K + 1``, three ways, each graph built once for every ``c >= K + 3``:

* ``over``: from ``w`` a counting tick goes back to ``w`` and also to the top. Every run of every
  such ``c`` is a run here (with the same labels), so whatever holds on all runs here (an
  invariant, a response, an LTL formula; a trigger that never happens) holds for each ``c``,
  and what no run reaches here is reached for none;
* ``under``: ``w`` is never entered. Every run here is a run of each ``c`` as it is, so a
  counterexample here (a violation, a fair lasso) is one for each ``c``;
* ``pumped``: ``w`` keeps only self-loops, and reaches the top only where it has one: every
  edge here is an edge of each ``c``, so a state, a transition or a target reached here (with
  no ``avoiding``) is reached for each ``c``.

``traps`` (every reachable configuration can reach a final one) is decided on ``over`` too:
it holds for each ``c`` when every configuration of ``over`` reaches a final one using, at
``w``, only the ticks that do not count (which every count in ``[w, c - 1]`` has alike); it
fails when a configuration of ``under`` reaches none in ``over``.

A result that these rules leave open makes the whole family open, and its cells are checked
one by one, as without folding: the folding saves work, never changes a verdict.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Literal

from automaton import Spec, UnsupportedSpecError, compile
from automaton import expr as ex
from automaton.analysis import comparisons, partition
from verify.check.abstraction import INVALID, Abstraction, Edge, Folding
from verify.check.checker import property_result, reaching, results
from verify.check.evaluator import Evaluator
from verify.logic.properties import Property, parse_assumptions, parse_properties
from verify.tune.relations import Relations, abstraction_expressions, spec_at

__all__ = ["Family", "family_of"]

_UPPER = {">", "<="}  # count > floor(P / period): the top region starts at floor + 1
_LOWER = {">=", "<"}  # count >= ceil(P / period): it starts at ceil


def family_of(rel: Relations, param: str) -> Family | None:
    """The folding of ``param``'s long cells, or None when ``param`` is not a duration that
    one timer alone compares with (with one kind of rounding), and nothing else."""
    uses = [(t, op) for t, op, p in rel.timers if p == param]
    if not uses or len({t for t, _op in uses}) != 1:
        return None
    timer = uses[0][0]
    ops = {op for _t, op in uses}
    if not (ops <= _UPPER or ops <= _LOWER):
        return None
    if any(param in thresholds for thresholds in rel.real.values()):
        return None
    if any(p != param and t == timer for t, _op, p in rel.timers):
        return None
    for k, (p, _op, q) in enumerate(rel.exact):
        if param in (p, q) and k not in rel.constraint_only:
            return None
    spec = rel.spec
    others = set(spec.inputs) | set(spec.timers) | set(spec.outputs) | {"state"}
    for e in abstraction_expressions(spec):
        for a, _op, b in comparisons(e):
            names = ex.names(a) | ex.names(b)
            if timer in names and (names - {timer}) & others:
                return None  # the timer against another variable: its counts are not alike
    return Family(rel, param, timer, list(spec.timers).index(timer), ops <= _UPPER)


@dataclass
class Family:
    """The cells of one duration parameter that differ only in where its timer's top region
    starts; :meth:`verdicts` gives their statuses where the folded graphs decide them."""

    rel: Relations
    param: str
    timer: str
    index: int
    upper: bool
    decided: dict[tuple[Any, ...], tuple[int, dict[str, str] | None]] = field(
        default_factory=dict
    )
    graphs: int = 0

    def top(self, value: Fraction) -> int:
        """The count where the timer's top region starts when ``param`` is ``value``."""
        q = value / self.rel.spec.period
        return math.floor(q) + 1 if self.upper else math.ceil(q)

    def key(self, point: Mapping[str, Fraction]) -> tuple[Any, ...]:
        """The abstraction's signature at ``point`` without ``param``'s timer count."""
        sig = self.rel.signature(point, abstraction_only=True)
        return tuple(part for part in sig if not (len(part) == 4 and part[2] == self.param))

    def verdicts(self, point: Mapping[str, Fraction]) -> dict[str, str] | None:
        """Every result's status at ``point`` (by name), or None where the cell must be
        checked itself: its top count is at most ``K + 2``, or the folding left it open."""
        key = self.key(point)
        got = self.decided.get(key)
        if got is None:
            got = self.decided[key] = self._decide(point)
        k, statuses = got
        if statuses is None or self.top(point[self.param]) < k + 3:
            return None
        return statuses

    def _value_at(self, top: int) -> Fraction:
        """A value of ``param`` whose top region starts at count ``top`` (not a multiple of
        the period, where the partition would also cut at the count equal to it)."""
        return (top - Fraction(1, 2)) * self.rel.spec.period

    def _decide(self, point: Mapping[str, Fraction]) -> tuple[int, dict[str, str] | None]:
        far = 1 << 20
        spec = spec_at(self.rel.spec, {**point, self.param: self._value_at(far)})
        mine = [  # the comparisons that cut this timer, alone
            ex.Compare((a, b), (op,))
            for e in abstraction_expressions(spec)
            for a, op, b in comparisons(e)
            if self.timer in ex.names(a) | ex.names(b)
        ]
        _inputs, timers = partition(spec, mine)
        fixed = [c for c in timers[self.index].cuts if c != far]  # the cuts P does not move
        k = max(0, max(fixed, default=0) - 1)
        spec = spec_at(self.rel.spec, {**point, self.param: self._value_at(k + 3)})
        sup = compile(spec)
        properties = [*parse_properties(spec), *parse_assumptions(spec)]
        try:
            folding = Folding(sup, properties, self.index, k + 1)
        except UnsupportedSpecError:
            return k, None  # a fixed cut where the far one was: nothing is folded
        if list(folding.graph("over").timers[self.index].cuts) != [*fixed, k + 3]:
            return k, None
        graphs = _Graphs(spec, folding)
        try:
            return k, graphs.combine()
        finally:
            self.graphs += folding.built


class _Graphs:
    """The three folded graphs of one family (each built when first needed), and the rules
    that read the verdicts of every long timeout from them."""

    def __init__(self, spec: Spec, folding: Folding) -> None:
        self.spec = spec
        self.folding = folding
        self.timer = folding.timer
        self.omega = folding.omega
        self.built: dict[str, tuple[Abstraction, Evaluator]] = {}
        self.properties = {p.name: p for p in parse_properties(spec)}
        self.cache: dict[tuple[str, str], str] = {}

    def graph(self, mode: Literal["over", "under", "pumped"]) -> tuple[Abstraction, Evaluator]:
        got = self.built.get(mode)
        if got is None:
            a = self.folding.graph(mode)
            got = self.built[mode] = (a, Evaluator(a))
        return got

    def status(self, mode: Literal["over", "under", "pumped"], name: str) -> str:
        """The status of property ``name`` on the ``mode`` graph, as ``check`` computes it."""
        key = (mode, name)
        if key not in self.cache:
            a, ev = self.graph(mode)
            self.cache[key] = property_result(self.spec, a, self.properties[name], ev).status
        return self.cache[key]

    def triggered(self, mode: Literal["over", "under", "pumped"], node: ex.Expr) -> bool:
        _a, ev = self.graph(mode)
        return any(any(row) for row in ev.values(node))

    def combine(self) -> dict[str, str] | None:
        """Every result's status for each long timeout, or None when one stays open."""
        a, _ev = self.graph("over")
        out: dict[str, str] = {}
        for r in results(self.spec, a):
            if r.kind == "builtin":
                status = self._builtin(r.name, r.status)
            else:
                status = self._property(self.properties[r.name], r.status)
            if status is None:
                return None
            out[r.name] = status
        return out

    def _builtin(self, name: str, over: str) -> str | None:
        if name == "parameter_constraints":
            return over  # not a graph's: the constraints at the point, as tune reads them
        if name == "unreachable_states":
            a, _ev = self.graph("pumped")
            if len({c.state for c in a.configs}) == len(self.spec.states):
                return "holds"
            return "fails" if over == "fails" else None
        if name == "dead_transitions":
            a, _ev = self.graph("pumped")
            fired = {e.transition for edges in a.edges for e in edges}
            if all(t.index in fired for t in self.spec.transitions):
                return "holds"
            return "fails" if over == "fails" else None
        if name == "output_ranges":
            return "holds" if over == "holds" else None
        if name == "traps":
            return self._traps()
        return None

    def _property(self, p: Property, over: str) -> str | None:
        if p.kind == "invariant":
            if over == "holds":
                return "holds"
            return "fails" if self.status("pumped", p.name) == "fails" else None
        if p.kind == "reachable":
            witness = self.status("under" if "avoiding" in p.parts else "pumped", p.name)
            if witness == "holds":
                return "holds"
            return "fails" if over == "fails" else None
        if p.kind in ("response", "precedence", "leads_to", "ltl"):
            if over == "vacuous":
                return "vacuous"
            if over == "holds":
                trigger = {"response": "if", "leads_to": "if", "precedence": "then"}
                part = trigger.get(p.kind)
                if part is None or self.triggered("pumped", p.parts[part]):
                    return "holds"  # triggered on an edge that every long timeout has
                return None
            return "fails" if self.status("under", p.name) == "fails" else None
        return None

    def _traps(self) -> str | None:
        over, _ev = self.graph("over")
        spec, timer, omega = self.spec, self.timer, self.omega
        finals = {spec.state_names.index(s) for s in spec.final_states}
        if not finals:
            return "holds"
        rule = over.sup.rule
        zero = [0] * len(over.timers)

        def alike(i: int, e: Edge) -> bool:
            """Whether the edge is there alike at every count that ``omega`` stands for."""
            cfg = over.configs[i]
            if cfg.counts[timer] != omega or e.cls == INVALID:
                return True
            return not rule.holding(cfg.state, over.representatives[e.cls], zero)[timer]

        if len(reaching(over, finals, alike)) == len(over.configs):
            return "holds"
        loose = reaching(over, finals)
        under, _ev = self.graph("under")
        index = {c: i for i, c in enumerate(over.configs)}
        if any(index[c] not in loose for c in under.configs):
            return "fails"
        return None
