"""The emptiness check of the product of the abstraction with a Büchi automaton: a reachable
accepting cycle is a counterexample lasso (a prefix, then a loop)."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Sequence
from typing import Any, NamedTuple

from verify.check.abstraction import Abstraction, Edge
from verify.logic.ltl import (
    FALSE,
    TRUE,
    Atom,
    Formula,
    Past,
    Unary,
    buchi,
    nnf,
    state_value,
)
from verify.logic.ltl import atoms as atoms_of
from verify.logic.past import PastMonitor

__all__ = ["Lasso", "lasso"]

Lasso = tuple[list[tuple[int, Edge]], int]  # the path of edges and where its loop starts
ProductNode = tuple[int, tuple[bool, ...], int]  # (configuration, monitor memory, automaton node)
ProductEdge = tuple[Any, int, Edge, int]  # (next product node, configuration, edge, literal bits)


def lasso(
    a: Abstraction,
    formula: Formula,
    atom_values: Callable[[Atom, int], Sequence[bool]],
    justice: Sequence[Formula] = (),
    persistence: Sequence[Formula] = (),
    responses: Sequence[tuple[Formula, Formula]] = (),
) -> Lasso | None:
    """A run of the abstraction satisfying ``formula``, as a lasso; None when there is none.

    ``responses`` are pairs ``(p, q)`` of state formulas, each a loop condition: the loop has
    a tick where q holds, or none where p does (a Streett pair). For ``G (p -> F q)`` this
    over-approximates the runs (a ``p`` in the prefix may stay unanswered), so a result of
    None proves the formula under that assumption; a lasso found this way needs confirming.

    ``atom_values(atom, cfg)`` gives the atom's value on each edge of configuration ``cfg``
    (callers memoise it across formulas that share atoms).

    ``justice`` (``G F p``) and ``persistence`` (``F G p``) conditions, each ``p`` a state
    formula, restrict the runs as fairness constraints on the loop rather than through the
    automaton, which keeps the product small.
    """
    search = _LassoSearch(
        a,
        formula,
        atom_values,
        fairness=_Fairness(tuple(justice), tuple(persistence), tuple(responses)),
    )
    return search.shortest()


class _Fairness(NamedTuple):
    justice: tuple[Formula, ...]
    persistence: tuple[Formula, ...]
    responses: tuple[tuple[Formula, Formula], ...]


class _LassoSearch:
    """The product of the abstraction, the past monitor and the Büchi automaton, explored
    breadth-first, then searched for the shortest accepting lasso.

    Every edge of the product carries one integer of *literal bits*: the formula's atoms, its
    past literals, then the fairness conditions (justice, persistence, each response pair's
    ``p`` and ``q``), in that order.
    """

    def __init__(
        self,
        a: Abstraction,
        formula: Formula,
        atom_values: Callable[[Atom, int], Sequence[bool]],
        fairness: _Fairness,
    ) -> None:
        self.a = a
        self.atom_values = atom_values
        self.fair = fairness
        self.automaton = buchi(nnf(formula))
        self.monitor = PastMonitor([formula])
        conditions = [
            *fairness.justice,
            *fairness.persistence,
            *(f for pair in fairness.responses for f in pair),
        ]
        occurrences = [
            x for f in (formula, *conditions) for x in atoms_of(f) if x != TRUE and x != FALSE
        ]
        distinct = {x: k for k, x in enumerate(dict.fromkeys(occurrences))}
        self.atoms = list(distinct)
        self.index = {id(x): distinct[x] for x in occurrences}  # every occurrence, by identity
        self.pasts: list[Formula] = []
        self.checks = [self._literal_check(lits) for lits in self.automaton.literals]
        first_fair = len(self.atoms) + len(self.pasts)
        n_justice = len(fairness.justice)
        self.justice_bits = [1 << (first_fair + k) for k in range(n_justice)]
        self.persist_bit = 1 << (first_fair + n_justice)
        self.pair_bits = [
            (1 << (first_fair + n_justice + 1 + 2 * k), 1 << (first_fair + n_justice + 2 + 2 * k))
            for k in range(len(fairness.responses))
        ]
        # Per configuration, its edges that differ in target or atom values (the first of
        # each), with those values: the others repeat them for every memory.
        self.values: dict[int, list[tuple[Edge, tuple[bool, ...]]]] = {}
        self.vectors: dict[tuple[int, tuple[bool, ...]], list[tuple[Edge, int, Any]]] = {}
        self.parent: dict[ProductNode, tuple[ProductNode | None, int, Edge]] = {}
        self.graph: dict[ProductNode, list[ProductEdge]] = {}
        self._known: dict[tuple[tuple[bool, ...], tuple[bool, ...]], tuple[int, Any]] = {}

    def _literal_check(self, lits: Iterable[Any]) -> tuple[int, int, bool]:
        """A node's literals as (required bits, forbidden bits, impossible)."""
        pos: list[int] = []
        neg: list[int] = []
        impossible = False
        for lit in lits:
            negative = isinstance(lit, Unary) and lit.op == "not"
            base = lit.arg if negative else lit
            if base in (TRUE, FALSE):
                impossible |= (base == TRUE) == negative
                continue
            if isinstance(base, Past):
                if base.formula not in self.pasts:
                    self.pasts.append(base.formula)
                k = len(self.atoms) + self.pasts.index(base.formula)
            else:
                k = self.index[id(base)]
            (neg if negative else pos).append(k)
        return sum(1 << k for k in pos), sum(1 << k for k in neg), impossible

    # ------------------------------------------------------------------ the product

    def atom_lookup(self, vals: tuple[bool, ...]) -> Callable[[Atom], bool]:
        index = self.index
        return lambda x: (
            x is TRUE or x == TRUE or (x is not FALSE and x != FALSE and vals[index[id(x)]])
        )

    def edge_vectors(self, cfg: int, memory: tuple[bool, ...]) -> list[tuple[Edge, int, Any]]:
        """The edges of ``cfg`` that differ for the formula: edge, literal bits, next memory.

        Edges to the same configuration with the same literal values are interchangeable for
        the product; the first (smallest class) stands for them.
        """
        key = (cfg, memory)
        got = self.vectors.get(key)
        if got is not None:
            return got
        if cfg not in self.values:
            edges = self.a.edges[cfg]
            columns = [self.atom_values(x, cfg) for x in self.atoms]
            rows = zip(*columns, strict=True) if columns else (() for _ in edges)
            first: dict[tuple[int, tuple[bool, ...]], Edge] = {}
            for edge, vals in zip(edges, rows, strict=True):
                first.setdefault((edge.target, vals), edge)
            self.values[cfg] = [(edge, vals) for (_, vals), edge in first.items()]
        seen: dict[Any, tuple[Edge, int, Any]] = {}
        for edge, vals in self.values[cfg]:
            bits, nxt = self._bits(vals, memory)
            seen.setdefault((edge.target, bits, nxt), (edge, bits, nxt))
        got = self.vectors[key] = list(seen.values())
        return got

    def _bits(self, vals: tuple[bool, ...], memory: tuple[bool, ...]) -> tuple[int, Any]:
        key = (vals, memory)
        got = self._known.get(key)
        if got is None:
            got = self._known[key] = self._bits_of(vals, memory)
        return got

    def _bits_of(self, vals: tuple[bool, ...], memory: tuple[bool, ...]) -> tuple[int, Any]:
        """Literal bits and next memory: a function of the atoms' values and the memory."""
        monitor, fair = self.monitor, self.fair
        look = self.atom_lookup(vals)
        past_vals = tuple(monitor.value(f, look, memory) for f in self.pasts)
        nxt = monitor.update(look, memory) if monitor.stored else memory
        fair_vals = (
            *(state_value(f, look) for f in fair.justice),
            all(state_value(f, look) for f in fair.persistence),
            *(state_value(f, look) for pair in fair.responses for f in pair),
        )
        bits = sum(1 << k for k, v in enumerate(vals + past_vals + fair_vals) if v)
        return bits, nxt

    def successors(
        self, cfg: int, memory: tuple[bool, ...], nodes: Iterable[int]
    ) -> list[ProductEdge]:
        out = []
        tests = [(q, *self.checks[q][:2]) for q in nodes if not self.checks[q][2]]
        for edge, bits, new_memory in self.edge_vectors(cfg, memory):
            target = edge.target
            for q, need, forbid in tests:
                if bits & need == need and not bits & forbid:
                    out.append(((target, new_memory, q), cfg, edge, bits))
        return out

    def explore(self) -> None:
        """Every reachable product node, breadth-first, with its parent and its successors."""
        parent, graph = self.parent, self.graph
        queue: deque[ProductNode] = deque()
        initial = self.successors(0, self.monitor.initial(), self.automaton.initial)
        for node, cfg, edge, _bits in initial:
            if node not in parent:
                parent[node] = (None, cfg, edge)
                queue.append(node)
        while queue:
            node = queue.popleft()
            cfg, memory, q = node
            graph[node] = self.successors(cfg, memory, self.automaton.successors[q])
            for nxt, i, edge, _bits in graph[node]:
                if nxt not in parent:
                    parent[nxt] = (node, i, edge)
                    queue.append(nxt)

    # ------------------------------------------------------------------ accepting loops

    def shortest(self) -> Lasso | None:
        """The shortest lasso over the accepting strongly connected components: reachable,
        non-trivial, meeting every acceptance set, with a tick of each justice condition
        inside, and no response pair left open in the loop."""
        self.explore()
        # The loop may use only ticks where every persistence condition holds.
        loop_graph = (
            self.graph
            if not self.fair.persistence
            else {
                node: [e for e in edges if e[3] & self.persist_bit]
                for node, edges in self.graph.items()
            }
        )
        order = {node: k for k, node in enumerate(self.parent)}  # breadth-first discovery
        best: Lasso | None = None
        work = deque((members, loop_graph) for members in _components(loop_graph))
        while work:
            members, sub = work.popleft()
            inside = [e for n in members for e in sub[n] if e[0] in members]
            if not inside or not self._accepting(members, inside):
                continue
            banned = self._open_pairs(inside)
            if banned:
                smaller = {
                    n: [e for e in sub[n] if e[0] in members and not e[3] & banned] for n in members
                }
                work.extend((part, smaller) for part in _components(smaller))
                continue
            start = min(members, key=order.__getitem__)
            prefix = _prefix(self.parent, start)
            if best is not None and len(prefix) >= len(best[0]):
                continue
            loop = _cycle(sub, members, start, self._goals(inside))
            if best is None or len(prefix) + len(loop) < len(best[0]):
                best = (prefix + loop, len(prefix))
        return best

    def _accepting(self, members: set[Any], inside: list[ProductEdge]) -> bool:
        if not all(any(n[2] in acc for n in members) for acc in self.automaton.accepting):
            return False
        return all(any(e[3] & bit for e in inside) for bit in self.justice_bits)

    def _open_pairs(self, inside: list[ProductEdge]) -> int:
        """The bits of each response pair whose p occurs in the loop but q never: the loop
        may not use p."""
        banned = 0
        for p_bit, q_bit in self.pair_bits:
            if any(e[3] & p_bit for e in inside) and not any(e[3] & q_bit for e in inside):
                banned |= p_bit
        return banned

    def _goals(self, inside: list[ProductEdge]) -> list[Callable[[ProductEdge], bool]]:
        goals = [_node_goal(acc) for acc in self.automaton.accepting]
        goals += [_edge_goal(bit) for bit in self.justice_bits]
        goals += [
            _edge_goal(q_bit)
            for p_bit, q_bit in self.pair_bits
            if any(e[3] & p_bit for e in inside)
        ]
        return goals


def _node_goal(acc: frozenset[int]) -> Callable[[ProductEdge], bool]:
    """A step into an automaton node of the acceptance set ``acc``."""
    return lambda step: step[0][2] in acc


def _edge_goal(bit: int) -> Callable[[ProductEdge], bool]:
    """A step whose tick meets the justice condition at ``bit``."""
    return lambda step: bool(step[3] & bit)


def _components(graph: dict[Any, list[ProductEdge]]) -> list[set[Any]]:
    """Strongly connected components (Tarjan's algorithm, iterative)."""
    index: dict[Any, int] = {}
    low: dict[Any, int] = {}
    on_stack: set[Any] = set()
    stack: list[Any] = []
    out: list[set[Any]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(graph[root]))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, it = work[-1]
            advanced = False
            for nxt, _i, _e, _b in it:
                if nxt not in graph:
                    continue
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(graph[nxt])))
                    advanced = True
                    break
                if nxt in on_stack:
                    low[node] = min(low[node], index[nxt])
            if advanced:
                continue
            work.pop()
            if work:
                parent_node = work[-1][0]
                low[parent_node] = min(low[parent_node], low[node])
            if low[node] == index[node]:
                component = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                    if member == node:
                        break
                out.append(component)
    return out


def _prefix(parent: dict[Any, tuple[Any, int, Edge]], node: Any) -> list[tuple[int, Edge]]:
    path = []
    while node is not None:
        back, i, edge = parent[node]
        path.append((i, edge))
        node = back
    return path[::-1]


def _path(
    graph: dict[Any, list[ProductEdge]],
    members: set[Any],
    source: Any,
    goal: Callable[[ProductEdge], bool],
) -> tuple[list[tuple[int, Edge]], Any]:
    """The shortest non-empty path within ``members`` from ``source`` whose last step meets
    ``goal``; the path and the node it ends in."""
    parent: dict[Any, tuple[Any, int, Edge]] = {}
    queue: deque[Any] = deque([source])
    seen = {source}
    while queue:
        node = queue.popleft()
        for step in graph[node]:
            nxt, i, edge, _bits = step
            if nxt not in members:
                continue
            if goal(step):
                steps = [(i, edge)]
                cur = node
                while cur != source:
                    prev, pi, pe = parent[cur]
                    steps.append((pi, pe))
                    cur = prev
                return steps[::-1], nxt
            if nxt not in seen:
                seen.add(nxt)
                parent[nxt] = (node, i, edge)
                queue.append(nxt)
    raise AssertionError("a strongly connected component reaches all its members")


def _cycle(
    graph: dict[Any, list[ProductEdge]],
    members: set[Any],
    start: Any,
    goals: list[Callable[[ProductEdge], bool]],
) -> list[tuple[int, Edge]]:
    """A cycle from ``start`` within ``members`` meeting each goal on the way, back to start."""
    loop: list[tuple[int, Edge]] = []
    here = start
    for goal in goals:
        steps, here = _path(graph, members, here, goal)
        loop += steps
    if here != start or not loop:
        steps, _ = _path(graph, members, here, lambda step: step[0] == start)
        loop += steps
    return loop
