"""The product tables against a reference exploration: node by node, every monitor stepped by
its own ``advance`` on every edge, each expression evaluated on every edge. The tables the
fuzzer builds (level by level, expressions evaluated once per distinct reading) must be the
same up to the numbering of the nodes."""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from automaton import Spec, load
from tests.paths import SPEC
from tests.verify.fuzz.test_monitor import with_properties
from verify.check.abstraction import INVALID
from verify.check.evaluator import Evaluator
from verify.fuzz.product import Product

Tables = tuple[np.ndarray, ...]


def reference(p: Product) -> Tables:
    """(next node, bits, transition) per (node, class), explored one node and one edge at a
    time, in the canonical numbering of :func:`canonical`."""
    a, ms = p.a, p.monitors
    ev = Evaluator(a)
    parts: dict[int, Any] = {}
    keep: list[Any] = []  # the nodes stay alive, so their ids stay unique
    start = (0, tuple(m.initial() for m in ms))
    index: dict[tuple[int, tuple[Any, ...]], int] = {start: 0}
    nodes = [start]
    rows: list[list[tuple[int, int, int]]] = []
    queue = deque([0])
    while queue:
        cfg, memories = nodes[queue.popleft()]
        row = []
        for edge in a.edges[cfg]:

            def truth(node: Any, cfg: int = cfg, edge: Any = edge) -> bool:
                if id(node) not in parts:
                    parts[id(node)] = ev.part(node)
                    keep.append(node)
                return bool(parts[id(node)](cfg, edge))

            bits, new = 0, []
            for j, (m, mem) in enumerate(zip(ms, memories, strict=True)):
                mem2, ok = m.advance(mem, truth, edge.cls == INVALID)
                new.append(mem2)
                bits |= 0 if ok else 1 << j
            key = (edge.target, tuple(new))
            if key not in index:
                index[key] = len(nodes)
                nodes.append(key)
                queue.append(index[key])
            row.append((index[key], bits, edge.transition))
        rows.append(row)
    edge_of_class = np.stack(a.edge_of_class)
    n = len(nodes)
    out = np.zeros((3, n, p.width), dtype=np.int64)
    for k, (cfg, _) in enumerate(nodes):
        for c, e in enumerate(edge_of_class[a.configs[cfg].state].tolist()):
            out[:, k, c] = rows[k][e]
    return canonical(out[0], out[1], out[2])


def canonical(nxt: np.ndarray, bits: np.ndarray, transition: np.ndarray) -> Tables:
    """The tables renumbered breadth first from node 0, classes in order."""
    order = {0: 0}
    queue = [0]
    k = 0
    while k < len(queue):
        for q in nxt[queue[k]].tolist():
            if q not in order:
                order[q] = len(queue)
                queue.append(q)
        k += 1
    perm = np.array(queue)
    relabel = np.empty(len(queue), dtype=np.int64)
    relabel[perm] = np.arange(len(queue))
    return relabel[nxt[perm]], bits[perm].astype(np.int64), transition[perm].astype(np.int64)


def tables(p: Product) -> Tables:
    w = p.width
    return canonical(
        (p.next_scaled // w).reshape(-1, w),
        p.bad.reshape(-1, w).view(np.int64),
        p.transition.reshape(-1, w),
    )


def assert_same(spec: Spec) -> None:
    p = Product(spec)
    got, want = tables(p), reference(p)
    for g, w in zip(got, want, strict=True):
        assert g.shape == w.shape
        assert (g == w).all()
    w = p.width
    assert (p.state_after.reshape(-1, w) == p.node_state[(p.next_scaled // w).reshape(-1, w)]).all()


@settings(max_examples=60, deadline=None, phases=[Phase.explicit, Phase.reuse, Phase.generate])
@given(st.data())
def test_tables_match_the_reference_exploration_on_random_specs(data: st.DataObject) -> None:
    assert_same(data.draw(with_properties()))


def test_tables_match_the_reference_exploration_on_the_bundled_spec() -> None:
    assert_same(load(SPEC))
