"""The emptiness check of the product of the abstraction with a Büchi automaton: a reachable
accepting cycle is a counterexample lasso (a prefix, then a loop)."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Sequence
from typing import Any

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
Step = tuple[Any, int, Edge, int]  # (next product node, configuration, edge, literal bits)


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
    automaton = buchi(nnf(formula))
    monitor = PastMonitor([formula])
    fair = [*justice, *persistence, *(f for pair in responses for f in pair)]
    occurrences = [x for f in (formula, *fair) for x in atoms_of(f) if x != TRUE and x != FALSE]
    distinct = {x: k for k, x in enumerate(dict.fromkeys(occurrences))}
    atoms = list(distinct)
    index = {id(x): distinct[x] for x in occurrences}  # every occurrence, by identity
    pasts: list[Formula] = []
    # Each node's literals as indices into [atom values..., past-literal values...].
    checks: list[tuple[int, int, bool]] = []  # (required bits, forbidden bits, impossible)
    for lits in automaton.literals:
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
                if base.formula not in pasts:
                    pasts.append(base.formula)
                k = len(atoms) + pasts.index(base.formula)
            else:
                k = index[id(base)]
            (neg if negative else pos).append(k)
        checks.append((sum(1 << k for k in pos), sum(1 << k for k in neg), impossible))
    values: dict[int, list[tuple[bool, ...]]] = {}  # atom values per configuration, per edge
    vectors: dict[tuple[int, tuple[bool, ...]], list[tuple[Edge, int, Any]]] = {}

    def atom_lookup(vals: tuple[bool, ...]) -> Callable[[Atom], bool]:
        return lambda x: (
            x is TRUE or x == TRUE or (x is not FALSE and x != FALSE and vals[index[id(x)]])
        )

    def edge_vectors(cfg: int, memory: tuple[bool, ...]) -> list[tuple[Edge, int, Any]]:
        """The edges of ``cfg`` that differ for the formula: edge, literal values, next memory.

        Edges to the same configuration with the same literal values are interchangeable for
        the product; the first (smallest class) stands for them.
        """
        key = (cfg, memory)
        got = vectors.get(key)
        if got is None:
            if cfg not in values:
                columns = [atom_values(x, cfg) for x in atoms]
                values[cfg] = (
                    list(zip(*columns, strict=True)) if columns else [()] * len(a.edges[cfg])
                )
            seen: dict[Any, tuple[Edge, int, Any]] = {}
            for edge, vals in zip(a.edges[cfg], values[cfg], strict=True):
                look = atom_lookup(vals)
                past_vals = tuple(monitor.value(f, look, memory) for f in pasts)
                nxt = monitor.update(look, memory) if monitor.stored else memory
                fair_vals = (
                    *(state_value(f, look) for f in justice),
                    all(state_value(f, look) for f in persistence),
                    *(state_value(f, look) for pair in responses for f in pair),
                )
                bits = sum(1 << k for k, v in enumerate(vals + past_vals + fair_vals) if v)
                seen.setdefault((edge.target, bits, nxt), (edge, bits, nxt))
            got = vectors[key] = list(seen.values())
        return got

    # Product states: (configuration after the tick, monitor memory, automaton node).
    Node = tuple[int, tuple[bool, ...], int]
    parent: dict[Node, tuple[Node | None, int, Edge]] = {}
    graph: dict[Node, list[Step]] = {}
    queue: deque[Node] = deque()
    first_fair = len(atoms) + len(pasts)
    justice_bits = [1 << (first_fair + k) for k in range(len(justice))]
    persist_bit = 1 << (first_fair + len(justice))
    pair_bits = [
        (1 << (first_fair + len(justice) + 1 + 2 * k), 1 << (first_fair + len(justice) + 2 + 2 * k))
        for k in range(len(responses))
    ]

    def successors(cfg: int, memory: tuple[bool, ...], nodes: Iterable[int]) -> list[Step]:
        out = []
        tests = [(q, *checks[q][:2]) for q in nodes if not checks[q][2]]
        for edge, bits, new_memory in edge_vectors(cfg, memory):
            target = edge.target
            for q, need, forbid in tests:
                if bits & need == need and not bits & forbid:
                    out.append(((target, new_memory, q), cfg, edge, bits))
        return out

    for node, cfg, edge, _bits in successors(0, monitor.initial(), automaton.initial):
        if node not in parent:
            parent[node] = (None, cfg, edge)
            queue.append(node)
    while queue:
        node = queue.popleft()
        cfg, memory, q = node
        graph[node] = successors(cfg, memory, automaton.successors[q])
        for nxt, i, edge, _bits in graph[node]:
            if nxt not in parent:
                parent[nxt] = (node, i, edge)
                queue.append(nxt)

    # The loop may use only ticks where every persistence condition holds.
    loop_graph = (
        graph
        if not persistence
        else {
            node: [step for step in steps if step[3] & persist_bit] for node, steps in graph.items()
        }
    )
    # Accepting strongly connected components: reachable, non-trivial, meeting every
    # acceptance set, and with a tick of each justice condition inside.
    order = {node: k for k, node in enumerate(parent)}  # breadth-first discovery order
    best: Lasso | None = None
    work = deque((members, loop_graph) for members in _components(loop_graph))
    while work:
        members, sub = work.popleft()
        start = min(members, key=order.__getitem__)
        inside = [step for n in members for step in sub[n] if step[0] in members]
        if not inside:
            continue
        if not all(any(n[2] in acc for n in members) for acc in automaton.accepting):
            continue
        if not all(any(step[3] & bit for step in inside) for bit in justice_bits):
            continue
        # A response pair whose p occurs in the loop but q never: the loop may not use p.
        banned = 0
        for p_bit, q_bit in pair_bits:
            if any(st[3] & p_bit for st in inside) and not any(st[3] & q_bit for st in inside):
                banned |= p_bit
        if banned:
            smaller = {
                n: [st for st in sub[n] if st[0] in members and not st[3] & banned] for n in members
            }
            work.extend((part, smaller) for part in _components(smaller))
            continue
        prefix = _prefix(parent, start)
        if best is not None and len(prefix) >= len(best[0]):
            continue
        goals = [_node_goal(acc) for acc in automaton.accepting]
        goals += [_edge_goal(bit) for bit in justice_bits]
        goals += [
            _edge_goal(q_bit) for p_bit, q_bit in pair_bits if any(st[3] & p_bit for st in inside)
        ]
        loop = _cycle(sub, members, start, goals)
        if best is None or len(prefix) + len(loop) < len(best[0]):
            best = (prefix + loop, len(prefix))
    return best


def _node_goal(acc: frozenset[int]) -> Callable[[Step], bool]:
    """A step into an automaton node of the acceptance set ``acc``."""
    return lambda step: step[0][2] in acc


def _edge_goal(bit: int) -> Callable[[Step], bool]:
    """A step whose tick meets the justice condition at ``bit``."""
    return lambda step: bool(step[3] & bit)


def _components(graph: dict[Any, list[Step]]) -> list[set[Any]]:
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
    graph: dict[Any, list[Step]],
    members: set[Any],
    source: Any,
    goal: Callable[[Step], bool],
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
    graph: dict[Any, list[Step]],
    members: set[Any],
    start: Any,
    goals: list[Callable[[Step], bool]],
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
