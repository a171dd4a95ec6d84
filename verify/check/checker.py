"""``taskvet check``: built-in checks and the spec's properties, proved on the abstraction.

    >>> from automaton import load
    >>> report = check(load("specs/pick_and_place.yaml"))
    >>> all(r.status == "holds" for r in report.results)
    True

Every verdict is exact for the executable (see :mod:`verify.abstraction`). A property that fails
comes with the shortest counterexample (breadth-first), as a trace that ``taskvet run`` replays
to the same states. A property whose trigger can never happen is *vacuous*, not proved.

On a tick whose sample was invalid the inputs are unknown: every comparison that reads an input
is false there (the logic around it applies as usual), and an invariant that reads an input is
not required to hold on that tick.
"""

from __future__ import annotations

import itertools
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Literal

from automaton import Spec, Supervisor, compile
from automaton import expr as ex
from automaton.analysis import IN_RANGE, Codegen, component_moves
from automaton.model import RealDomain
from verify.check.abstraction import (
    INVALID,
    Abstraction,
    Edge,
    Widening,
    build,
    patched,
)
from verify.check.evaluator import Evaluator
from verify.check.fair import MonitorStep, fair_event, fair_lasso, satisfiable
from verify.check.initial import from_start
from verify.logic.ltl import Atom, Unary, atoms, future_free
from verify.logic.past import PastMonitor
from verify.logic.propcode import required_on_invalid_ticks
from verify.logic.properties import (
    TEMPORAL_KINDS,
    Assumption,
    Property,
    assumptions_of,
    parse_assumptions,
    parse_properties,
)

__all__ = ["Counterexample", "Report", "Result", "check"]

Status = Literal["holds", "fails", "vacuous"]


@dataclass(frozen=True, slots=True)
class Counterexample:
    """A run that shows a verdict: samples to replay, and what the supervisor did on each."""

    samples: tuple[dict[str, Any], ...]
    steps: tuple[dict[str, Any], ...]
    loop_start: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {"steps": list(self.steps), "loop_start": self.loop_start}


@dataclass(frozen=True, slots=True)
class Result:
    name: str
    kind: str
    status: Status
    message: str = ""
    counterexample: Counterexample | None = None
    assumptions: tuple[str, ...] = ()
    line: int = 0

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "status": self.status,
            "message": self.message,
            "assumptions": list(self.assumptions),
            "counterexample": None
            if self.counterexample is None
            else self.counterexample.to_json(),
        }


@dataclass(frozen=True, slots=True)
class Report:
    spec: Spec
    results: tuple[Result, ...]
    configurations: int
    edges: int
    seconds: float = field(compare=False)

    @property
    def ok(self) -> bool:
        return all(r.status == "holds" for r in self.results)

    def to_json(self) -> dict[str, Any]:
        return {
            "spec": self.spec.file,
            "sha256": self.spec.sha256,
            "model": {"configurations": self.configurations, "edges": self.edges},
            "seconds": round(self.seconds, 6),
            "results": [r.to_json() for r in self.results],
        }


EdgePath = list[tuple[int, Edge]]


def _counterexample(
    a: Abstraction, path: EdgePath, loop_start: int | None = None
) -> Counterexample:
    """Concrete samples along ``path``, replayed through ``step`` for the states and timers
    (seen from the start, the start's edge is no sample: it is left out)."""
    if a.start:
        path = path[1:]
        loop_start = None if loop_start is None else loop_start - 1
    period = a.sup.spec.period
    samples = tuple(a.sample(edge.cls, float(period * (k + 1))) for k, (_, edge) in enumerate(path))
    ticks = a.sup.run(samples)
    steps = tuple(
        {
            "tick": tick.tick,
            "inputs": {k: v for k, v in sample.items() if k != "t"},
            "state": tick.state,
            "outputs": tick.outputs,
            "timers": tick.timers,
        }
        for sample, tick in zip(samples, ticks, strict=True)
    )
    return Counterexample(samples, steps, loop_start)


def _first(a: Abstraction, values: list[list[bool]]) -> tuple[int, Edge] | None:
    """The first edge (breadth-first) where a column of :meth:`Evaluator.values` is true."""
    for i, row in enumerate(values):
        if any(row):
            return i, a.edges[i][next(k for k, v in enumerate(row) if v)]
    return None


def _invariant_step(a: Abstraction, p: Property, ev: Evaluator) -> MonitorStep:
    """The invariant's monitor: its event is a tick that violates it."""
    values = ev.values(p.parts[""])
    skip_invalid = not required_on_invalid_ticks(p.parts[""], a.sup.spec)
    edges = a.edges

    def step(m: None, i: int, k: int) -> tuple[None, bool]:
        return None, not values[i][k] and not (skip_invalid and edges[i][k].cls == INVALID)

    return step


def _invariant(a: Abstraction, p: Property, ev: Evaluator) -> Result:
    expr = p.parts[""]
    values = ev.values(expr)
    skip_invalid = not required_on_invalid_ticks(expr, a.sup.spec)
    for i, edges in enumerate(a.edges):  # configurations in breadth-first order
        row = values[i]
        if all(row):
            continue
        k = _first_false(row, edges, skip_invalid)
        if k is not None:
            cex = _counterexample(a, [*a.path_to(i), (i, edges[k])])
            return Result(
                p.name, p.kind, "fails", f"violated {_at(len(cex.steps) - 1)}", cex, line=p.line
            )
    return Result(p.name, p.kind, "holds", line=p.line)


def _first_false(row: list[bool], edges: list[Edge], skip_invalid: bool) -> int | None:
    """The first edge where ``row`` is false (the invalid tick skipped if so told)."""
    k = 0  # the values are bools (see ``Evaluator.values``)
    while True:
        try:
            k = row.index(False, k)  # a C scan: rows are long, false values rare
        except ValueError:
            return None
        if not (skip_invalid and edges[k].cls == INVALID):
            return k
        k += 1


def _reachable(a: Abstraction, p: Property, ev: Evaluator) -> Result:
    values = ev.values(p.parts[""])
    if "avoiding" in p.parts:
        path = _reach_avoiding(a, values, ev.values(p.parts["avoiding"]))
    else:
        hit = _first(a, values)
        path = None if hit is None else [*a.path_to(hit[0]), hit]
    if path is None:
        avoiding = " without passing through 'avoiding'" if "avoiding" in p.parts else ""
        return Result(p.name, p.kind, "fails", f"no run reaches it{avoiding}", line=p.line)
    cex = _counterexample(a, path)
    return Result(p.name, p.kind, "holds", _witness(len(cex.steps)), cex, line=p.line)


def _at(tick: int) -> str:
    """Where a violation is: a tick, or (-1) the initial configuration."""
    return f"at tick {tick}" if tick >= 0 else "in the initial configuration"


def _witness(ticks: int) -> str:
    return f"witness of {ticks} ticks" if ticks else "the initial configuration satisfies it"


def _reach_step(p: Property, ev: Evaluator) -> MonitorStep:
    """The reachability property's monitor: its event is the target reached with no avoided
    tick before it (its memory: whether an avoided tick has passed)."""
    target = ev.values(p.parts[""])
    avoid = ev.values(p.parts["avoiding"]) if "avoiding" in p.parts else None

    def step(gone: bool, i: int, k: int) -> tuple[bool, bool]:
        if gone or target[i][k]:
            return gone, not gone
        return avoid is not None and avoid[i][k], False

    return step


def _reach_avoiding(
    a: Abstraction, target: list[list[bool]], avoid: list[list[bool]]
) -> EdgePath | None:
    """The shortest path to a tick satisfying ``target`` on which no earlier tick satisfied
    ``avoid`` (breadth-first over the configurations, cut at every avoided tick); both are
    columns of :meth:`Evaluator.values`."""
    parent: dict[int, tuple[int, Edge] | None] = {0: None}
    queue = deque([0])
    while queue:
        i = queue.popleft()
        for k, edge in enumerate(a.edges[i]):
            if target[i][k]:
                path = [(i, edge)]
                back = parent[i]
                while back is not None:
                    path.append(back)
                    back = parent[back[0]]
                return path[::-1]
            if not avoid[i][k] and edge.target not in parent:
                parent[edge.target] = (i, edge)
                queue.append(edge.target)
    return None


def _product(
    a: Abstraction,
    start: Any,
    step: Callable[[Any, int, int], tuple[Any, bool]],
    ev: Evaluator,
    reads: list[list[list[bool]]],
) -> EdgePath | None:
    """Breadth-first over (configuration, monitor); the shortest path to a violation.
    ``step(memory, configuration, edge index)`` gives the next memory and whether it broke,
    from the memory and the columns ``reads`` alone: of the edges of a configuration that
    agree on those and on the target, the first stands for all (the same search)."""
    seen: dict[tuple[int, Any], tuple[tuple[int, Any], int, Edge] | None] = {(0, start): None}
    queue = deque([(0, start)])
    while queue:
        node = queue.popleft()
        i, m = node
        edges = a.edges[i]
        for k in ev.distinct_edges(i, reads):
            edge = edges[k]
            m2, bad = step(m, i, k)
            if bad:
                path = [(i, edge)]
                back = seen[node]
                while back is not None:
                    prev_node, _pi, prev_edge = back
                    path.append((prev_node[0], prev_edge))
                    back = seen[prev_node]
                return path[::-1]
            nxt = (edge.target, m2)
            if nxt not in seen:
                seen[nxt] = (node, i, edge)
                queue.append(nxt)
    return None


def _triggered(values: list[list[bool]]) -> bool:
    return any(any(row) for row in values)


def _response_step(p: Property, ev: Evaluator) -> MonitorStep:
    """The response's monitor: its memory is the age of the oldest unanswered 'if' (None when
    there is none); its event, a tick where that age reaches ``within`` unanswered."""
    trigger, goal = ev.values(p.parts["if"]), ev.values(p.parts["then"])
    within = p.within if p.within is not None else 0

    def step(m: int | None, i: int, k: int) -> tuple[int | None, bool]:
        if goal[i][k]:
            return None, False
        m2 = (0 if trigger[i][k] else None) if m is None else m + 1
        return m2, m2 is not None and m2 >= within

    return step


def _response(a: Abstraction, p: Property, ev: Evaluator) -> Result:
    trigger = ev.values(p.parts["if"])
    within = p.within if p.within is not None else 0
    if not _triggered(trigger):
        return Result(p.name, p.kind, "vacuous", "its 'if' can never hold", line=p.line)
    reads = [trigger, ev.values(p.parts["then"])]
    path = _product(a, None, _response_step(p, ev), ev, reads)
    if path is None:
        return Result(p.name, p.kind, "holds", line=p.line)
    cex = _counterexample(a, path)
    return Result(
        p.name,
        p.kind,
        "fails",
        f"'then' did not hold within {within} ticks of 'if'",
        cex,
        line=p.line,
    )


def _precedence_step(p: Property, ev: Evaluator) -> MonitorStep:
    """The precedence's monitor: its memory is whether 'before' has held; its event, 'then'
    before that."""
    before, then = ev.values(p.parts["before"]), ev.values(p.parts["then"])

    def step(seen: bool, i: int, k: int) -> tuple[bool, bool]:
        if then[i][k] and not seen:
            return seen, True
        return seen or before[i][k], False

    return step


def _precedence(a: Abstraction, p: Property, ev: Evaluator) -> Result:
    if not _triggered(ev.values(p.parts["then"])):
        return Result(p.name, p.kind, "vacuous", "its 'then' can never hold", line=p.line)
    reads = [ev.values(p.parts["before"]), ev.values(p.parts["then"])]
    path = _product(a, False, _precedence_step(p, ev), ev, reads)
    if path is None:
        return Result(p.name, p.kind, "holds", line=p.line)
    cex = _counterexample(a, path)
    return Result(p.name, p.kind, "fails", "'then' held before 'before' ever did", cex, line=p.line)


# ---------------------------------------------------------------------------- built-in checks


def _reached(a: Abstraction) -> set[int]:
    return {a.configs[i].state for i in a.live()}


def _fired(a: Abstraction) -> set[int]:
    """The transitions some reachable tick takes (-1: a tick where the state stayed)."""
    return set().union(*(a.fired(i) for i in a.live()))


def _unreachable_states(a: Abstraction) -> Result:
    if a.sup.spec.components:
        missing = _unreachable_locations(a)
    else:
        reached = _reached(a)
        missing = [n for k, n in enumerate(a.sup.state_names) if k not in reached]
    if missing:
        return Result(
            "unreachable_states", "builtin", "fails", f"no run reaches {', '.join(missing)}"
        )
    return Result("unreachable_states", "builtin", "holds")


def _unreachable_locations(a: Abstraction) -> list[str]:
    """A composed spec's unreachable states are its components' (``gate.raising``)."""
    spec = a.sup.spec
    reached = {spec.state_names[s] for s in _reached(a)}
    return [
        c.qualify(loc)
        for i, c in enumerate(spec.components)
        for loc in c.states
        if not any(spec.places[name][i] == loc for name in reached)
    ]


def _dead_moves(a: Abstraction) -> Result:
    """A composed spec's dead transitions are its components' that no reachable tick takes."""
    spec = a.sup.spec
    fired = {
        name
        for t in _fired(a)
        if t >= 0
        for name in component_moves(spec.transitions[t])
    }
    reached = {spec.state_names[s] for s in _reached(a)}
    notes = []
    for i, c in enumerate(spec.components):
        for u in c.updates:
            t = u.transition
            if c.qualify(t.name) in fired:
                continue
            seen = any(spec.places[name][i] in t.sources for name in reached)
            why = ("it never fires where it could (its guard never holds there, or earlier "
                   "transitions always fire first)" if seen
                   else "none of its source states is reachable")
            notes.append(f"{c.qualify(t.name)} ({c.name}, from {', '.join(t.sources)}): {why}")
    if not notes:
        return Result("dead_transitions", "builtin", "holds")
    return Result("dead_transitions", "builtin", "fails", "; ".join(notes))


def _dead_transitions(a: Abstraction) -> Result:
    spec = a.sup.spec
    if spec.components:
        return _dead_moves(a)
    fired = _fired(a)
    dead = [tr for tr in spec.transitions if tr.index not in fired]
    if not dead:
        return Result("dead_transitions", "builtin", "holds")

    gen = Codegen(spec)
    reached = _reached(a)
    notes = []
    region_counts = [
        list(c)
        for c in itertools.product(
            *[[t.representative(r) for r in range(t.size)] for t in a.timers]
        )
    ]
    for tr in dead:
        guard = gen.callable(gen.expr(tr.when))
        satisfiable = any(
            guard(rep, counts, a.sup.state_names.index(src))
            for src in tr.sources
            for rep in a.representatives
            for counts in region_counts
        )
        if not satisfiable:
            why = "its guard can never hold"
        elif not any(spec.state_names.index(s) in reached for s in tr.sources):
            why = "none of its source states is reachable"
        else:
            why = "earlier transitions always fire first (shadowed)"
        notes.append(f"{tr.name} ({tr.path}): {why}")
    return Result("dead_transitions", "builtin", "fails", "; ".join(notes))


def reaching(
    a: Abstraction, states: set[int], usable: Callable[[int, Edge], bool] | None = None
) -> set[int]:
    """The reachable configurations of ``a`` with a path to one in ``states`` (state
    indices), along edges ``usable(configuration, edge)`` allows (every edge without it)."""
    back: list[list[int]] = [[] for _ in a.configs]
    live = a.live()
    for i in live:
        if usable is None:
            for j, _ in a.targets(i):
                back[j].append(i)
            continue
        for e in a.edges[i]:
            if usable(i, e):
                back[e.target].append(i)
    good = {i for i in live if a.configs[i].state in states}
    queue = deque(good)
    while queue:
        j = queue.popleft()
        for i in back[j]:
            if i not in good:
                good.add(i)
                queue.append(i)
    return good


def _traps(a: Abstraction) -> Result:
    spec = a.sup.spec
    finals = {spec.state_names.index(s) for s in spec.final_states}
    if not finals:
        return Result("traps", "builtin", "holds", "no final state declared")
    good = reaching(a, finals)
    traps = [i for i in a.live() if i not in good]
    if not traps:
        return Result("traps", "builtin", "holds")
    first = traps[0]
    states = sorted({spec.state_names[a.configs[i].state] for i in traps})
    cex = _counterexample(a, a.path_to(first))
    entry = cex.steps[-1]["inputs"] if cex.steps else {}
    return Result(
        "traps",
        "builtin",
        "fails",
        f"no final state is reachable from {', '.join(states)}; entered with {entry}",
        cex,
    )


def _variables_in_range(a: Abstraction) -> Result:
    """A composed spec's variables never leave their ranges: the first update that would
    is a run to a place of its own (``IN_RANGE`` false there)."""
    spec = a.sup.spec
    outside = {
        k for k, name in enumerate(spec.state_names)
        if spec.states[name].outputs.get(IN_RANGE) is False
    }
    # The first hit is the shallowest: configurations are in breadth-first order.
    hit = next(
        ((i, e) for i in a.live() for e in a.edges[i] if a.configs[e.target].state in outside),
        None,
    )
    if hit is not None:
        cex = _counterexample(a, [*a.path_to(hit[0]), hit])
        where = spec.state_names[a.configs[hit[1].target].state]
        return Result(IN_RANGE, "builtin", "fails", f"an update leaves a variable's range at "
                      f"tick {len(cex.steps) - 1} (to {where})", cex)
    return Result(IN_RANGE, "builtin", "holds")


def _output_ranges(a: Abstraction) -> Result:
    spec = a.sup.spec
    bounds = [
        (k, name, o.domain)
        for k, (name, o) in enumerate(spec.outputs.items())
        if isinstance(o.domain, RealDomain)
    ]
    seen: set[tuple[Any, ...]] = set()  # edges share few distinct outputs
    for i in a.live():
        for outputs, m in a.distinct_outputs(i):
            if outputs in seen:
                continue
            seen.add(outputs)
            broken = _out_of_range(outputs, bounds)
            if broken is not None:
                name, v, d = broken
                cex = _counterexample(a, [*a.path_to(i), (i, a.edges[i][m])])
                return Result(
                    "output_ranges",
                    "builtin",
                    "fails",
                    f"output {name} = {v!r} is outside [{d.min}, {d.max}]",
                    cex,
                )
    return Result("output_ranges", "builtin", "holds")


def _out_of_range(
    outputs: tuple[Any, ...], bounds: list[tuple[int, str, RealDomain]]
) -> tuple[str, float, RealDomain] | None:
    for k, name, d in bounds:
        v = outputs[k]
        if isinstance(v, float) and not d.min <= v <= d.max:
            return name, v, d
    return None


def _holds_on_every_prefix(a: Abstraction, p: Property, ev: Evaluator) -> bool:
    """For ``G p`` with ``p`` over atoms and past operators: no reachable tick falsifies it.

    False when some tick does, or when the formula is not of that form.
    """
    f = p.formula
    if p.kind != "ltl" or not (isinstance(f, Unary) and f.op == "G" and future_free(f.arg)):
        return False
    body = f.arg
    past = PastMonitor([body])
    occurrences = [x for x in atoms(body) if x.expr is not None]
    position = {id(x): k for k, x in enumerate(occurrences)}
    columns = [ev.values(x.expr) for x in occurrences if x.expr is not None]
    # The body's value and the next memory depend on the edge only through its atoms' values:
    # computed once per (values, memory), not once per edge.
    known: dict[tuple[tuple[bool, ...], Any], tuple[bool, Any]] = {}

    def verdict(vals: tuple[bool, ...], memory: Any) -> tuple[bool, Any]:
        def look(atom: Atom) -> bool:
            k = position.get(id(atom))
            return atom.text == "true" if k is None else vals[k]

        ok = past.value(body, look, memory)
        return ok, (past.update(look, memory) if past.stored else memory)

    # Per configuration, its edges' distinct (atom values, target): the rest repeat them.
    distinct: dict[int, list[tuple[tuple[bool, ...], int]]] = {}
    start = (0, past.initial())
    seen = {start}
    stack = [start]
    while stack:
        i, memory = stack.pop()
        pairs = distinct.get(i)
        if pairs is None:
            targets = [e.target for e in a.edges[i]]
            rows = [col[i] for col in columns]
            vectors = zip(*rows, strict=True) if rows else (() for _ in targets)
            pairs = distinct[i] = list(dict.fromkeys(zip(vectors, targets, strict=True)))
        for vals, target in pairs:
            got = known.get((vals, memory))
            if got is None:
                got = known[(vals, memory)] = verdict(vals, memory)
            if not got[0]:
                return False
            nxt = (target, got[1])
            if nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return True


def _temporal(
    a: Abstraction, p: Property, ev: Evaluator, assumptions: tuple[Assumption, ...]
) -> Result:
    """leads_to and ltl: no run satisfies the assumptions and violates the formula."""
    names = tuple(x.name for x in assumptions)
    if p.kind == "leads_to" and not _triggered(ev.values(p.parts["if"])):
        return Result(p.name, p.kind, "vacuous", "its 'if' can never hold", None, names, p.line)
    if _holds_on_every_prefix(a, p, ev):
        # A safety formula that no finite run violates holds on every run, whatever the
        # assumptions (they only remove runs); only a violation needs the fair-lasso search.
        return Result(p.name, p.kind, "holds", "", None, names, p.line)
    found = fair_lasso(a, Unary("not", p.formula), ev.atom_values, assumptions)
    if found is None:
        return Result(p.name, p.kind, "holds", "", None, names, p.line)
    path, loop_start = found
    cex = _counterexample(a, path, loop_start)
    return Result(
        p.name,
        p.kind,
        "fails",
        f"a run that loops from tick {cex.loop_start} violates it",
        cex,
        names,
        p.line,
    )


class _FairRuns:
    """Properties under the assumptions they name: judged on the runs that satisfy them."""

    def __init__(self, a: Abstraction, ev: Evaluator) -> None:
        self.a, self.ev = a, ev
        self.satisfiable: dict[tuple[str, ...], bool] = {}

    def judge(self, p: Property, given: tuple[Assumption, ...], plain: Result) -> Result:
        """``p``'s result under ``given``, from ``plain``: its result on every run (for
        ``leads_to`` and ``ltl``: already under ``given``)."""
        names = tuple(x.name for x in given)
        if names not in self.satisfiable:
            self.satisfiable[names] = satisfiable(self.a, self.ev.atom_values, given) is not None
        if not self.satisfiable[names]:
            message = f"no run satisfies its assumptions ({', '.join(names)})"
            return Result(p.name, p.kind, "vacuous", message, None, names, p.line)
        if p.kind == "reachable":
            return self.reachable(p, given, plain)
        if p.kind in TEMPORAL_KINDS or plain.status != "fails":
            # Whatever holds on every run holds on those that satisfy the assumptions.
            status, message, cex = plain.status, plain.message, plain.counterexample
        else:
            status, message, cex = self.violation(p, given)
        trigger = {"response": "if", "leads_to": "if", "precedence": "then"}.get(p.kind)
        if status == "holds" and trigger is not None and not self.happens(p, trigger, given):
            status, message = "vacuous", (
                f"its '{trigger}' never holds on a run that satisfies its assumptions"
            )
        return Result(p.name, p.kind, status, message, cex, names, p.line)

    def violation(
        self, p: Property, given: tuple[Assumption, ...]
    ) -> tuple[Status, str, Counterexample | None]:
        """A safety property that some run violates: a violating run that satisfies the
        assumptions, as a lasso, or holds."""
        if p.kind == "invariant":
            start, step = None, _invariant_step(self.a, p, self.ev)
        elif p.kind == "response":
            start, step = None, _response_step(p, self.ev)
        else:
            start, step = False, _precedence_step(p, self.ev)
        found = fair_event(self.a, start, step, self.ev.atom_values, given)
        if found is None:
            return "holds", "", None
        (path, loop_start), tick = found
        cex = _counterexample(self.a, path, loop_start)
        return "fails", (
            f"violated {_at(tick - self.a.start)}, on a run that satisfies its assumptions (it "
            f"loops from tick {cex.loop_start})"
        ), cex

    def reachable(self, p: Property, given: tuple[Assumption, ...], plain: Result) -> Result:
        """A witness that satisfies the assumptions: a lasso through the target."""
        names = tuple(x.name for x in given)
        found = None
        if plain.status == "holds":
            found = fair_event(self.a, False, _reach_step(p, self.ev), self.ev.atom_values, given)
        if found is None:
            avoiding = " without passing through 'avoiding'" if "avoiding" in p.parts else ""
            message = f"no run that satisfies its assumptions reaches it{avoiding}"
            return Result(p.name, p.kind, "fails", message, None, names, p.line)
        (path, loop_start), tick = found
        cex = _counterexample(self.a, path, loop_start)
        message = (
            f"{_witness(tick + 1 - self.a.start)}, on a run that satisfies its assumptions (it "
            f"loops from tick {cex.loop_start})"
        )
        return Result(p.name, p.kind, "holds", message, cex, names, p.line)

    def happens(self, p: Property, part: str, given: tuple[Assumption, ...]) -> bool:
        """Whether ``part`` of ``p`` holds on some tick of a run that satisfies ``given``."""
        values = self.ev.values(p.parts[part])

        def step(m: None, i: int, k: int) -> tuple[None, bool]:
            return None, values[i][k]

        return fair_event(self.a, None, step, self.ev.atom_values, given) is not None


def _parameter_constraints(spec: Spec) -> Result:
    """The spec's ``constraints`` on its parameters (after ``--set``) hold."""

    gen = Codegen(spec)
    broken = []
    for expr, text in spec.constraints:
        frag = gen.expr(expr)
        if not (frag.is_const and frag.const):
            values = ", ".join(
                f"{n} = {float(p.value)}" for n, p in spec.parameters.items() if n in ex.names(expr)
            )
            broken.append(f"{text} ({values})")
    if broken:
        return Result("parameter_constraints", "builtin", "fails", "violated: " + "; ".join(broken))
    return Result("parameter_constraints", "builtin", "holds")


_CHECKERS = {
    "invariant": _invariant,
    "reachable": _reachable,
    "response": _response,
    "precedence": _precedence,
}


def abstraction_of(
    spec: Spec,
    sup: Supervisor | None = None,
    *,
    like: Abstraction | None = None,
    widen: Widening | None = None,
    patch: bool = False,
) -> Abstraction:
    """The abstraction ``check`` uses: guards, outputs, properties and assumptions (``like``
    and ``widen``: see :func:`~verify.check.abstraction.build`; ``patch``: laid over
    ``like``, see :func:`~verify.check.abstraction.patched`: the verdicts of the graph
    built from scratch, their messages and counterexamples possibly others)."""
    properties = [*parse_properties(spec), *parse_assumptions(spec)]
    if patch and like is not None and widen is None:
        return patched(sup or compile(spec), properties, like)
    return build(sup or compile(spec), properties, like=like, widen=widen)


def property_result(spec: Spec, a: Abstraction, p: Property, ev: Evaluator) -> Result:
    """The result of one of ``spec``'s properties on ``a`` (as :func:`results` gives it)."""
    if p.include_initial and not a.start:
        a = from_start(a if a.patch is None else abstraction_of(spec, a.sup))
        ev = Evaluator(a)
    if p.kind in ("ltl", "leads_to"):
        return _temporal(a, p, ev, parse_assumptions(spec))
    return _CHECKERS[p.kind](a, p, ev)


def results(spec: Spec, a: Abstraction, *, like: Evaluator | None = None) -> Iterator[Result]:
    """Every result on ``a`` (see :func:`abstraction_of`), lazily, cheapest first: built-ins,
    then safety properties, then temporal ones. ``like`` is the evaluator of the abstraction
    ``a`` was built like, whose values ``a``'s copied configurations share."""
    properties = parse_properties(spec)
    assumptions = parse_assumptions(spec)
    ev = Evaluator(a, like=like)
    yield _parameter_constraints(spec)
    yield _unreachable_states(a)
    yield _dead_transitions(a)
    yield _traps(a)
    yield _output_ranges(a)
    if IN_RANGE in spec.outputs:
        yield _variables_in_range(a)
    # Properties under named assumptions search fair lassos: they come last, with the
    # temporal ones.
    later = [p for p in properties if p.kind in TEMPORAL_KINDS or p.assumptions]
    views = _Views(a, ev)
    for p in properties:
        if p not in later:
            a_p, ev_p, _ = views.of(p)
            yield _CHECKERS[p.kind](a_p, p, ev_p)
    for p in later:
        a_p, ev_p, runs = views.of(p)
        given = assumptions_of(p, assumptions)
        if p.kind in TEMPORAL_KINDS:
            plain = _temporal(a_p, p, ev_p, given)
        else:
            plain = _CHECKERS[p.kind](a_p, p, ev_p)
        yield runs.judge(p, given, plain) if p.assumptions else plain


class _Views:
    """The abstraction a property is judged on, with its evaluator and fair runs: ``a`` from
    its first sample, or (``include_initial``) from the start, made once when first needed."""

    def __init__(self, a: Abstraction, ev: Evaluator) -> None:
        self.plain = (a, ev, _FairRuns(a, ev))
        self.started: tuple[Abstraction, Evaluator, _FairRuns] | None = None

    def of(self, p: Property) -> tuple[Abstraction, Evaluator, _FairRuns]:
        if not p.include_initial:
            return self.plain
        if self.started is None:
            a = self.plain[0]
            if a.patch is not None:  # laid over another graph: its own, whole, first
                a = abstraction_of(a.sup.spec, a.sup)
            a = from_start(a)
            ev = Evaluator(a)
            self.started = (a, ev, _FairRuns(a, ev))
        return self.started


def check(spec: Spec, sup: Supervisor | None = None) -> Report:
    """Run every built-in check and every property of ``spec``; results in spec order."""
    t0 = time.perf_counter()
    a = abstraction_of(spec, sup)
    order = {p.name: k for k, p in enumerate(parse_properties(spec))}
    collected = list(results(spec, a))
    builtins = [r for r in collected if r.kind == "builtin"]
    props = sorted((r for r in collected if r.kind != "builtin"), key=lambda r: order[r.name])
    return Report(
        spec, tuple(builtins + props), len(a.configs), a.n_edges, time.perf_counter() - t0
    )
