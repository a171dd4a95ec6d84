"""The abstraction times the monitors' memories, as flat tables: what a fuzz campaign walks.

A *node* is a configuration of the abstraction and the memory of every monitor. For each node
and input class (the abstraction's classes, plus the invalid class last) the tables give the
next node, the monitors violated on that tick (one bit each) and the transition taken. A
batch of traces is then one lookup per tick, vectorised over traces: the abstraction's
prediction of what ``step`` and the monitors do, exactly (every entry comes from the
supervisor's generated rule and the monitors' own :meth:`~verify.monitor.Monitor.advance`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from automaton import Spec, Supervisor, UnsupportedSpecError, compile
from automaton import expr as ex
from automaton.analysis import pack_product, regions, strides, walk_product
from automaton.model import BoolDomain, EnumDomain
from verify._memory import collector_paused
from verify.check.abstraction import Abstraction, build
from verify.check.evaluator import EdgeColumns, Evaluator, distinct
from verify.fuzz.monitor import Monitor, monitors
from verify.logic.properties import parse_properties

_MAX_ENTRIES = 1 << 26
_MAX_MONITORS = 64


class Product:
    """Tables over (node, class) for ``spec``'s supervisor and monitors."""

    @collector_paused()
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
        self.cuts = {p.name: np.asarray(p.cuts, dtype=float) for p in a.inputs}
        self._build()

    def _build(self) -> None:
        """Explore the nodes reachable from the initial one, breadth first and a level at a
        time, one row of successors, violated bits and transitions per node (one entry per
        edge of its configuration).

        A monitor's step is a function of its memory, the values on the edge of the
        expressions it reads and whether the tick was invalid (:meth:`Monitor.reads`): those
        values are computed once per distinct reading of the edges (:meth:`Evaluator.edges`),
        and each monitor's step once per (memory, values) pair it meets. A monitor whose
        memory never changes (an invariant) contributes per-edge bits only; the nodes are the
        configurations times the memories of the others."""
        a, ms = self.a, self.monitors
        values = Evaluator(a).edges()
        steps = [_MonitorSteps(m, j, values) for j, m in enumerate(ms)]
        stateful = [st for st in steps if not st.constant]
        fixed_bad = np.zeros(values.n, dtype=np.uint64)
        for st in steps:
            if st.constant:
                fixed_bad |= st.bad_bits(np.zeros(values.n, dtype=np.intp), np.arange(values.n))
        index: dict[tuple[int, ...], int] = {(0, *(0 for _ in stateful)): 0}
        node_cfg = [np.zeros(1, dtype=np.intp)]
        node_mem = [[np.zeros(1, dtype=np.intp)] for _ in stateful]
        frontier_cfg, frontier_mem = node_cfg[0], [m[0] for m in node_mem]
        pair_next: list[np.ndarray] = []
        pair_bad: list[np.ndarray] = []
        n_nodes = 1
        while frontier_cfg.size:
            counts = values.edge_count[frontier_cfg]
            owner = np.repeat(np.arange(frontier_cfg.size), counts)
            first = np.cumsum(counts) - counts
            edge = values.edge_start[frontier_cfg][owner] + (np.arange(owner.size) - first[owner])
            bad = fixed_bad[edge].copy()
            keys = [values.target[edge]]
            for st, mem in zip(stateful, frontier_mem, strict=True):
                m = mem[owner]
                bad |= st.bad_bits(m, edge)
                keys.append(st.next_memory(m, edge))
            rows = np.stack(keys, axis=1)
            first_of, inverse = distinct(keys)
            unique = rows[first_of]
            ids = np.empty(len(unique), dtype=np.intp)
            fresh: list[int] = []
            for k, row in enumerate(unique.tolist()):
                key = tuple(row)
                q = index.get(key)
                if q is None:
                    q = index[key] = n_nodes
                    n_nodes += 1
                    fresh.append(k)
                ids[k] = q
            pair_next.append(ids[inverse])
            pair_bad.append(bad)
            new = unique[fresh]
            frontier_cfg = new[:, 0].astype(np.intp)
            frontier_mem = [new[:, 1 + k].astype(np.intp) for k in range(len(stateful))]
            node_cfg.append(frontier_cfg)
            for k, mem in enumerate(frontier_mem):
                node_mem[k].append(mem)
            if n_nodes * self.width > _MAX_ENTRIES:
                raise UnsupportedSpecError(
                    f"the fuzzer's tables would exceed {_MAX_ENTRIES} entries ({n_nodes} "
                    f"nodes of configuration and monitor memory x {self.width} input classes)"
                )
        self._tables(
            configs=np.concatenate(node_cfg),
            pair_next=np.concatenate(pair_next),
            pair_bad=np.concatenate(pair_bad),
            values=values,
        )

    def _tables(
        self,
        configs: np.ndarray,
        pair_next: np.ndarray,
        pair_bad: np.ndarray,
        values: EdgeColumns,
    ) -> None:
        """Flat tables over (node, class) from the explored rows over (node, edge), which
        follow each other in node order."""
        a = self.a
        n = configs.size
        self.node_config = configs.astype(np.int32)
        config_state = np.array([c.state for c in a.configs], dtype=np.int16)
        self.node_state = config_state[configs]
        edge_of_class = np.stack(a.edge_of_class)  # (n_states, width)
        columns = edge_of_class[self.node_state]  # (n, width): edge index of each class
        counts = values.edge_count[configs]
        row_start = np.cumsum(counts) - counts
        pair = row_start[:, None] + columns
        edge = values.edge_start[configs][:, None] + columns
        nxt = pair_next[pair]
        self.next_scaled = (nxt * self.width).reshape(-1).astype(np.int32)
        self.bad = pair_bad[pair].reshape(-1)
        self.transition = values.transition[edge].reshape(-1).astype(np.int16)
        self.fired = (self.transition + 1).astype(np.intp)  # bincount needs >= 0
        # Transitions keep their index in the spec as written (mutants drop some).
        self.n_fired = max((t.index for t in self.sup.spec.transitions), default=-1) + 2
        self.state_after = self.node_state[nxt.reshape(-1)]
        self.n_nodes = n
        self.packed = pack_product(self.next_scaled, self.state_after, self.bad, self.fired)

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
                region = regions(x, self.cuts[part.name])
            cls += region * stride
        cls[invalid] = self.width - 1
        return cls

    def walk(self, cls: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Run classes ``(n, T)``: violated-monitor bits per trace, states per tick, which
        (node, class) entries were taken, and how often each transition fired (index 0: the
        state stayed; k + 1: transition k)."""
        return walk_product(
            cls,
            table=self.next_scaled,
            after=self.state_after,
            bits=self.bad,
            fired_of=self.fired,
            n_fired=self.n_fired,
            packed=self.packed,
        )

    def violated(self, bits: int) -> list[str]:
        """The names of the monitors whose bits are set."""
        return [m.name for j, m in enumerate(self.monitors) if bits >> j & 1]


class _MonitorSteps:
    """One monitor's step over the abstraction's edges: memories numbered as they are met
    (0: the initial one), and per memory, the next memory and the verdict for each distinct
    value signature of the expressions it reads (and invalidity) on an edge."""

    def __init__(self, m: Monitor, bit: int, values: EdgeColumns) -> None:
        self.m, self.bit = m, np.uint64(1 << bit)
        reads = m.reads()
        self.position = {id(x): k for k, x in enumerate(reads)}
        sig = values.columns["_inv"].astype(np.int64) << len(reads)
        for k, x in enumerate(reads):
            sig |= values.truth(x).astype(np.int64) << k
        first, self.sig_of_edge = distinct([sig])
        self.signatures = sig[first]
        self.n_reads = len(reads)
        self.memories: list[Any] = [m.initial()]
        self.number: dict[Any, int] = {self.memories[0]: 0}
        self.next_rows: list[np.ndarray] = []
        self.ok_rows: list[np.ndarray] = []
        self._next = self._ok = np.zeros((0, 0), dtype=np.intp)
        self._ensure(0)
        self.constant = len(self.memories) == 1 and not self.next_rows[0].any()

    def _row(self, memory: Any) -> tuple[np.ndarray, np.ndarray]:
        nxt, ok = [], []
        position = self.position
        for sig in self.signatures.tolist():

            def truth(node: ex.Expr, sig: int = sig) -> bool:
                return bool(sig >> position[id(node)] & 1)

            mem2, good = self.m.advance(memory, truth, bool(sig >> self.n_reads & 1))
            q = self.number.get(mem2)
            if q is None:
                q = self.number[mem2] = len(self.memories)
                self.memories.append(mem2)
            nxt.append(q)
            ok.append(bool(good))
        return np.array(nxt, dtype=np.intp), np.array(ok, dtype=bool)

    def _ensure(self, top: int) -> None:
        """Rows for every memory up to number ``top``."""
        grew = False
        while len(self.next_rows) <= top:
            nxt, ok = self._row(self.memories[len(self.next_rows)])
            self.next_rows.append(nxt)
            self.ok_rows.append(ok)
            grew = True
        if grew:
            self._next = np.stack(self.next_rows)
            self._ok = np.stack(self.ok_rows)

    def next_memory(self, memory: np.ndarray, edge: np.ndarray) -> np.ndarray:
        self._ensure(int(memory.max()) if memory.size else 0)
        got: np.ndarray = self._next[memory, self.sig_of_edge[edge]]
        return got

    def bad_bits(self, memory: np.ndarray, edge: np.ndarray) -> np.ndarray:
        self._ensure(int(memory.max()) if memory.size else 0)
        ok = self._ok[memory, self.sig_of_edge[edge]]
        return np.where(ok, np.uint64(0), self.bit)
