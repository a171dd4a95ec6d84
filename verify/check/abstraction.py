"""The exact finite abstraction of a compiled supervisor: an explicit graph of configurations.

A *configuration* is what the supervisor remembers between ticks, made finite without losing
anything a guard or a property can tell apart: the state, the timers' counts saturated just
above the largest duration they are compared with, and the values of the outputs that some
state holds (or that a property reads through ``prev``). Inputs fall into *classes*: the product
of each input's regions (:mod:`automaton.analysis` — real inputs split into open intervals and
points at every constant a guard, an output or a property compares them with), plus one class
for an invalid sample.

Every edge is computed by the supervisor's own generated transition rule on a representative of
its class, so the graph is the executable's semantics; ``tests/verify`` checks, for random
specs, that each edge's representative sample leads ``step`` where the edge goes. Classes that
behave the same in a state (same successor, transition, outputs and property atoms) are merged
there, so a configuration has one edge per distinct behaviour.

    >>> from automaton import load, compile
    >>> a = build(compile(load("specs/pick_and_place.yaml")))
    >>> a.configs[0].state == a.sup.state_names.index("I")
    True
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, NamedTuple

import numpy as np

from automaton import Supervisor, UnsupportedSpecError
from automaton import expr as ex
from automaton.analysis import (
    Codegen,
    Fn,
    InputPartition,
    RuleTables,
    TimerPartition,
    comparisons,
    partition,
)
from automaton.model import BoolDomain, Hold, RealDomain, Value
from verify.logic.propcode import output_expr, prev_names, specialize, substitute_outputs
from verify.logic.properties import property_expressions

__all__ = ["INVALID", "Abstraction", "Config", "Edge", "build"]

INVALID = -1
"""The class of an invalid sample."""


class Config(NamedTuple):
    """A configuration: state index, saturated timer counts, remembered output values.

    ``memory`` has one entry per output: its value where some state holds it or a property
    reads ``prev`` of it, else None.
    """

    state: int
    counts: tuple[int, ...]
    memory: tuple[Value | None, ...]


class Edge(NamedTuple):
    """One tick from a configuration under a class (INVALID for an invalid sample)."""

    cls: int
    target: int  # index of the next configuration
    transition: int  # index in spec.transitions, -1 when the state stayed
    outputs: tuple[Value, ...]


@dataclass
class Abstraction:
    sup: Supervisor
    inputs: tuple[InputPartition, ...]
    timers: tuple[TimerPartition, ...]
    representatives: list[dict[str, Any]]
    configs: list[Config] = field(default_factory=list)
    edges: list[list[Edge]] = field(default_factory=list)
    parent: list[tuple[int, int]] = field(default_factory=list)  # (config, edge index) or (-1, -1)
    # Per state: for every class (and INVALID, last), the index of its edge in a configuration
    # of that state (edges follow the state's class groups, then the invalid edge).
    edge_of_class: list[np.ndarray] = field(default_factory=list)

    @property
    def n_edges(self) -> int:
        return sum(len(e) for e in self.edges)

    def sample(self, cls: int, t: float) -> dict[str, Any]:
        """A concrete sample of class ``cls`` at time ``t`` (an invalid one for INVALID)."""
        if cls == INVALID:
            first = next(iter(self.sup.spec.inputs), None)
            return {"t": t, first: None} if first else {"t": t, "!invalid": True}
        return {"t": t, **self.representatives[cls]}

    def path_to(self, config: int) -> list[tuple[int, Edge]]:
        """The shortest path (breadth-first) from the initial configuration: (from, edge)."""
        steps: list[tuple[int, Edge]] = []
        while config != 0:
            pred, k = self.parent[config]
            steps.append((pred, self.edges[pred][k]))
            config = pred
        return steps[::-1]


def build(sup: Supervisor, properties: Sequence[Any] = ()) -> Abstraction:
    """The reachable configurations and their edges, for ``sup`` and the atoms of ``properties``."""
    return _Builder(sup, properties).explore()


_HELD: Any = object()
"""Marks an output that the state holds; filled from the configuration's memory."""


class _Builder:
    """Partitions, tables and class groups of one supervisor, then the breadth-first search."""

    def __init__(self, sup: Supervisor, properties: Sequence[Any]) -> None:
        self.sup = sup
        self.spec = spec = sup.spec
        self.prop_exprs = [e for p in properties for e in property_expressions(p)]
        self.substituted = self._substituted()
        exprs: list[ex.Expr] = [t.when for t in spec.transitions]
        exprs += [t.while_ for t in spec.timers.values()]
        # Atoms of properties that still name an output (held values) compare it with constants.
        exprs += [e for e in self.substituted if not (ex.names(e) & set(spec.outputs))]
        self._refuse_outputs_reading_timers()
        self.inputs, self.timers = partition(spec, exprs)
        self.rules = RuleTables(sup.rule, self.inputs, self.timers)
        self.reps = self.rules.reps
        self.n_states = len(sup.state_names)
        self.n_out = len(sup.output_names)
        self.held = self._held()
        self.out_table = [
            [
                sup.rule.outputs(s, rep, (0,) * len(self.timers), (_HELD,) * self.n_out)
                for rep in self.reps
            ]
            for s in range(self.n_states)
        ]

    def _substituted(self) -> list[ex.Expr]:
        """Every property expression with each state's constant outputs put in."""
        out: list[ex.Expr] = []
        for state in self.spec.states.values():
            values = {}
            for name, value in state.outputs.items():
                e = output_expr(value)
                if e is not None:
                    values[name] = e
            out += [substitute_outputs(e, values) for e in self.prop_exprs]
        return out

    def _refuse_outputs_reading_timers(self) -> None:
        spec = self.spec
        for state in spec.states.values():
            for name, value in state.outputs.items():
                if not isinstance(value, Hold | str | float | bool) and ex.names(value) & set(
                    spec.timers
                ):
                    raise UnsupportedSpecError(
                        f"output {name} of state {state.name} reads a timer; the abstraction "
                        "needs outputs that depend on the state and the tick's inputs only"
                    )

    def _held(self) -> set[int]:
        """The outputs a configuration remembers: held by a state, or read with prev."""
        spec, names = self.spec, self.sup.output_names
        held = {
            k
            for k, name in enumerate(names)
            if any(isinstance(st.outputs[name], Hold) for st in spec.states.values())
        }
        for e in self.prop_exprs:
            held |= {k for k, name in enumerate(names) if name in prev_names(e)}
        for k in held:
            name = names[k]
            domain = spec.outputs[name].domain
            if isinstance(domain, RealDomain) and any(
                not isinstance(st.outputs[name], Hold | float) for st in spec.states.values()
            ):
                raise UnsupportedSpecError(
                    f"output {name} is a real computed from inputs and is held (or read with "
                    "prev); the abstraction cannot remember it exactly"
                )
        return held

    def _input_atoms(self) -> tuple[list[tuple[bool, ...]], list[list[int]]]:
        """Atoms of properties over inputs alone, evaluated per class (part of a class's
        behaviour in a state), and per state the atoms that still matter once prev(state) is
        known."""
        spec = self.spec
        gen = Codegen(spec)
        nonconstant = {"state", *spec.inputs, *spec.timers, *spec.outputs}
        state_set = frozenset(spec.state_names)
        atom_index: dict[str, int] = {}
        atom_fns: list[Fn] = []
        per_state: list[list[int]] = []
        bool_inputs = {n for n, i in spec.inputs.items() if isinstance(i.domain, BoolDomain)}

        def add(key: str, make: Callable[[], Fn]) -> int:
            if key not in atom_index:
                atom_index[key] = len(atom_fns)
                atom_fns.append(make())
            return atom_index[key]

        for name in spec.state_names:
            mine: set[int] = set()
            for e in self.substituted:
                special = specialize(e, name, state_set)
                for flag in sorted(ex.names(special) & bool_inputs):  # a bool input is an atom
                    mine.add(add(flag, partial(_name_function, gen, flag)))
                for left, op, right in comparisons(special):
                    variables = (ex.names(left) | ex.names(right)) & nonconstant
                    if not variables or not variables <= set(spec.inputs):
                        continue
                    key = f"{ex.unparse(left)} {op} {ex.unparse(right)}"
                    mine.add(add(key, partial(_compare_function, gen, op, left, right)))
            per_state.append(sorted(mine))
        values = [tuple(bool(f(rep, (), 0)) for f in atom_fns) for rep in self.reps]
        return values, per_state

    def _class_groups(self) -> tuple[list[list[int]], list[list[int]]]:
        """Per state, the classes that stand for the others (grouped by everything that can
        tell them apart there), and each class's representative."""
        rules, out_table = self.rules, self.out_table
        atom_values, per_state_atoms = self._input_atoms()
        groups: list[list[int]] = []
        members: list[list[int]] = []
        for s in range(self.n_states):
            seen: dict[Any, int] = {}
            rep_of: list[int] = []
            relevant = per_state_atoms[s]
            for c in range(len(self.reps)):
                target_row = tuple(rules.target[s, :, c].tolist())
                signature = (
                    tuple(rules.held[s, c].tolist()),
                    target_row,
                    tuple(map(tuple, rules.reset[s, :, c].tolist())),
                    tuple(rules.transition[s, :, c].tolist()),
                    tuple(tuple(out_table[t][c]) for t in sorted(set(target_row))),
                    tuple(atom_values[c][k] for k in relevant),
                )
                rep_of.append(seen.setdefault(signature, c))
            groups.append(sorted(seen.values()))
            members.append(rep_of)
        return groups, members

    def explore(self) -> Abstraction:
        sup, held = self.sup, self.held
        groups, members = self._class_groups()
        initial = sup.initial()
        start = Config(
            initial.state,
            tuple(initial.counts),
            tuple(v if k in held else None for k, v in enumerate(initial.outputs)),
        )
        self.index: dict[Config, int] = {start: 0}
        a = Abstraction(sup, self.inputs, self.timers, self.reps, [start], [], [(-1, -1)])
        for s in range(self.n_states):
            position = {c: k for k, c in enumerate(groups[s])}
            a.edge_of_class.append(
                np.array([position[r] for r in members[s]] + [len(groups[s])], dtype=np.int32)
            )
        queue = deque([0])
        while queue:
            i = queue.popleft()
            a.edges.append(self._edges(a, i, groups[a.configs[i].state], queue))
        return a

    def _edges(self, a: Abstraction, i: int, classes: list[int], queue: deque[int]) -> list[Edge]:
        """The edges out of configuration ``i``, one per class group and one invalid; new
        configurations are appended to ``a`` and ``queue``."""
        cfg = a.configs[i]
        n_timers = len(self.timers)
        bad = self.sup.state_names.index(self.spec.on_invalid)
        before = np.array([cfg.counts], dtype=np.int64).reshape(1, n_timers)
        targets, new_counts, transitions = self.rules.advance(np.array([cfg.state]), before)
        edges: list[Edge] = []
        for c in [*classes, INVALID]:
            if c == INVALID:
                target, after, tr = bad, (0,) * n_timers, -1
                memory_in = tuple(_HELD if v is None else v for v in cfg.memory)
                raw = self.sup.rule.outputs(bad, self.reps[0], after, memory_in)
            else:
                target = int(targets[0, c])
                after = tuple(int(x) for x in new_counts[0, c])
                tr = int(transitions[0, c])
                raw = self.out_table[target][c]
            outputs: tuple[Value, ...] = tuple(
                cfg.memory[k] if raw[k] is _HELD else raw[k]  # type: ignore[misc]
                for k in range(self.n_out)
            )
            memory = tuple(v if k in self.held else None for k, v in enumerate(outputs))
            nxt = Config(target, after, memory)
            j = self.index.get(nxt)
            if j is None:
                j = self.index[nxt] = len(a.configs)
                a.configs.append(nxt)
                a.parent.append((i, len(edges)))
                queue.append(j)
            edges.append(Edge(c, j, tr, outputs))
        return edges


def _name_function(gen: Codegen, name: str) -> Fn:
    return gen.callable(gen.expr(ex.Name(name)))


def _compare_function(gen: Codegen, op: str, left: ex.Expr, right: ex.Expr) -> Fn:
    return gen.callable(gen.compare(op, gen.operand(left), gen.operand(right)))
