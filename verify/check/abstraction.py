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

import dataclasses
import operator
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Literal, NamedTuple

import numpy as np

from automaton import Spec, Supervisor, UnsupportedSpecError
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
from verify._memory import collector_paused
from verify.check.frontier import EdgeTable, FrontierSearch
from verify.check.graph import INVALID, Config, Edge, first_indices
from verify.check.widening import Widening
from verify.logic.propcode import output_expr, prev_names, specialize, substitute_outputs
from verify.logic.properties import property_expressions

__all__ = [
    "INVALID", "Abstraction", "Config", "Edge", "Folding", "Patch", "Widening", "build",
    "first_indices", "patched",
]  # fmt: skip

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
    # What another build may reuse (see ``build(like=...)``); and per configuration, the one of
    # ``like`` whose edges it copied (-1: computed here), when this one was built like another.
    work: Any = field(default=None, repr=False, compare=False)
    origin: list[int] | None = field(default=None, repr=False, compare=False)
    # Seen from before the first sample (see ``from_start``): configuration 0 is the start.
    start: bool = False
    # Set on a graph laid over another's configurations (see ``patched``).
    patch: Patch | None = field(default=None, repr=False, compare=False)
    # The edges as columns from a plain build's search (None on one made with other edges).
    table: EdgeTable | None = field(default=None, repr=False, compare=False)

    @property
    def n_edges(self) -> int:
        return sum(len(e) for e in self.edges)

    def live(self) -> list[int]:
        """The configurations reachable from the initial one (every one but in a patched
        graph, which keeps those of the graph it was laid over)."""
        if self.patch is None:
            return list(range(len(self.configs)))
        return [i for i, on in enumerate(self.patch.live) if on]

    def targets(self, i: int) -> list[tuple[int, int]]:
        """The distinct targets of configuration ``i``'s edges, in edge order, each with the
        index of its first edge there."""
        theirs = self._summary_of(i)
        return theirs.targets[i] if theirs is not None else _targets(self.edges[i])

    def fired(self, i: int) -> set[int]:
        """The transitions that edges of configuration ``i`` take (-1: none)."""
        theirs = self._summary_of(i)
        if theirs is None:
            return {e.transition for e in self.edges[i]}
        assert self.patch is not None
        renumber = self.patch.renumber
        return {renumber[t] for t in theirs.fired[i]}

    def distinct_outputs(self, i: int) -> list[tuple[tuple[Value, ...], int]]:
        """The distinct outputs of configuration ``i``'s edges, each with its first edge."""
        theirs = self._summary_of(i)
        return theirs.outputs[i] if theirs is not None else _outputs(self.edges[i])

    def _summary_of(self, i: int) -> _Summary | None:
        """The summary of the graph this one was laid over, where ``i``'s edges are its."""
        if self.patch is None or self.origin is None or self.origin[i] < 0:
            return None
        return _summary(self.patch.like)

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


class Patch(NamedTuple):
    """How a graph laid over ``like``'s configurations (:func:`patched`) relates to it."""

    like: Abstraction
    live: list[bool]  # per configuration: reachable from the initial one here
    renumber: list[int]  # per transition of ``like`` (and -1, last): its index here


class _Summary(NamedTuple):
    """Per configuration of a graph: what the checks of a graph laid over it read."""

    targets: list[list[tuple[int, int]]]
    fired: list[set[int]]
    outputs: list[list[tuple[tuple[Value, ...], int]]]


def _targets(edges: list[Edge]) -> list[tuple[int, int]]:
    """Each distinct target of ``edges`` with its first edge, in order of first appearance."""
    targets = list(map(_TARGET, edges))
    return [(targets[k], k) for k in first_indices(targets)]


def _outputs(edges: list[Edge]) -> list[tuple[tuple[Value, ...], int]]:
    """Each distinct output tuple of ``edges`` with its first edge, in order of appearance."""
    outputs = list(map(_OUTPUTS, edges))
    return [(outputs[k], k) for k in first_indices(outputs)]


_TARGET, _OUTPUTS = operator.itemgetter(1), operator.itemgetter(3)


def _summary(a: Abstraction) -> _Summary:
    """``a``'s summary, made once (kept with its reusable work)."""
    got: _Summary | None = a.work.cache.get("summary")
    if got is None:
        got = a.work.cache["summary"] = _Summary(
            [_targets(edges) for edges in a.edges],
            [{e.transition for e in edges} for edges in a.edges],
            [_outputs(edges) for edges in a.edges],
        )
    return got


def build(
    sup: Supervisor,
    properties: Sequence[Any] = (),
    *,
    like: Abstraction | None = None,
    widen: Widening | None = None,
) -> Abstraction:
    """The reachable configurations and their edges, for ``sup`` and the atoms of ``properties``.

    ``like`` is the abstraction of a spec that may differ from ``sup``'s in its transitions
    (a mutant's original): where the two compare the same things, its partitions are reused,
    and so are the rule's rows, the class groups and the edges of every state whose
    transitions (tried in order) are the same. The result is the same as without ``like``.

    ``widen`` folds one timer's long counts (see :class:`Widening`); the graph is then not
    the supervisor's own but an over- or under-approximation of a family of timeouts.
    """
    builder = _Builder(sup, properties, like)
    if widen is not None:
        builder.widen(widen)
    return builder.explore()


def patched(sup: Supervisor, properties: Sequence[Any], like: Abstraction) -> Abstraction:
    """``like``'s graph with the edges of ``sup``'s configurations where its rule differs:
    every configuration of ``like`` keeps its index (those no run of ``sup`` reaches are
    marked in :attr:`Abstraction.patch`), new ones come after, and a configuration in a state
    whose transitions are unchanged keeps ``like``'s edges as they are (their transition
    indices ``like``'s, see :attr:`Patch.renumber`). What is reachable is the graph
    :func:`build` gives, numbered otherwise; the checks read it through
    :meth:`Abstraction.live`, :meth:`~Abstraction.targets`, :meth:`~Abstraction.fired` and
    :meth:`~Abstraction.distinct_outputs`. Where the partitions differ from ``like``'s, the
    graph :func:`build` gives."""
    builder = _Builder(sup, properties, like)
    if builder.like is None or like.work is None:
        return builder.explore()
    return builder.patch()


class Folding:
    """The folded graphs of one timer of ``sup`` (see :class:`Widening`), each mode built
    when first asked for, all from one set of partitions, rule tables and class groups."""

    def __init__(
        self, sup: Supervisor, properties: Sequence[Any], timer: int, omega: int
    ) -> None:
        self._builder = _Builder(sup, properties, None)
        self._builder.widen(Widening(timer, omega, "over"))  # refuses unfit cuts now
        self.timer, self.omega = timer, omega
        self._graphs: dict[str, Abstraction] = {}

    @property
    def built(self) -> int:
        return len(self._graphs)

    def graph(self, mode: Literal["over", "under", "pumped"]) -> Abstraction:
        got = self._graphs.get(mode)
        if got is None:
            self._builder.widening = Widening(self.timer, self.omega, mode)
            got = self._graphs[mode] = self._builder.explore()
        return got


class _Work(NamedTuple):
    """A build's intermediate results, for builds of specs that differ in transitions only."""

    spec: Spec
    properties: tuple[Any, ...]
    substituted: list[ex.Expr]
    held: set[int]
    key: frozenset[str]  # the guards' comparisons
    inputs: tuple[InputPartition, ...]
    timers: tuple[TimerPartition, ...]
    rules: RuleTables
    out_table: list[list[tuple[Any, ...]]]
    atoms: tuple[list[tuple[bool, ...]], list[list[int]]]
    groups: list[list[int]]
    members: list[list[int]]
    configs: dict[Config, int]  # each configuration's index
    cache: dict[str, Any]  # what graphs laid over this one read, made once


def _tried(spec: Spec, state: str) -> list[tuple[str, str, str, tuple[str, ...]]]:
    """The transitions a state tries, in order: all the rule reads of them there."""
    return [
        (t.name, ex.unparse(t.when), t.target, tuple(t.reset))
        for t in spec.transitions
        if state in t.sources
    ]


def _differ_in_transitions_only(spec: Spec, other: Spec) -> bool:
    return dataclasses.replace(other, transitions=spec.transitions) == spec


class _Plan(NamedTuple):
    """How the edges of a configuration in a state whose rule changed are made from those of
    the same configuration of the graph laid under (positions in the state's class groups)."""

    classes: list[int]  # the state's class groups here
    picks: list[int]  # per edge here (the invalid one last): the edge there it starts from
    relabel: list[int]  # the edges whose class differs from the one picked
    computed: list[int]  # the edges of classes whose rows changed: computed
    renumbered: bool  # whether transitions have other indices here


_HELD: Any = object()
"""Marks an output that the state holds; filled from the configuration's memory."""


def _holding(out_table: list[list[tuple[Any, ...]]]) -> list[list[bool]]:
    """Per state and class: whether some output is held there (filled from the memory)."""
    return [[any(v is _HELD for v in raw) for raw in row] for row in out_table]


def _output_ids(out_table: list[list[tuple[Any, ...]]]) -> np.ndarray:
    """Per state and class: the number of its output tuple among the distinct ones."""
    ids: dict[tuple[Any, ...], int] = {}
    rows = [[ids.setdefault(tuple(raw), len(ids)) for raw in row] for row in out_table]
    return np.array(rows, dtype=np.int64)


class _Builder:
    """Partitions, tables and class groups of one supervisor, then the breadth-first search."""

    by_level = True  # search a level at a time where it applies (the tests compare both)

    def __init__(
        self, sup: Supervisor, properties: Sequence[Any], like: Abstraction | None
    ) -> None:
        self.sup = sup
        self.spec = spec = sup.spec
        self.properties = tuple(properties)
        self.prop_exprs = [e for p in properties for e in property_expressions(p)]
        self.n_states = len(sup.state_names)
        self.n_out = len(sup.output_names)
        base: _Work | None = like.work if like is not None else None
        if base is not None and not (
            base.properties == self.properties and _differ_in_transitions_only(spec, base.spec)
        ):
            base = None
        if base is not None:  # the same states, outputs, timers and properties
            self.substituted, self.held = base.substituted, base.held
        else:
            self.substituted = self._substituted()
            self._refuse_outputs_reading_timers()
            self.held = self._held()
        exprs: list[ex.Expr] = [t.when for t in spec.transitions]
        exprs += [t.while_ for t in spec.timers.values()]
        # Atoms of properties that still name an output (held values) compare it with constants.
        exprs += [e for e in self.substituted if not (ex.names(e) & set(spec.outputs))]
        # What partitions a spec like ``like`` anew: its guards' comparisons.
        self.key = frozenset(
            f"{ex.unparse(a)} {op} {ex.unparse(b)}"
            for t in spec.transitions
            for a, op, b in comparisons(t.when)
        )
        self.base = self._reusable(base, exprs)
        self.like = like if self.base is not None else None
        # The states whose rule differs from the original's: only these are evaluated anew.
        self.fresh = set(range(self.n_states))
        if self.base is not None:
            theirs = self.base.spec
            self.fresh = {
                s for s, n in enumerate(spec.state_names) if _tried(spec, n) != _tried(theirs, n)
            }
            self.rules = RuleTables(
                sup.rule, self.inputs, self.timers, like=self.base.rules, fresh=self.fresh
            )
            self.out_table = self.base.out_table
        else:
            self.rules = RuleTables(sup.rule, self.inputs, self.timers)
            self.out_table = [
                [
                    sup.rule.outputs(s, rep, (0,) * len(self.timers), (_HELD,) * self.n_out)
                    for rep in self.rules.reps
                ]
                for s in range(self.n_states)
            ]
        self.reps = self.rules.reps
        self.widening: Widening | None = None
        self._grouped: tuple[Any, list[list[int]], list[list[int]]] | None = None
        self.holding: list[list[bool]] = self._from_outputs("holding", _holding)
        self._memories: dict[tuple[Value, ...], tuple[Value | None, ...]] = {}

    def _from_outputs(self, name: str, make: Callable[[list[list[tuple[Any, ...]]]], Any]) -> Any:
        """What ``make`` derives from the output table: once for the graphs laid over one."""
        cache = self.base.cache if self.base is not None else {}
        if name not in cache:
            cache[name] = make(self.out_table)
        return cache[name]

    def _reusable(self, base: _Work | None, exprs: list[ex.Expr]) -> _Work | None:
        """``base`` where it applies here (the same partitions), and the partitions."""
        if base is not None and base.key == self.key:
            self.inputs, self.timers = base.inputs, base.timers
            return base
        self.inputs, self.timers = partition(self.spec, exprs)
        if base is not None and (self.inputs, self.timers) == (base.inputs, base.timers):
            return base  # other comparisons, the same cuts
        return None

    def _substituted(self) -> list[ex.Expr]:
        """Every property expression with each state's constant outputs put in, each once
        (in order: many states of a product give the same)."""
        out: dict[ex.Expr, None] = {}
        for state in self.spec.states.values():
            values = {}
            for name, value in state.outputs.items():
                e = output_expr(value)
                if e is not None:
                    values[name] = e
            out.update((substitute_outputs(e, values), None) for e in self.prop_exprs)
        return list(out)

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

        def atoms_of(special: ex.Expr) -> list[int]:
            found = [
                add(flag, partial(_name_function, gen, flag))
                for flag in sorted(ex.names(special) & bool_inputs)  # a bool input is an atom
            ]
            for left, op, right in comparisons(special):
                variables = (ex.names(left) | ex.names(right)) & nonconstant
                if not variables or not variables <= set(spec.inputs):
                    continue
                key = f"{ex.unparse(left)} {op} {ex.unparse(right)}"
                found.append(add(key, partial(_compare_function, gen, op, left, right)))
            return found

        # An expression that does not read prev(state) specializes the same in every state:
        # its atoms are found once (a product of components has many states).
        reads_prev_state = ["state" in prev_names(e) for e in self.substituted]
        found: dict[tuple[int, str | None], list[int]] = {}
        for name in spec.state_names:
            mine: set[int] = set()
            for j, e in enumerate(self.substituted):
                key = (j, name if reads_prev_state[j] else None)
                if key not in found:
                    found[key] = atoms_of(specialize(e, name, state_set))
                mine.update(found[key])
            per_state.append(sorted(mine))
        values = [tuple(bool(f(rep, (), 0)) for f in atom_fns) for rep in self.reps]
        return values, per_state

    def _class_groups(
        self, atoms: tuple[list[tuple[bool, ...]], list[list[int]]]
    ) -> tuple[list[list[int]], list[list[int]]]:
        """Per state, the classes that stand for the others (grouped by everything that can
        tell them apart there: the rule's rows, the outputs of every target, the atoms), and
        each class's representative, the first class of its group."""
        rules, n_classes = self.rules, len(self.reps)
        atom_values, per_state_atoms = atoms
        out_ids = self._from_outputs("out_ids", _output_ids)
        atom_array = np.array(atom_values, dtype=np.int64)  # (classes, atoms)
        n_timers, n_regions = len(self.timers), rules.target.shape[1]
        groups: list[list[int]] = []
        members: list[list[int]] = []
        for s in range(self.n_states):
            if self.base is not None and s not in self.fresh:
                groups.append(self.base.groups[s])
                members.append(self.base.members[s])
                continue
            target = rules.target[s].T  # (classes, timer regions)
            # The outputs of each state the class can enter there (-1 for the others).
            entered = np.zeros((n_classes, self.n_states), dtype=bool)
            entered[np.arange(n_classes)[:, None], target] = True
            signature = np.concatenate(
                [
                    rules.held[s].reshape(n_classes, n_timers),
                    target,
                    rules.reset[s].transpose(1, 0, 2).reshape(n_classes, n_regions * n_timers),
                    rules.transition[s].T,
                    np.where(entered, out_ids.T, -1),
                    atom_array[:, per_state_atoms[s]],
                ],
                axis=1,
                dtype=np.int64,
            )
            seen: dict[bytes, int] = {}
            members.append([seen.setdefault(row.tobytes(), c) for c, row in enumerate(signature)])
            groups.append(sorted(seen.values()))
        return groups, members

    def _groups(self) -> tuple[Any, list[list[int]], list[list[int]]]:
        """Atoms, class groups and members (the same for every graph of this builder)."""
        if self._grouped is None:
            atoms = self.base.atoms if self.base is not None else self._input_atoms()
            self._grouped = (atoms, *self._class_groups(atoms))
        return self._grouped

    @collector_paused()
    def explore(self) -> Abstraction:
        sup, held = self.sup, self.held
        atoms, groups, members = self._groups()
        initial = sup.initial()
        start = Config(
            initial.state,
            tuple(initial.counts),
            tuple(v if k in held else None for k, v in enumerate(initial.outputs)),
        )
        self.index: dict[Config, int] = {start: 0}
        a = Abstraction(sup, self.inputs, self.timers, self.reps, [start], [], [(-1, -1)])
        self._edge_of_class(a, groups, members)
        a.work = _Work(
            spec=self.spec,
            properties=self.properties,
            substituted=self.substituted,
            held=self.held,
            key=self.key,
            inputs=self.inputs,
            timers=self.timers,
            rules=self.rules,
            out_table=self.out_table,
            atoms=atoms,
            groups=groups,
            members=members,
            configs=self.index,
            cache={},
        )
        if self.like is None and self.widening is None and self.by_level:
            self._search_levels(a, groups)
            return a
        copy = self._copier(a) if self.like is not None else None
        origin: list[int] = []
        queue = deque([0])
        while queue:
            i = queue.popleft()
            copied = copy(i, queue) if copy is not None else None
            if copied is None:
                copied = self._edges(a, i, groups[a.configs[i].state], queue), -1
            a.edges.append(copied[0])
            origin.append(copied[1])
        if self.like is not None:
            a.origin = origin
        return a

    def _search_levels(self, a: Abstraction, groups: list[list[int]]) -> None:
        """The graph :meth:`_edges` gives, searched a level at a time, with its columns."""
        graph = FrontierSearch(
            rules=self.rules,
            raw_ids=self._from_outputs("out_ids", _output_ids),
            holding=np.array(self.holding, dtype=bool).reshape(self.n_states, len(self.reps)),
            groups=groups,
            tick_outputs=self._tick_outputs,
            remember=self._remembered,
            invalid_outputs=self._invalid_outputs,
        ).run(a.configs[0])
        a.configs[:], a.edges[:], a.parent[:] = graph.configs, graph.edges, graph.parent
        a.table = graph.table
        self.index.update((c, i) for i, c in enumerate(graph.configs))

    def _edge_of_class(
        self, a: Abstraction, groups: list[list[int]], members: list[list[int]]
    ) -> None:
        for s in range(self.n_states):
            position = {c: k for k, c in enumerate(groups[s])}
            a.edge_of_class.append(
                np.array([position[r] for r in members[s]] + [len(groups[s])], dtype=np.int32)
            )

    def patch(self) -> Abstraction:
        """The graph of :func:`patched`: breadth-first from the initial configuration, the
        edges of ``like``'s configurations in unchanged states taken as they are, the others
        computed (a class whose rows are unchanged copied from ``like``)."""
        like, base = self.like, self.base
        assert like is not None and base is not None
        _, groups, members = self._groups()
        n = len(like.configs)
        configs, kept, parent = list(like.configs), list(like.edges), [(-1, -1)] * n
        a = Abstraction(self.sup, self.inputs, self.timers, self.reps, configs, kept, parent)
        self._edge_of_class(a, groups, members)
        self.index = dict(base.configs)
        names = {t.name: t.index for t in self.spec.transitions}
        renumber = [names.get(t.name, -1) for t in like.sup.spec.transitions] + [-1]
        unchanged = self._unchanged_classes(renumber)
        self._renumber = renumber
        plans: dict[int, _Plan] = {}
        theirs = _summary(like)
        origin = list(range(n))
        seen = [False] * n  # entered the queue: reachable
        seen[0] = True
        added: dict[int, list[Edge]] = {}
        queue, unused = deque([0]), deque[int]()
        while queue:
            i = queue.popleft()
            cfg = a.configs[i]
            if i < n and cfg.state not in self.fresh:
                successors = theirs.targets[i]
            else:
                plan = plans.get(cfg.state) if i < n else None
                if plan is None and i < n and cfg.state in unchanged:
                    plan = plans[cfg.state] = self._plan(cfg.state, unchanged, renumber)
                if plan is None:
                    edges = self._edges(a, i, groups[cfg.state], unused)
                else:
                    edges = self._laid(a, i, plan, unused)
                if i < n:
                    a.edges[i], origin[i] = edges, -1
                else:
                    added[i] = edges
                seen += [False] * (len(a.configs) - len(seen))  # new ones (their parent set)
                successors = _targets(edges)
            for j, k in successors:
                if not seen[j]:
                    seen[j] = True
                    if j < n:
                        a.parent[j] = (i, k)
                    queue.append(j)
        a.edges += [added[i] for i in range(n, len(a.configs))]
        origin += [-1] * (len(a.configs) - n)
        a.origin = origin
        a.patch = Patch(like, seen, renumber)
        return a

    def _copier(self, a: Abstraction) -> Callable[[int, deque[int]], tuple[list[Edge], int] | None]:
        """Copies the edges of a configuration from ``like``: all of them where its state's
        rule is the same there, (edges, the configuration of ``like``); in a state whose rule
        changed, those of the classes whose rows did not, the others computed, (edges, -1);
        None for a configuration ``like`` does not have."""
        like = self.like
        assert like is not None and self.base is not None
        theirs = self.base.configs
        names = {t.name: t.index for t in self.spec.transitions}
        renumber = [names.get(t.name, -1) for t in like.sup.spec.transitions] + [-1]
        unchanged = self._unchanged_classes(renumber) if self.widening is None else {}
        self._renumber = renumber
        plans: dict[int, _Plan] = {}

        def copy(i: int, queue: deque[int]) -> tuple[list[Edge], int] | None:
            cfg = a.configs[i]
            j = theirs.get(cfg)
            if j is None:
                return None
            if cfg.state in self.fresh:
                if cfg.state not in unchanged:
                    return None
                plan = plans.get(cfg.state)
                if plan is None:
                    plan = plans[cfg.state] = self._plan(cfg.state, unchanged, renumber)
                return self._mixed(a, i, j, plan, queue), -1
            edges: list[Edge] = []
            for e in like.edges[j]:
                nxt = like.configs[e.target]
                k = self.index.get(nxt)
                if k is None:
                    k = self.index[nxt] = len(a.configs)
                    a.configs.append(nxt)
                    a.parent.append((i, len(edges)))
                    queue.append(k)
                tr = renumber[e.transition]
                # The same edge where the numbering agrees (before the first new configuration).
                edges.append(
                    e if k == e.target and tr == e.transition else Edge(e.cls, k, tr, e.outputs)
                )
            return edges, j

        return copy

    def _unchanged_classes(self, renumber: list[int]) -> dict[int, list[bool]]:
        """Per state whose rule changed: for each class, whether its rows (target, resets and
        transition, in every timer region) are those of ``like``'s rule."""
        assert self.base is not None
        mine, theirs = self.rules, self.base.rules
        renumbered = np.array(renumber, dtype=np.int64)
        out: dict[int, list[bool]] = {}
        for s in self.fresh:
            same = (
                (mine.target[s] == theirs.target[s]).all(axis=0)
                & (mine.transition[s] == renumbered[theirs.transition[s]]).all(axis=0)
                & (mine.reset[s] == theirs.reset[s]).all(axis=(0, 2))
            )
            out[s] = same.tolist()
        return out

    def _mixed(self, a: Abstraction, i: int, j: int, plan: _Plan, queue: deque[int]) -> list[Edge]:
        """The edges of configuration ``i`` (``j`` in ``like``) in a state whose rule changed:
        a class whose rows are unchanged takes its tick from the edge of its group in ``like``'s
        configuration (the same target, counts, transition and outputs), the others are
        computed; the invalid tick does not depend on the transitions."""
        like = self.like
        assert like is not None
        cfg = a.configs[i]
        changed = [plan.classes[k] for k in plan.computed]
        ticks = iter(self._ticks(cfg, changed, cfg.counts) if changed else [])
        computed = set(plan.computed)
        their_edges, renumber = like.edges[j], self._renumber
        edges: list[Edge] = []
        for k, c in enumerate([*plan.classes, INVALID]):
            if k in computed:
                _, nxt, taken, outputs = next(ticks)
            else:
                e = their_edges[plan.picks[k]]
                nxt, taken, outputs = like.configs[e.target], renumber[e.transition], e.outputs
            edges.append(Edge(c, self._successor(a, nxt, i, k, queue), taken, outputs))
        return edges

    def _plan(self, s: int, unchanged: dict[int, list[bool]], renumber: list[int]) -> _Plan:
        """How the edges of a configuration of ``like`` in state ``s`` (whose rule changed)
        are made from its edges there (see :meth:`_laid`)."""
        like = self.like
        assert like is not None and like.work is not None
        classes, same = self._groups()[1][s], unchanged[s]
        position = like.edge_of_class[s].tolist()
        theirs = like.work.groups[s]  # the class of each edge there
        picks = [position[c] for c in classes] + [position[INVALID]]
        return _Plan(
            classes=classes,
            picks=picks,
            relabel=[k for k, c in enumerate(classes) if same[c] and theirs[picks[k]] != c],
            computed=[k for k, c in enumerate(classes) if not same[c]],
            renumbered=renumber != [*range(len(renumber) - 1), -1],
        )

    def _laid(self, a: Abstraction, i: int, plan: _Plan, queue: deque[int]) -> list[Edge]:
        """The edges of ``like``'s configuration ``i`` in a state whose rule changed, in a
        graph laid over ``like``: a class whose rows are unchanged takes its tick from the edge
        of its group there (the same target, counts, transition and outputs; targets keep
        their indices), the others are computed; the invalid tick does not depend on the
        transitions."""
        like = self.like
        assert like is not None
        cfg = a.configs[i]
        theirs = like.edges[i]
        edges = [theirs[k] for k in plan.picks]
        if plan.renumbered:
            renumber = self._renumber
            edges = [
                e
                if renumber[e.transition] == e.transition
                else e._replace(transition=renumber[e.transition])
                for e in edges
            ]
        for k in plan.relabel:
            edges[k] = edges[k]._replace(cls=plan.classes[k])
        if plan.computed:
            changed = [plan.classes[k] for k in plan.computed]
            ticks = self._ticks(cfg, changed, cfg.counts)
            for k, (c, nxt, taken, outputs) in zip(plan.computed, ticks, strict=True):
                edges[k] = Edge(c, self._successor(a, nxt, i, k, queue), taken, outputs)
        return edges

    def widen(self, widening: Widening) -> None:
        """Build the folded graph of ``widening`` instead of the supervisor's own."""
        t, omega = widening.timer, widening.omega
        if not (0 <= t < len(self.timers) and omega >= 1):
            raise UnsupportedSpecError(f"no timer {t} to widen at {omega}")
        cuts = self.timers[t].cuts
        if not cuts or cuts[-1] != omega + 2 or any(omega < c < omega + 2 for c in cuts):
            raise UnsupportedSpecError(
                f"timer {self.timers[t].name} has cuts {cuts}; widening at {omega} needs the "
                f"top at {omega + 2} and no other cut above {omega}"
            )
        self.widening = widening

    def _ticks(
        self, cfg: Config, classes: list[int], counts: tuple[int, ...]
    ) -> list[tuple[int, Config, int, tuple[Value, ...]]]:
        """(class, next configuration, transition, outputs) of a tick from ``cfg``'s state
        and memory at ``counts``, for each of ``classes``."""
        n_timers = len(self.timers)
        before = np.array([counts], dtype=np.int64).reshape(1, n_timers)
        chosen = np.array(classes, dtype=np.intp)
        targets, new_counts, transitions = self.rules.advance(np.array([cfg.state]), before, chosen)
        out = []
        table, memory = self.out_table, cfg.memory
        # Classes share few distinct (target, counts, outputs): each made once.
        made: dict[tuple[Any, ...], tuple[Config, tuple[Value, ...]]] = {}
        for c, target, after, taken in zip(
            classes,
            targets[0].tolist(),
            new_counts[0].tolist(),
            transitions[0].tolist(),
            strict=True,
        ):
            raw = table[target][c]
            key = (target, *after, raw)
            got = made.get(key)
            if got is None:
                outputs = self._tick_outputs(target, c, memory)
                nxt = Config(target, tuple(after), self._remembered(outputs))
                got = made[key] = (nxt, outputs)
            out.append((c, got[0], taken, got[1]))
        return out

    def _widened(
        self, cfg: Config, classes: list[int]
    ) -> list[tuple[int, Config, int, tuple[Value, ...]]]:
        """The ticks of :meth:`_ticks`, folded as :attr:`widening` says."""
        w = self.widening
        ticks = self._ticks(cfg, classes, cfg.counts)
        if w is None:
            return ticks
        t, omega = w.timer, w.omega
        if cfg.counts[t] != omega:
            if w.mode == "under":
                return [x for x in ticks if x[1].counts[t] != omega]
            return ticks
        folded = []
        for c, nxt, taken, outputs in ticks:
            if nxt.counts[t] == omega + 1:  # counting on, short of the timeout
                nxt = nxt._replace(counts=(*nxt.counts[:t], omega, *nxt.counts[t + 1 :]))
            folded.append((c, nxt, taken, outputs))
        if w.mode == "pumped":
            if not any(x[1] == cfg for x in folded):
                return [x for x in folded if x[1].counts[t] != omega]
            folded = [x for x in folded if x[1].counts[t] != omega or x[1] == cfg]
        counting = [c for c in classes if self.rules.held[cfg.state, c, t]]
        last = (*cfg.counts[:t], omega + 1, *cfg.counts[t + 1 :])
        for x in self._ticks(cfg, counting, last):  # the timeout's tick
            if x not in folded:
                folded.append(x)
        return folded

    def _edges(self, a: Abstraction, i: int, classes: list[int], queue: deque[int]) -> list[Edge]:
        """The edges out of configuration ``i``, one per class group and one invalid; new
        configurations are appended to ``a`` and ``queue``."""
        cfg = a.configs[i]
        n_timers = len(self.timers)
        edges: list[Edge] = []
        for c, nxt, taken, outputs in self._widened(cfg, classes):
            edges.append(Edge(c, self._successor(a, nxt, i, len(edges), queue), taken, outputs))
        outputs = self._invalid_outputs(cfg.memory)
        nxt = Config(self.sup.rule.invalid_state, (0,) * n_timers, self._remembered(outputs))
        edges.append(Edge(INVALID, self._successor(a, nxt, i, len(edges), queue), -1, outputs))
        return edges

    def _tick_outputs(
        self, target: int, cls: int, memory: tuple[Value | None, ...]
    ) -> tuple[Value, ...]:
        """A tick's outputs into state ``target`` under ``cls``, the held ones from ``memory``."""
        raw = self.out_table[target][cls]
        return self._filled(raw, memory) if self.holding[target][cls] else raw

    def _invalid_outputs(self, memory: tuple[Value | None, ...]) -> tuple[Value, ...]:
        """The outputs of an invalid tick from a configuration that remembers ``memory``."""
        bad = self.sup.rule.invalid_state
        memory_in = tuple(_HELD if v is None else v for v in memory)
        raw = self.sup.rule.outputs(bad, self.reps[0], (0,) * len(self.timers), memory_in)
        return self._filled(raw, memory)

    def _successor(self, a: Abstraction, nxt: Config, i: int, k: int, queue: deque[int]) -> int:
        """The index of ``nxt``, entered by edge ``k`` of ``i``; appended if it is new."""
        j = self.index.get(nxt)
        if j is None:
            j = self.index[nxt] = len(a.configs)
            a.configs.append(nxt)
            a.parent.append((i, k))
            queue.append(j)
        return j

    def _filled(self, raw: tuple[Any, ...], memory: tuple[Value | None, ...]) -> tuple[Value, ...]:
        """Outputs with every held one taken from the configuration's memory."""
        return tuple(memory[k] if v is _HELD else v for k, v in enumerate(raw))  # type: ignore[misc]

    def _remembered(self, outputs: tuple[Value, ...]) -> tuple[Value | None, ...]:
        """The memory a configuration keeps of ``outputs`` (edges share few distinct ones)."""
        got = self._memories.get(outputs)
        if got is None:
            got = self._memories[outputs] = tuple(
                v if k in self.held else None for k, v in enumerate(outputs)
            )
        return got


def _name_function(gen: Codegen, name: str) -> Fn:
    return gen.callable(gen.expr(ex.Name(name)))


def _compare_function(gen: Codegen, op: str, left: ex.Expr, right: ex.Expr) -> Fn:
    return gen.callable(gen.compare(op, gen.operand(left), gen.operand(right)))
