"""Where a spec's abstraction can change as its parameters move, and what it is at a point.

The abstraction ``taskvet check`` builds is fixed by three things that parameters reach:

* for each real input, the order of the doubles it is compared with (the cuts of
  :func:`automaton.analysis.partition`), including which of them coincide; a parameter ``P`` in
  ``x OP P`` cuts ``x`` at the nearest double of ``P`` and the double after it;
* for each timer, the tick counts it is compared with: ``band > M_tol`` is
  ``count > floor(M_tol / period)``, which changes where ``M_tol`` crosses a multiple of the
  period;
* comparisons among parameters and constants (in guards they fold to true or false; in
  ``constraints`` they are the built-in check).

:class:`Relations` collects those comparisons, the edges they put on each parameter's axis,
and :meth:`Relations.signature` computes, at a point, a value that is equal at two points
exactly when the abstractions are the same graph (so the verdicts are the same).

A tuned parameter must appear as a whole side of its comparisons, against a bare real input,
a bare timer, or parameters and constants; anything else (``x / 4 + P > 0.3``, an output
computed from ``P``) is refused with :class:`~automaton.UnsupportedSpecError`, naming it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

from automaton import Spec, UnsupportedSpecError
from automaton import expr as ex
from automaton.analysis import Codegen, comparisons, partition
from automaton.model import Parameter, RealDomain
from verify.logic.propcode import output_expr, substitute_outputs
from verify.logic.properties import (
    Assumption,
    Property,
    parse_assumptions,
    parse_properties,
    property_expressions,
)
from verify.tune.axes import Edge, decimal

__all__ = ["Relations", "relations", "spec_at"]

_NEAR = range(-2, 4)  # double edges around a cut: every way two cuts can coincide or abut
_PROJECTED = range(-5, 6)  # around another parameter's edge, its offsets included


def spec_at(spec: Spec, point: Mapping[str, Fraction]) -> Spec:
    """``spec`` with the parameters in ``point`` set to those exact values."""
    parameters = dict(spec.parameters)
    for name, value in point.items():
        parameters[name] = Parameter(name, value)
    return dataclasses.replace(spec, parameters=parameters)


def abstraction_expressions(spec: Spec) -> list[ex.Expr]:
    """The expressions whose comparisons ``taskvet check``'s abstraction partitions by."""
    exprs: list[ex.Expr] = [t.when for t in spec.transitions]
    exprs += [t.while_ for t in spec.timers.values()]
    parsed: list[Property | Assumption] = [*parse_properties(spec), *parse_assumptions(spec)]
    prop_exprs = [e for p in parsed for e in property_expressions(p)]
    for state in spec.states.values():
        values = {}
        for name, value in state.outputs.items():
            e = output_expr(value)
            if e is not None:
                values[name] = e
        exprs += [substitute_outputs(e, values) for e in prop_exprs]
    return exprs


@dataclass
class Relations:
    """The comparisons that reach the tuned parameters, and the edges they put on each axis."""

    spec: Spec
    order: tuple[str, ...]  # tuned parameters, cylinder order
    real: dict[str, list[str]] = field(default_factory=dict)  # input -> tuned thresholds
    fixed_cuts: dict[str, tuple[float, ...]] = field(default_factory=dict)  # input -> cuts
    domains: dict[str, tuple[float, float]] = field(default_factory=dict)
    timers: list[tuple[str, str, str]] = field(default_factory=list)  # (timer, op, P)
    exact: list[tuple[str, str, str]] = field(default_factory=list)  # (P, op, Q or decimal)
    constraint_only: set[int] = field(default_factory=set)  # indices into exact
    edges: dict[str, set[Edge]] = field(default_factory=dict)
    groups: list[tuple[str, ...]] = field(default_factory=list)

    def value(self, ref: str, point: Mapping[str, Fraction]) -> Fraction:
        if ref in point:
            return point[ref]
        if ref in self.spec.parameters:
            return self.spec.parameters[ref].value
        return Fraction(ref)

    def cuts_at(self, name: str, point: Mapping[str, Fraction]) -> tuple[float, ...]:
        """The cuts of real input ``name`` at ``point`` (as the abstraction's partition)."""
        lo, hi = self.domains[name]
        cuts = set(self.fixed_cuts[name])
        for p in self.real[name]:
            d = float(self.value(p, point))
            for c in (d, math.nextafter(d, math.inf)):
                if lo < c <= hi:
                    cuts.add(c)
        return tuple(sorted(cuts))

    def signature(self, point: Mapping[str, Fraction], params: Iterable[str] | None = None,
                  abstraction_only: bool = False) -> tuple[Any, ...]:
        """Equal at two points exactly when the abstractions (and, unless
        ``abstraction_only``, the constraints' comparisons) agree; restricted to the
        comparisons of ``params`` when given."""
        only = None if params is None else set(params)
        parts: list[Any] = []
        for name, thresholds in self.real.items():
            if only is not None and not (set(thresholds) & only):
                continue
            cuts = self.cuts_at(name, point)
            lo, hi = self.domains[name]
            ranks = []
            for p in thresholds:
                d = float(self.value(p, point))
                for c in (d, math.nextafter(d, math.inf)):
                    ranks.append(cuts.index(c) if lo < c <= hi else (-1 if c <= lo else -2))
            parts.append((name, len(cuts), tuple(ranks)))
        period = self.spec.period
        for timer, op, p in self.timers:
            if only is None or p in only:
                parts.append((timer, op, p, _timer_cut(op, self.value(p, point), period)))
        for k, (p, _op, q) in enumerate(self.exact):
            if abstraction_only and k in self.constraint_only:
                continue
            if only is None or p in only or q in only:
                a, b = self.value(p, point), self.value(q, point)
                parts.append((k, (a > b) - (a < b)))
        return tuple(parts)


def _timer_cut(op: str, bound: Fraction, period: Fraction) -> Any:
    q = bound / period
    if op in (">", "<="):
        return math.floor(q)
    if op in (">=", "<"):
        return math.ceil(q)
    return q if q.denominator == 1 else None


def relations(spec: Spec, box: Mapping[str, tuple[Fraction, Fraction]]) -> Relations:
    """The relations of ``spec``'s comparisons with the parameters of ``box`` (in its order)."""
    order = tuple(box)
    rel = Relations(spec, order, edges={p: set() for p in order})
    tuned = set(order)
    _refuse_outputs(spec, tuned)
    reals = {n for n, i in spec.inputs.items() if isinstance(i.domain, RealDomain)}
    fixed: dict[str, list[ex.Expr]] = {n: [] for n in reals}
    exact: set[tuple[str, str, str]] = set()
    in_guards: set[tuple[str, str, str]] = set()
    timers: set[tuple[str, str, str]] = set()
    gen = Codegen(spec)
    sources = [(e, False) for e in abstraction_expressions(spec)]
    sources += [(e, True) for e, _text in spec.constraints]
    for e, is_constraint in sources:
        for a, op, b in comparisons(e):
            found = _classify(spec, gen, tuned, reals, a, op, b)
            if found is None:
                variable = (ex.names(a) | ex.names(b)) & reals
                if len(variable) == 1 and not is_constraint:
                    fixed[next(iter(variable))].append(ex.Compare((a, b), (op,)))
                continue
            kind, left, op2, right = found
            if kind == "real":
                if right not in rel.real.setdefault(left, []):
                    rel.real[left].append(right)
            elif kind == "timer":
                timers.add((left, op2, right))
            else:
                exact.add((left, op2, right))
                if not is_constraint:
                    in_guards.add((left, op2, right))
    rel.exact = sorted(exact)
    rel.constraint_only = {k for k, r in enumerate(rel.exact) if r not in in_guards}
    rel.timers = sorted(timers)
    inputs, _ = partition(spec, [c for cs in fixed.values() for c in cs])
    for part in inputs:
        if part.name in rel.real:
            rel.fixed_cuts[part.name] = part.cuts
            d = spec.inputs[part.name].domain
            assert isinstance(d, RealDomain)
            rel.domains[part.name] = (max(d.min, -1.7976931348623157e308),
                                      min(d.max, 1.7976931348623157e308))
    _edges(rel, box)
    rel.groups = _groups(rel)
    return rel


def _refuse_outputs(spec: Spec, tuned: set[str]) -> None:
    for state in spec.states.values():
        for name, value in state.outputs.items():
            e = output_expr(value)
            if e is not None and ex.names(e) & tuned:
                raise UnsupportedSpecError(
                    f"output {name} of state {state.name} is computed from "
                    f"{', '.join(sorted(ex.names(e) & tuned))}; tune varies parameters that "
                    "appear only in comparisons (leave it out of --param)"
                )


def _classify(
    spec: Spec, gen: Codegen, tuned: set[str], reals: set[str], a: ex.Expr, op: str, b: ex.Expr
) -> tuple[str, str, str, str] | None:
    """``("real"|"timer", variable, op, P)`` or ``("exact", P, op, Q or decimal)`` for a
    comparison that reads a tuned parameter; None for one that reads none."""
    na, nb = ex.names(a), ex.names(b)
    if not (na | nb) & tuned:
        return None
    text = f"{ex.unparse(a)} {op} {ex.unparse(b)}"
    variables = set(reals) | set(spec.timers)
    if (na | nb) & variables:
        var_side, par_side, op2 = (a, b, op) if na & variables else (b, a, _MIRROR[op])
        if not (isinstance(var_side, ex.Name) and isinstance(par_side, ex.Name)
                and par_side.id in tuned):
            raise UnsupportedSpecError(
                f"the comparison {text!r} combines a tuned parameter with arithmetic or with "
                "another variable; tune needs it as a whole side against a bare input or "
                "timer (x OP P), or leave it out of --param"
            )
        kind = "real" if var_side.id in reals else "timer"
        return kind, var_side.id, op2, par_side.id
    sides = []
    for side in (a, b):
        names = ex.names(side)
        if names & tuned:
            if not isinstance(side, ex.Name):
                raise UnsupportedSpecError(
                    f"the comparison {text!r} computes with a tuned parameter; tune needs "
                    "parameters compared as a whole (P OP Q, P OP 0.5)"
                )
            sides.append(side.id)
        elif names - set(spec.parameters):
            raise UnsupportedSpecError(
                f"the comparison {text!r} compares a tuned parameter with "
                f"{', '.join(sorted(names - set(spec.parameters)))}; leave it out of --param"
            )
        else:
            frag = gen.expr(side)
            sides.append(decimal(Fraction(frag.const)))
    left, right = sides
    if left not in tuned:
        left, right, op = right, left, _MIRROR[op]
    return "exact", left, op, right


_MIRROR = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "==", "!=": "!="}


def _both(ref: str) -> Iterator[Edge]:
    yield Edge(ref, None, False)
    yield Edge(ref, None, True)


def _edges(rel: Relations, box: Mapping[str, tuple[Fraction, Fraction]]) -> None:
    order, position = rel.order, {p: k for k, p in enumerate(rel.order)}
    for name, thresholds in rel.real.items():
        lo, hi = rel.domains[name]
        constants = [*rel.fixed_cuts[name], lo, hi]
        for k, p in enumerate(thresholds):
            rel.edges[p] |= {Edge(repr(c), j) for c in constants for j in _NEAR}
            for q in thresholds[:k]:
                later, earlier = (p, q) if position[p] > position[q] else (q, p)
                rel.edges[later] |= {Edge(earlier, j) for j in _NEAR}
    period = rel.spec.period
    for _timer, _op, p in rel.timers:
        lo_p, hi_p = box[p]
        for n in range(math.ceil(lo_p / period), math.floor(hi_p / period) + 1):
            rel.edges[p] |= set(_both(decimal(n * period)))
    for p, _op, q in rel.exact:
        if q in position:
            later, earlier = (p, q) if position[p] > position[q] else (q, p)
            rel.edges[later] |= set(_both(earlier))
        else:
            rel.edges[p] |= set(_both(q))
    # Cylinders: an edge of P that moves with an earlier Q must keep its place among P's other
    # edges over each cell of Q, so Q is cut where it would cross them.
    for p in reversed(order):
        refs = {e.ref for e in rel.edges[p] if e.ref in position}
        if not refs:
            continue
        lo_p, hi_p = box[p]
        fixed = [e.position({})[0] for e in rel.edges[p] if e.ref not in position]
        fixed += [lo_p, hi_p]
        for q in refs:
            for r in fixed:
                rel.edges[q] |= set(_both(decimal(r)))
                rel.edges[q] |= {Edge(repr(float(r)), j) for j in _PROJECTED}
            for s in refs - {q}:
                later, earlier = (q, s) if position[q] > position[s] else (s, q)
                rel.edges[later] |= set(_both(earlier))
                rel.edges[later] |= {Edge(earlier, j) for j in _PROJECTED}


def _groups(rel: Relations) -> list[tuple[str, ...]]:
    """Tuned parameters that share edges, each group in cylinder order."""
    parent = {p: p for p in rel.order}

    def find(p: str) -> str:
        while parent[p] != p:
            p = parent[p]
        return p

    for p in rel.order:
        for e in rel.edges[p]:
            if e.ref in parent:
                parent[find(e.ref)] = find(p)
    groups: dict[str, list[str]] = {}
    for p in rel.order:
        groups.setdefault(find(p), []).append(p)
    return [tuple(g) for g in groups.values()]


def ordered(box: Mapping[str, tuple[Fraction, Fraction]], groups: Sequence[tuple[str, ...]]
            ) -> list[str]:
    """The cylinder order: group after group, each in the box's order."""
    return [p for g in groups for p in g]
