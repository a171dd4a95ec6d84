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
    """Property parts as functions of an edge of the abstraction."""

    def __init__(self, a: Abstraction) -> None:
        self.a = a
        self.gen = PropertyCodegen(a.sup.spec)
        self.inputs = set(a.sup.spec.inputs)
        self._args: list[list[tuple[Any, ...]]] | None = None
        self._columns: dict[str, list[list[bool]]] = {}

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
            got = self._columns[key] = [[fn(*x) for x in row] for row in self.arguments()]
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
