"""The abstraction times the monitors' memories, as flat tables: what a fuzz campaign walks.

A *node* is a configuration of the abstraction and the memory of every monitor. For each node
and input class (the abstraction's classes, plus the invalid class last) the tables give the
next node, the monitors violated on that tick (one bit each) and the transition taken. A
batch of traces is then one lookup per tick, vectorised over traces: the abstraction's
prediction of what ``step`` and the monitors do, exactly (every entry comes from the
supervisor's generated rule and the monitors' own :meth:`~verify.monitor.Monitor.advance`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from automaton import Spec, Supervisor, UnsupportedSpecError, compile
from automaton import expr as ex
from automaton.analysis import strides
from automaton.model import BoolDomain, EnumDomain
from verify.check.abstraction import INVALID, Abstraction, Edge, build
from verify.check.evaluator import Evaluator
from verify.fuzz.monitor import Monitor, monitors
from verify.logic.properties import parse_properties

_MAX_ENTRIES = 1 << 26
_MAX_MONITORS = 64
_LANES = 2048
_TICKS = 64


class Product:
    """Tables over (node, class) for ``spec``'s supervisor and monitors."""

    def __init__(self, spec: Spec, sup: Supervisor | None = None) -> None:
        self.sup = sup or compile(spec)
        self.monitors: tuple[Monitor, ...] = monitors(spec)
        if len(self.monitors) > _MAX_MONITORS:
            raise UnsupportedSpecError(
                f"the fuzzer's tables hold at most {_MAX_MONITORS} monitors; the spec has "
                f"{len(self.monitors)} (split its properties over several specs)"
            )
        names = {m.name for m in self.monitors}
        self.a: Abstraction = build(
            self.sup, [p for p in parse_properties(spec) if p.name in names]
        )
        a = self.a
        sizes = [p.size for p in a.inputs]
        self.class_strides = strides(sizes)
        self.n_classes = len(a.representatives)
        self.width = self.n_classes + 1  # the invalid class is last
        self._build()

    def _build(self) -> None:
        a, ms = self.a, self.monitors
        ev = Evaluator(a)
        parts: dict[int, Callable[[int, Edge], bool]] = {}
        keep: list[ex.Expr] = []

        def part(node: ex.Expr) -> Callable[[int, Edge], bool]:
            fn = parts.get(id(node))
            if fn is None:
                fn = parts[id(node)] = ev.part(node)
                keep.append(node)
            return fn

        start = (0, tuple(m.initial() for m in ms))
        index: dict[tuple[int, tuple[Any, ...]], int] = {start: 0}
        nodes = [start]
        rows_next: list[list[int]] = []
        rows_bad: list[list[int]] = []
        rows_tr: list[list[int]] = []
        queue = deque([0])
        while queue:
            p = queue.popleft()
            cfg, memories = nodes[p]
            r_next, r_bad, r_tr = [], [], []
            for edge in a.edges[cfg]:
                cache: dict[int, bool] = {}

                def truth(
                    node: ex.Expr, cfg: int = cfg, edge: Edge = edge, cache: dict[int, bool] = cache
                ) -> bool:
                    v = cache.get(id(node))
                    if v is None:
                        v = cache[id(node)] = part(node)(cfg, edge)
                    return v

                invalid = edge.cls == INVALID
                bits = 0
                new = []
                for j, (m, mem) in enumerate(zip(ms, memories, strict=True)):
                    mem2, ok = m.advance(mem, truth, invalid)
                    new.append(mem2)
                    if not ok:
                        bits |= 1 << j
                key = (edge.target, tuple(new))
                q = index.get(key)
                if q is None:
                    q = index[key] = len(nodes)
                    nodes.append(key)
                    queue.append(q)
                r_next.append(q)
                r_bad.append(bits)
                r_tr.append(edge.transition)
            rows_next.append(r_next)
            rows_bad.append(r_bad)
            rows_tr.append(r_tr)
            if len(nodes) * self.width > _MAX_ENTRIES:
                raise UnsupportedSpecError(
                    f"the fuzzer's tables would exceed {_MAX_ENTRIES} entries ({len(nodes)} "
                    f"nodes of configuration and monitor memory x {self.width} input classes)"
                )
        n = len(nodes)
        widest = max(len(r) for r in rows_next)

        def pad(rows: list[list[int]], dtype: Any) -> np.ndarray:
            out = np.zeros((n, widest), dtype=dtype)
            for k, r in enumerate(rows):
                out[k, : len(r)] = r
            return out

        self.node_config = np.array([c for c, _ in nodes], dtype=np.int32)
        self.node_state = np.array([a.configs[c].state for c, _ in nodes], dtype=np.int16)
        edge_of_class = np.stack(a.edge_of_class)  # (n_states, width)
        columns = edge_of_class[self.node_state]  # (n, width): edge index of each class
        rows = np.arange(n)[:, None]
        nxt = pad(rows_next, np.int64)[rows, columns]
        self.next_scaled = (nxt * self.width).reshape(-1).astype(np.int32)
        self.bad = pad(rows_bad, np.uint64)[rows, columns].reshape(-1)
        self.transition = pad(rows_tr, np.int16)[rows, columns].reshape(-1)
        self.fired = (self.transition + 1).astype(np.intp)  # bincount needs >= 0
        # Transitions keep their index in the spec as written (mutants drop some).
        self.n_fired = max((t.index for t in self.sup.spec.transitions), default=-1) + 2
        self.state_after = self.node_state[nxt.reshape(-1)]
        self.n_nodes = n

    # ------------------------------------------------------------------ batches

    def classes(self, arrays: Mapping[str, np.ndarray], invalid: np.ndarray) -> np.ndarray:
        """The class of every sample; ``arrays`` hold valid values (enum indices, bools,
        floats) wherever ``invalid`` is False."""
        spec = self.sup.spec
        cls = np.zeros(invalid.shape, dtype=np.int32)
        for part, stride in zip(self.a.inputs, self.class_strides, strict=True):
            x = arrays[part.name]
            d = spec.inputs[part.name].domain
            if isinstance(d, BoolDomain):
                region = x.astype(np.int32)
            elif isinstance(d, EnumDomain):
                region = np.clip(x, 0, part.size - 1).astype(np.int32)
            else:
                region = np.searchsorted(np.asarray(part.cuts), x, side="right").astype(np.int32)
            cls += region * stride
        cls[invalid] = self.width - 1
        return cls

    def walk(self, cls: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Run classes ``(n, T)``: violated-monitor bits per trace, states per tick, which
        (node, class) entries were taken, and how often each transition fired (index 0: the
        state stayed; k + 1: transition k)."""
        n, length = cls.shape
        bad = np.zeros(n, dtype=np.uint64)
        states = np.empty((n, length), dtype=np.int16)
        taken = np.zeros(self.n_nodes * self.width, dtype=bool)
        fired = np.zeros(self.n_fired, dtype=np.int64)
        table, bits = self.next_scaled, self.bad
        for r0 in range(0, n, _LANES):
            r1 = min(r0 + _LANES, n)
            node = np.zeros(r1 - r0, dtype=np.int32)
            acc = np.zeros(r1 - r0, dtype=np.uint64)
            for t0 in range(0, length, _TICKS):
                t1 = min(t0 + _TICKS, length)
                keys = np.ascontiguousarray(cls[r0:r1, t0:t1])
                for j in range(t1 - t0):
                    column = keys[:, j]
                    np.add(column, node, out=column)
                    acc |= bits[column]
                    np.take(table, column, out=node)
                states[r0:r1, t0:t1] = self.state_after[keys]
                taken[keys.reshape(-1)] = True
                fired += np.bincount(self.fired[keys.reshape(-1)], minlength=fired.size)
            bad[r0:r1] = acc
        return bad, states, taken, fired

    def violated(self, bits: int) -> list[str]:
        """The names of the monitors whose bits are set."""
        return [m.name for j, m in enumerate(self.monitors) if bits >> j & 1]
