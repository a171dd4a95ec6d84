"""The abstraction's breadth-first search, a level at a time.

The configurations of one level (consecutive indices) are stepped together: per state, the
rule's tables give every configuration's targets, counts and transitions under the state's
class groups as arrays; outputs and memories are numbered as they are met, so what is
computed per distinct value (filled outputs, remembered memories, new configurations) is
computed once; and the configurations found are numbered in the order a queue would meet
them (by source configuration, then edge), so the graph is the one a search that takes one
configuration at a time gives, edge for edge. The edges come out as columns too
(:class:`EdgeTable`), which the property evaluation reads without a loop over them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from automaton.analysis import RuleTables
from verify.check.graph import INVALID, Config, Edge

Outputs = tuple[Any, ...]


class EdgeTable(NamedTuple):
    """Every edge as columns, in configuration order and then edge order: its class, target
    configuration, transition (-1: none) and outputs (an index into ``outputs``)."""

    cls: np.ndarray
    target: np.ndarray
    transition: np.ndarray
    output: np.ndarray
    outputs: list[Outputs]


class Graph(NamedTuple):
    """What the search found: the configurations, their edges, each one's parent (its first
    edge in, as (configuration, edge); (-1, -1) for the start) and the edges as columns."""

    configs: list[Config]
    edges: list[list[Edge]]
    parent: list[tuple[int, int]]
    table: EdgeTable


class _Numbering:
    """Values numbered in the order they are first met."""

    def __init__(self) -> None:
        self.number: dict[Any, int] = {}
        self.values: list[Any] = []

    def __call__(self, value: Any) -> int:
        got = self.number.get(value)
        if got is None:
            got = self.number[value] = len(self.values)
            self.values.append(value)
        return got


class _Level(NamedTuple):
    """One level's edges as columns (their outputs numbered), and each source's edge count."""

    cls: np.ndarray
    state: np.ndarray
    counts: np.ndarray  # (edges, timers)
    transition: np.ndarray
    output: np.ndarray
    sizes: np.ndarray


class FrontierSearch:
    """The search over ``rules`` from one start. ``raw_ids`` and ``holding`` are, per state
    and class, the number of the rule's raw output tuple and whether it holds an output
    (so which ticks have the same outputs); ``tick_outputs(state, class, memory)`` gives a
    tick's outputs, ``remember(outputs)`` the memory a configuration keeps of them, and
    ``invalid_outputs(memory)`` the outputs of an invalid tick."""

    def __init__(
        self,
        *,
        rules: RuleTables,
        raw_ids: np.ndarray,
        holding: np.ndarray,
        groups: Sequence[Sequence[int]],
        tick_outputs: Callable[[int, int, Outputs], Outputs],
        remember: Callable[[Outputs], Outputs],
        invalid_outputs: Callable[[Outputs], Outputs],
    ) -> None:
        self.rules, self.raw_ids, self.holding = rules, raw_ids, holding
        self.groups = [np.asarray(g, dtype=np.intp) for g in groups]
        self.group_sizes = np.array([g.size for g in self.groups], dtype=np.intp)
        self.tick_outputs, self.remember = tick_outputs, remember
        self.invalid_outputs = invalid_outputs
        self.invalid_state = rules.rule.invalid_state
        self.memories, self.outputs = _Numbering(), _Numbering()
        self.memory_of_output: list[int] = []
        self.invalid_output: dict[int, int] = {}  # memory -> outputs of an invalid tick
        self.known: dict[tuple[int, int], int] = {}  # (state and counts, memory) -> config

    def run(self, start: Config) -> Graph:
        configs, parent = [start], [(-1, -1)]
        memory = [self.memories(start.memory)]
        counts = np.array([start.counts], dtype=np.int64).reshape(1, len(self.rules.timers))
        code = start.state * self.rules.per_state + int(self.rules.encode_counts(counts)[0])
        self.known[(code, memory[0])] = 0
        edges: list[list[Edge]] = []
        columns: list[tuple[np.ndarray, ...]] = []
        lo, hi = 0, 1
        while lo < hi:
            level = self._step(configs, memory, lo, hi)
            target = self._discover(level, lo, (configs, memory, parent))
            outputs = self.outputs.values
            flat = list(
                map(
                    Edge,
                    level.cls.tolist(),
                    target.tolist(),
                    level.transition.tolist(),
                    [outputs[k] for k in level.output.tolist()],
                )
            )
            ends = np.cumsum(level.sizes).tolist()
            edges.extend(flat[e - n : e] for e, n in zip(ends, level.sizes.tolist(), strict=True))
            columns.append((level.cls, target, level.transition, level.output))
            lo, hi = hi, len(configs)
        cls, target, transition, output = (np.concatenate(c) for c in zip(*columns, strict=True))
        table = EdgeTable(cls, target, transition, output, self.outputs.values)
        return Graph(configs, edges, parent, table)

    def _step(self, configs: list[Config], memory: list[int], lo: int, hi: int) -> _Level:
        """The edges of configurations ``lo`` to ``hi - 1``: per configuration, one per class
        group of its state, then the invalid one."""
        frontier = configs[lo:hi]
        n_timers = len(self.rules.timers)
        states = np.array([c.state for c in frontier], dtype=np.intp)
        counts = np.array([c.counts for c in frontier], dtype=np.int64)
        counts = counts.reshape(len(frontier), n_timers)
        mems = np.array(memory[lo:hi], dtype=np.intp)
        sizes = self.group_sizes[states] + 1
        starts = np.cumsum(sizes) - sizes
        total = int(sizes.sum())
        cls = np.empty(total, dtype=np.intp)
        state = np.empty(total, dtype=np.intp)
        after = np.zeros((total, n_timers), dtype=np.int64)
        transition = np.empty(total, dtype=np.intp)
        output = np.empty(total, dtype=np.intp)
        for s in np.unique(states).tolist():
            rows = np.flatnonzero(states == s)
            classes = self.groups[s]
            targets, new_counts, taken = self.rules.advance(
                np.full(rows.size, s), counts[rows], classes
            )
            at = (starts[rows][:, None] + np.arange(classes.size)).reshape(-1)
            cls[at] = np.tile(classes, rows.size)
            state[at] = targets.reshape(-1)
            after[at] = new_counts.reshape(at.size, n_timers)
            transition[at] = taken.reshape(-1)
            output[at] = self._class_outputs(targets, classes, mems[rows])
        last = starts + sizes - 1
        cls[last], state[last], transition[last] = INVALID, self.invalid_state, -1
        output[last] = [self._invalid(m) for m in mems.tolist()]
        return _Level(cls, state, after, transition, output, sizes)

    def _class_outputs(
        self, targets: np.ndarray, classes: np.ndarray, mems: np.ndarray
    ) -> np.ndarray:
        """The outputs' numbers of ticks into ``targets`` (configurations x classes) from
        configurations with memories ``mems``: made once per distinct (raw outputs, memory
        where one is held)."""
        raw = self.raw_ids[targets, classes[None, :]].reshape(-1)
        held = self.holding[targets, classes[None, :]].reshape(-1)
        source = np.repeat(mems, classes.size)
        key = raw * (len(self.memories.values) + 1) + np.where(held, source + 1, 0)
        _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
        flat_targets, flat_classes = targets.reshape(-1), np.tile(classes, mems.size)
        numbers = np.empty(first.size, dtype=np.intp)
        for u, f in enumerate(first.tolist()):
            memory = self.memories.values[int(source[f])]
            outputs = self.tick_outputs(int(flat_targets[f]), int(flat_classes[f]), memory)
            numbers[u] = self._number(outputs)
        return numbers[inverse.reshape(-1)]

    def _invalid(self, memory: int) -> int:
        got = self.invalid_output.get(memory)
        if got is None:
            outputs = self.invalid_outputs(self.memories.values[memory])
            got = self.invalid_output[memory] = self._number(outputs)
        return got

    def _number(self, outputs: Outputs) -> int:
        """``outputs``' number; a new one's memory numbered too."""
        k = self.outputs(outputs)
        if k == len(self.memory_of_output):
            self.memory_of_output.append(self.memories(self.remember(outputs)))
        return k

    def _discover(
        self, level: _Level, lo: int, graph: tuple[list[Config], list[int], list[tuple[int, int]]]
    ) -> np.ndarray:
        """The target configuration of every edge of ``level`` (sources from ``lo`` on);
        those not met before are appended to ``graph`` (configurations, their memories,
        parents) in the order of their first edge."""
        configs, memory, parent = graph
        rules = self.rules
        code = level.state * rules.per_state + rules.encode_counts(level.counts)
        mem = np.array(self.memory_of_output, dtype=np.intp)[level.output]
        key = code * len(self.memories.values) + mem
        _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
        index = np.empty(first.size, dtype=np.intp)
        ends = np.cumsum(level.sizes)
        for u in np.argsort(first, kind="stable").tolist():
            f = int(first[u])
            seen = (int(code[f]), int(mem[f]))
            j = self.known.get(seen)
            if j is None:
                j = self.known[seen] = len(configs)
                memories = self.memories.values
                counts = tuple(level.counts[f].tolist())
                configs.append(Config(int(level.state[f]), counts, memories[seen[1]]))
                memory.append(seen[1])
                source = int(np.searchsorted(ends, f, side="right"))
                parent.append((lo + source, f - int(ends[source] - level.sizes[source])))
            index[u] = j
        out: np.ndarray = index[inverse.reshape(-1)]
        return out
