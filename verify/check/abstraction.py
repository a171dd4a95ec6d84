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
from collections.abc import Sequence
from dataclasses import dataclass, field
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
    spec = sup.spec
    exprs: list[ex.Expr] = [t.when for t in spec.transitions]
    exprs += [t.while_ for t in spec.timers.values()]
    prop_exprs = [e for p in properties for e in property_expressions(p)]
    substituted: list[ex.Expr] = []
    for state in spec.states.values():
        values = {}
        for name, value in state.outputs.items():
            e = output_expr(value)
            if e is not None:
                values[name] = e
        substituted += [substitute_outputs(e, values) for e in prop_exprs]
    # Atoms of properties that still name an output (held values) compare it with constants.
    exprs += [e for e in substituted if not (ex.names(e) & set(spec.outputs))]
    for state in spec.states.values():
        for name, value in state.outputs.items():
            if not isinstance(value, Hold | str | float | bool) and ex.names(value) & set(
                spec.timers
            ):
                raise UnsupportedSpecError(
                    f"output {name} of state {state.name} reads a timer; the abstraction "
                    "needs outputs that depend on the state and the tick's inputs only"
                )
    inputs, timers = partition(spec, exprs)
    rules = RuleTables(sup.rule, inputs, timers)
    reps = rules.reps
    n_classes = len(reps)
    n_states = len(sup.state_names)
    n_out = len(sup.output_names)

    # Which outputs the configuration remembers.
    held = {
        k
        for k, name in enumerate(sup.output_names)
        if any(isinstance(st.outputs[name], Hold) for st in spec.states.values())
    }
    for e in prop_exprs:
        held |= {k for k, name in enumerate(sup.output_names) if name in prev_names(e)}
    for k in held:
        name = sup.output_names[k]
        domain = spec.outputs[name].domain
        if isinstance(domain, RealDomain) and any(
            not isinstance(st.outputs[name], Hold | float) for st in spec.states.values()
        ):
            raise UnsupportedSpecError(
                f"output {name} is a real computed from inputs and is held (or read with "
                "prev); the abstraction cannot remember it exactly"
            )

    # Outputs per (state, class); held entries are filled from the configuration.
    marker: Any = object()
    out_table = [
        [sup.rule.outputs(s, rep, (0,) * len(timers), (marker,) * n_out) for rep in reps]
        for s in range(n_states)
    ]

    # Atoms of properties over inputs alone, evaluated per class: part of a class's behaviour
    # in a state. Each state keeps only the atoms that still matter once prev(state) is known.
    gen = Codegen(spec)
    nonconstant = {"state", *spec.inputs, *spec.timers, *spec.outputs}
    state_set = frozenset(spec.state_names)
    atom_index: dict[str, int] = {}
    atom_fns: list[Fn] = []
    per_state_atoms: list[list[int]] = []
    bool_inputs = {n for n, i in spec.inputs.items() if isinstance(i.domain, BoolDomain)}
    for name in spec.state_names:
        mine: set[int] = set()
        for e in substituted:
            special = specialize(e, name, state_set)
            for flag in sorted(ex.names(special) & bool_inputs):  # a bool input is an atom
                key = flag
                if key not in atom_index:
                    atom_index[key] = len(atom_fns)
                    atom_fns.append(gen.callable(gen.expr(ex.Name(flag))))
                mine.add(atom_index[key])
            for left, op, right in comparisons(special):
                variables = (ex.names(left) | ex.names(right)) & nonconstant
                if not variables or not variables <= set(spec.inputs):
                    continue
                key = f"{ex.unparse(left)} {op} {ex.unparse(right)}"
                if key not in atom_index:
                    atom_index[key] = len(atom_fns)
                    atom_fns.append(
                        gen.callable(gen.compare(op, gen.operand(left), gen.operand(right)))
                    )
                mine.add(atom_index[key])
        per_state_atoms.append(sorted(mine))
    atom_values = [tuple(bool(f(rep, (), 0)) for f in atom_fns) for rep in reps]

    # Classes grouped per state by everything that can tell them apart there.
    groups: list[list[int]] = []
    members: list[list[int]] = []  # per state: the representative of each class
    for s in range(n_states):
        seen: dict[Any, int] = {}
        rep_of: list[int] = []
        relevant = per_state_atoms[s]
        for c in range(n_classes):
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

    bad = sup.state_names.index(spec.on_invalid)
    initial = sup.initial()
    start = Config(
        initial.state,
        tuple(initial.counts),
        tuple(v if k in held else None for k, v in enumerate(initial.outputs)),
    )
    index: dict[Config, int] = {start: 0}
    a = Abstraction(sup, inputs, timers, reps, [start], [], [(-1, -1)])
    for s in range(n_states):
        position = {c: k for k, c in enumerate(groups[s])}
        a.edge_of_class.append(
            np.array([position[r] for r in members[s]] + [len(groups[s])], dtype=np.int32)
        )
    queue = deque([0])
    while queue:
        i = queue.popleft()
        cfg = a.configs[i]
        classes = groups[cfg.state]
        states = np.array([cfg.state])
        before = np.array([cfg.counts], dtype=np.int64).reshape(1, len(timers))
        targets, new_counts, transitions = rules.advance(states, before)
        edges: list[Edge] = []
        for c in [*classes, INVALID]:
            if c == INVALID:
                target, after, tr = bad, (0,) * len(timers), -1
                raw = sup.rule.outputs(
                    bad, reps[0], after, tuple(marker if v is None else v for v in cfg.memory)
                )
            else:
                target = int(targets[0, c])
                after = tuple(int(x) for x in new_counts[0, c])
                tr = int(transitions[0, c])
                raw = out_table[target][c]
            outputs: tuple[Value, ...] = tuple(
                cfg.memory[k] if raw[k] is marker else raw[k]  # type: ignore[misc]
                for k in range(n_out)
            )
            memory = tuple(v if k in held else None for k, v in enumerate(outputs))
            nxt = Config(target, after, memory)
            j = index.get(nxt)
            if j is None:
                j = index[nxt] = len(a.configs)
                a.configs.append(nxt)
                a.parent.append((i, len(edges)))
                queue.append(j)
            edges.append(Edge(c, j, tr, outputs))
        a.edges.append(edges)
    return a
