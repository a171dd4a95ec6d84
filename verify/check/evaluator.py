"""Property parts as functions of an edge of the abstraction: the values that the checker,
the lasso search and the batched product read."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from automaton import expr as ex
from verify.check.abstraction import INVALID, Abstraction, Edge
from verify.logic.ltl import Atom
from verify.logic.propcode import PropertyCodegen

__all__ = ["Evaluator"]


class Evaluator:
    """Property parts as functions of an edge of the abstraction.

    ``like`` is the evaluator of the abstraction ``a`` was built like (``build(like=...)``):
    a configuration whose edges ``a`` copied from it takes its values from there too (the same
    edges, the same property functions), computed there once for every build like it.
    """

    def __init__(self, a: Abstraction, like: Evaluator | None = None) -> None:
        self.a = a
        self.gen = PropertyCodegen(a.sup.spec)
        self.inputs = set(a.sup.spec.inputs)
        self._args: list[list[tuple[Any, ...]]] | None = None
        self._columns: dict[str, list[list[bool]]] = {}
        self.like = like if a.origin is not None else None
        self._matched: dict[int, list[tuple[int, int]]] = {}
        self._positions: dict[int, list[int]] = {}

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
        """``node`` on every edge, per configuration; memoised by its text."""
        key = ex.unparse(node)
        got = self._columns.get(key)
        if got is None:
            fn = self.gen.property_function(node)
            if self.like is None or self.a.origin is None:
                got = [[fn(*x) for x in row] for row in self.arguments()]
            else:
                theirs = self.like.values(node)
                arguments = self.edge_arguments
                got = []
                for i, j in enumerate(self.a.origin):
                    if j >= 0:  # every edge copied
                        got.append(theirs[j])
                        continue
                    pairs = zip(self.a.edges[i], self._matches(i), strict=True)
                    got.append(
                        [fn(*arguments(i, e)) if k < 0 else theirs[k][m] for e, (k, m) in pairs]
                    )
            self._columns[key] = got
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
                same = (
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
