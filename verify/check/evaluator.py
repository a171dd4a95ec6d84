"""Property parts as functions of an edge of the abstraction: the values that the checker,
the lasso search and the batched product read."""

from __future__ import annotations

import itertools
import operator
from collections.abc import Callable
from typing import Any

import numpy as np

from automaton import expr as ex
from automaton.analysis import local, uses
from verify.check.abstraction import INVALID, Abstraction, Edge, first_indices
from verify.logic.ltl import Atom
from verify.logic.propcode import PropertyCodegen

__all__ = ["EdgeColumns", "Evaluator", "distinct"]


class Evaluator:
    """Property parts as functions of an edge of the abstraction.

    ``like`` is the evaluator of the abstraction ``a`` was built like (``build(like=...)``
    or ``patched``): a configuration whose edges ``a`` copied from it takes its values from
    there too (the same edges, the same property functions), computed there once for every
    build like it. In a patched graph a configuration that no run reaches has no values (an
    empty row), so that what scans every row sees only reachable ticks.
    """

    def __init__(self, a: Abstraction, like: Evaluator | None = None) -> None:
        self.a = a
        self.inputs = set(a.sup.spec.inputs)
        self._args: list[list[tuple[Any, ...]]] | None = None
        self._columns: dict[str, list[list[bool]]] = {}
        self.like = like if a.origin is not None else None
        # A graph built like another has its spec but for the transitions, which no
        # property function reads: the same functions.
        self.gen: PropertyCodegen = (
            self.like.gen if self.like is not None else PropertyCodegen(a.sup.spec)
        )
        if a.patch is not None and self.like is None:
            raise ValueError("a patched graph is evaluated like the graph it was laid over")
        self._matched: dict[int, list[tuple[int, int]]] = {}
        self._positions: dict[int, list[int]] = {}
        self._edges: EdgeColumns | None = None
        self._distinct: dict[tuple[int, ...], list[int]] = {}
        # A patched graph's edges computed anew (see ``_computed_edges``).
        self._computed: tuple[EdgeColumns, np.ndarray, np.ndarray] | None = None

    def edges(self) -> EdgeColumns:
        """Every edge as flat columns, and expressions evaluated on all of them (made once)."""
        if self._edges is None:
            self._edges = EdgeColumns(self.a, self)
        return self._edges

    def edge_arguments(self, i: int, e: Edge) -> tuple[Any, ...]:
        """The property functions' arguments for the tick of edge ``e`` out of configuration
        ``i`` (an invalid tick has no inputs)."""
        a = self.a
        pre, post = a.configs[i], a.configs[e.target]
        invalid = e.cls == INVALID
        inputs = {} if invalid else a.representatives[e.cls]
        return (
            inputs,
            post.state,
            e.outputs,
            post.counts,
            pre.state,
            pre.memory,
            pre.counts,
            invalid,
        )

    def arguments(self) -> list[list[tuple[Any, ...]]]:
        """:meth:`edge_arguments` of every edge, per configuration (made once)."""
        if self._args is None:
            self._args = [
                [self.edge_arguments(i, e) for e in edges] for i, edges in enumerate(self.a.edges)
            ]
        return self._args

    def values(self, node: ex.Expr) -> list[list[bool]]:
        """``node`` on every edge (bools), per configuration; memoised by its text."""
        key = ex.unparse(node)
        got = self._columns.get(key)
        if got is None:
            if self.like is None or self.a.origin is None:
                flat = self.edges().truth(node).tolist()
                ends = np.cumsum([len(es) for es in self.a.edges]).tolist()
                got = [flat[e - len(es) : e] for e, es in zip(ends, self.a.edges, strict=True)]
            else:
                if self.a.patch is not None:
                    got = self._laid_over(node)
                    self._columns[key] = got
                    return got
                fn = self.gen.property_function(node)
                theirs = self.like.values(node)
                arguments = self.edge_arguments
                got = []
                for i, j in enumerate(self.a.origin):
                    if j >= 0:  # every edge copied
                        got.append(theirs[j])
                        continue
                    pairs = zip(self.a.edges[i], self._matches(i), strict=True)
                    got.append(
                        [
                            bool(fn(*arguments(i, e))) if k < 0 else theirs[k][m]
                            for e, (k, m) in pairs
                        ]
                    )
            self._columns[key] = got
        return got

    def _laid_over(self, node: ex.Expr) -> list[list[bool]]:
        """:meth:`values` on a patched graph: a configuration it keeps takes its values from
        the graph it was laid over, and so does an edge of one computed anew that is the
        edge at its place there; the other edges are evaluated all at once."""
        a, patch = self.a, self.a.patch
        assert patch is not None and a.origin is not None and self.like is not None
        theirs = self.like.values(node)
        if self._computed is None:
            self._computed = self._computed_edges()
        columns, take, fresh = self._computed
        values = self.like.edges().truth(node)[take]
        if columns.n:
            values[fresh] = columns.truth(node)
        flat = values.tolist()
        got: list[list[bool]] = []
        start = 0
        for i, j in enumerate(a.origin):
            if not patch.live[i]:  # no run here: no tick to judge
                got.append([])
            elif j >= 0:  # every edge kept
                got.append(theirs[j])
            else:
                end = start + len(a.edges[i])
                got.append(flat[start:end])
                start = end
        return got

    def _computed_edges(self) -> tuple[EdgeColumns, np.ndarray, np.ndarray]:
        """The edges of a patched graph's configurations computed anew, in order: per edge,
        where to take its value in the flat columns of the graph it was laid over, and
        which edges are not the edge at their place there, with their columns."""
        a = self.a
        assert a.origin is not None and a.patch is not None and self.like is not None
        under = self.like.a.edges
        start = self.like.edges().edge_start.tolist()
        take: list[np.ndarray] = []
        flat: list[tuple[int, Edge]] = []
        for i, j in enumerate(a.origin):
            if j >= 0 or not a.patch.live[i]:
                continue
            edges = a.edges[i]
            theirs = under[i] if i < len(under) else []
            same = np.zeros(len(edges), dtype=bool)
            shared = min(len(edges), len(theirs))
            same[:shared] = np.fromiter(map(operator.is_, edges, theirs), bool, shared)
            at = np.arange(len(edges)) + (start[i] if theirs else 0)
            take.append(np.where(same, at, -1))
            flat += zip(itertools.repeat(i), itertools.compress(edges, ~same))
        at = np.concatenate(take) if take else np.zeros(0, dtype=np.intp)
        fresh = at < 0
        return EdgeColumns(a, self, flat), np.maximum(at, 0), fresh

    def distinct_edges(self, i: int, columns: list[list[list[bool]]]) -> list[int]:
        """The edges of configuration ``i`` that differ in their target or in a value of
        ``columns`` (columns of :meth:`values`): the first of each, in edge order. Made once
        per configuration a patched graph keeps, for every graph laid over the same one."""
        rows = [c[i] for c in columns]
        patch, origin = self.a.patch, self.a.origin
        kept = patch is not None and origin is not None and origin[i] >= 0
        # The rows of a kept configuration are those of the graph it was laid over (alive
        # as long as its evaluator, as ours are as long as this one).
        cache = self.like._distinct if kept and self.like is not None else self._distinct
        key = (i, *(id(row) for row in rows))
        got = cache.get(key)
        if got is None:
            got = cache[key] = _first_distinct(self.a.edges[i], rows)
        return got

    def _matches(self, i: int) -> list[tuple[int, int]]:
        """Per edge of configuration ``i`` (computed anew, not copied from ``like``): the edge
        of ``like`` with the same arguments, (configuration, edge), or (-1, -1)."""
        got = self._matched.get(i)
        if got is not None:
            return got
        assert self.like is not None
        a, theirs = self.a, self.like.a
        cfg = a.configs[i]
        j = theirs.work.configs.get(cfg) if theirs.work is not None else None
        if j is None:
            got = [(-1, -1)] * len(a.edges[i])
        else:
            position = self._positions.get(cfg.state)
            if position is None:
                position = self._positions[cfg.state] = theirs.edge_of_class[cfg.state].tolist()
            got = []
            for e in a.edges[i]:
                m = position[e.cls]  # INVALID (-1) is the last entry
                t = theirs.edges[j][m]
                same = t is e or (
                    t.cls == e.cls
                    and t.outputs == e.outputs
                    and theirs.configs[t.target] == a.configs[e.target]
                )
                got.append((j, m) if same else (-1, -1))
        self._matched[i] = got
        return got

    def atom_values(self, atom: Atom, i: int) -> list[bool]:
        """An LTL atom on every edge of configuration ``i`` (formulas and assumptions share
        atoms, and their values)."""
        assert atom.expr is not None
        return self.values(atom.expr)[i]

    def part(self, node: ex.Expr) -> Callable[[int, Edge], bool]:
        fn = self.gen.property_function(node)
        arguments = self.edge_arguments

        def value(i: int, edge: Edge) -> bool:
            return fn(*arguments(i, edge))

        return value


class EdgeColumns:
    """Every edge of the abstraction as flat columns (configuration order), and property
    expressions evaluated on all of them at once.

    A generated property function reads only the inputs, outputs and timers its code
    names, the states before and after, and whether the tick was invalid; edges that agree
    on those agree on its value, so it is called once per distinct reading (values compared
    with ``==``, which is how the functions compare them) and the result spread by numpy."""

    def __init__(
        self, a: Abstraction, ev: Evaluator, flat: list[tuple[int, Edge]] | None = None
    ) -> None:
        """``flat``: only these edges, (configuration, edge), instead of every edge."""
        self.a, self.ev = a, ev
        spec = a.sup.spec
        self.edge_count = np.array([len(e) for e in a.edges], dtype=np.intp)
        self.edge_start = np.cumsum(self.edge_count) - self.edge_count
        n_out = len(spec.outputs)
        self._flat = flat
        if flat is None and a.table is not None:  # the search's columns: no loop over edges
            table = a.table
            source = np.repeat(np.arange(len(a.edges)), self.edge_count)
            cls, self.target, self.transition = table.cls, table.target, table.transition
            outputs = _table_codes(table.output, table.outputs, n_out)
        else:
            if flat is None:
                flat = self._flat = [(i, e) for i, es in enumerate(a.edges) for e in es]
                source = np.repeat(np.arange(len(a.edges)), self.edge_count)
            else:
                source = np.array([i for i, _ in flat], dtype=np.intp)
            cls = np.array([e.cls for _, e in flat], dtype=np.intp)
            self.target = np.array([e.target for _, e in flat], dtype=np.intp)
            self.transition = np.array([e.transition for _, e in flat], dtype=np.intp)
            outputs = _codes([e.outputs for _, e in flat], n_out)
        self.source = source
        self.n = source.size
        invalid = cls == INVALID
        state = np.array([c.state for c in a.configs], dtype=np.intp)
        memory = _codes([c.memory for c in a.configs], n_out)
        counts = _codes([c.counts for c in a.configs], len(spec.timers))
        reps = a.representatives
        self.columns: dict[str, np.ndarray] = {
            "_inv": invalid.astype(np.intp),
            "s": state[self.target],
            "ps": state[source],
        }
        for k, name in enumerate(spec.outputs):
            self.columns[local('o_', name)] = outputs[:, k]
            self.columns[local('po_', name)] = memory[source, k]
        for k, name in enumerate(spec.timers):
            self.columns[local('c_', name)] = counts[self.target, k]
            self.columns[local('pc_', name)] = counts[source, k]
        for name in spec.inputs:
            per_class = _codes([(r.get(name),) for r in reps], 1)[:, 0] + 1
            self.columns[local('i_', name)] = np.where(invalid, 0, per_class[np.maximum(cls, 0)])
        self._cache: dict[str, np.ndarray] = {}
        self._readings: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}

    def truth(self, node: ex.Expr) -> np.ndarray:
        """``node`` on every edge (bool), memoised by its text."""
        key = ex.unparse(node)
        got = self._cache.get(key)
        if got is not None:
            return got
        gen = self.ev.gen
        code = gen.expr(node).code
        if any(uses(code, v) for v in ("i", "o", "c", "po", "pc")):
            names = list(self.columns)  # reads a whole tuple: no projection
        else:
            read = [v for v in self.columns if v[:2] in _PROJECTED and uses(code, v)]
            names = ["_inv", "s", "ps", *read]
        reading = tuple(names)
        found = self._readings.get(reading)  # expressions over the same names share it
        if found is None:
            found = self._readings[reading] = distinct([self.columns[v] for v in names])
        first, inverse = found
        fn = gen.property_function(node)
        arguments, edge = self.ev.edge_arguments, self.edge
        out = np.array([bool(fn(*arguments(*edge(k)))) for k in first.tolist()], dtype=bool)
        spread: np.ndarray = out[inverse]
        self._cache[key] = spread
        return spread


    def edge(self, k: int) -> tuple[int, Edge]:
        """Edge ``k`` of the columns, with the configuration it leaves."""
        if self._flat is not None:
            return self._flat[k]
        i = int(self.source[k])
        return i, self.a.edges[i][k - int(self.edge_start[i])]


_PROJECTED = ("i_", "o_", "po", "c_", "pc")


def _table_codes(output: np.ndarray, outputs: list[tuple[Any, ...]], width: int) -> np.ndarray:
    """:func:`_codes` of the edges' outputs, from their numbers into the distinct
    ``outputs``: the same codes (each distinct tuple met in the same order)."""
    numbers, first = np.unique(output, return_index=True)
    met = numbers[np.argsort(first, kind="stable")]  # the numbers in the order edges meet them
    place = np.empty(len(outputs), dtype=np.intp)
    place[met] = np.arange(met.size)
    codes: np.ndarray = _codes([outputs[k] for k in met.tolist()], width)[place[output]]
    return codes


def _first_distinct(edges: list[Edge], rows: list[list[bool]]) -> list[int]:
    # The first edge of each distinct (target, row values), in edge order.
    return first_indices(list(zip(map(operator.itemgetter(1), edges), *rows, strict=True)))


def _codes(rows: list[tuple[Any, ...]], width: int) -> np.ndarray:
    """Tuples of values as integer codes, one column per position (equal values, equal code)."""
    seen: dict[tuple[Any, ...], int] = {}
    ids = np.array([seen.setdefault(r, len(seen)) for r in rows], dtype=np.intp)
    table = np.zeros((len(seen), width), dtype=np.intp)
    for k in range(width):
        per: dict[Any, int] = {}
        table[:, k] = [per.setdefault(r[k], len(per)) for r in seen]
    return table[ids] if rows else np.zeros((0, width), dtype=np.intp)


def distinct(columns: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """The first index of each distinct row of the columns, and each row's distinct index
    (distinct rows in the order of their mixed-radix key, as ``np.unique`` sorts them)."""
    key = np.zeros(columns[0].size, dtype=np.int64)
    span = 1
    for c in columns:
        size = int(c.max()) + 1 if c.size else 1
        if span * size >= 1 << 62:  # too wide for one integer: compress what we have so far
            _, key = np.unique(key, return_inverse=True)
            key = key.astype(np.int64)
            span = int(key.max()) + 1
        key = key * size + c
        span *= size
    if span <= max(4 * key.size, 1 << 16):
        return _distinct_dense(key, span)
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


def _distinct_dense(key: np.ndarray, span: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`distinct` of keys below a small ``span``: a table over the span, no sort."""
    present = np.zeros(span, dtype=bool)
    present[key] = True
    rank = np.cumsum(present) - 1  # each present key's place among them, in key order
    inverse = rank[key]
    values = np.flatnonzero(present)
    if values.size <= _FEW_KEYS:  # a comparison pass per key beats an unbuffered minimum.at
        first = np.array([np.argmax(key == v) for v in values.tolist()], dtype=np.intp)
        return first, inverse
    first = np.full(values.size, key.size, dtype=np.intp)
    np.minimum.at(first, inverse, np.arange(key.size, dtype=np.intp))
    return first, inverse


_FEW_KEYS = 16
