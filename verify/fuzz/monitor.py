"""Runtime monitors: the spec's finite-trace properties, checked tick by tick as it runs.

Every property with a meaning on a finite trace becomes a :class:`Monitor` — invariants,
bounded responses, precedences, and LTL formulas ``G p`` where ``p`` uses past operators only
(``Y O H S``). ``reachable`` and ``leads_to`` (and LTL with future operators) have no verdict on
a finite prefix and get none. A monitor keeps O(1) memory and does O(1) work a tick: the
previous tick's values, the oldest pending obligation of a response, whether a precedence's
``before`` has held, and the past operators' one-tick memory.

    >>> from automaton import load, compile
    >>> spec = load("specs/pick_and_place.yaml")
    >>> sup = compile(spec)
    >>> m = next(m for m in monitors(spec) if m.name == "low_confidence_stops")
    >>> state = sup.initial()
    >>> sample = {"t": 0.1, "action": "A01", "alpha": 0.05}
    >>> state, tick = sup.step(state, sample)
    >>> m.step(tick, sample), m.margin
    (True, inf)

The verdicts are those of ``taskvet check`` on the same run (the same generated code evaluates
the same expressions): an invariant that reads an input is not required on a tick whose sample
was invalid; elsewhere, on an invalid tick, every comparison that reads an input is false.
:attr:`Monitor.margin` is the robustness of the latest tick, in the units of the real values
involved: how far an input, timer or output was from the value that would flip the verdict
(positive: satisfied, negative: violated, infinite where no real value matters). Only
comparisons that read a real input or a timer are measured; the others count as infinitely
satisfied or violated.
:func:`monitor_trace` runs every monitor over a trace; ``taskvet monitor SPEC TRACE`` does it
from the command line.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, NamedTuple

from automaton import Spec, Tick, compile
from automaton import expr as ex
from automaton.model import RealDomain, Value
from verify.logic.ltl import Atom, Binary, Formula, Unary, expressions, future_free
from verify.logic.past import PastMonitor
from verify.logic.propcode import PropertyCodegen, required_on_invalid_ticks
from verify.logic.properties import Property, parse_properties

__all__ = [
    "Monitor",
    "MonitorRun",
    "Violation",
    "first_violation",
    "monitor_trace",
    "monitorable",
    "monitors",
    "step_all",
]

_INF = math.inf


class Violation(NamedTuple):
    """A property violated on a tick (0-based index into the trace) of the trace's line."""

    property: str
    tick: int
    line: int
    t: float | None
    margin: float


class MonitorRun(NamedTuple):
    """What :func:`monitor_trace` saw: every tick, and each property's first violation."""

    ticks: tuple[Tick, ...]
    violations: tuple[Violation, ...]
    monitored: tuple[str, ...]


def monitorable(p: Property) -> bool:
    """Whether ``p`` has a verdict on every finite prefix of a run (not under assumptions it
    names: a violating prefix counts only if it extends to a run that satisfies them), and
    judged from the first sample (the initial configuration, the same for every run, is
    judged by ``check`` alone)."""
    if p.assumptions or p.include_initial:
        return False
    if p.kind in ("invariant", "response", "precedence"):
        return True
    if p.kind == "ltl":
        f = p.formula
        return isinstance(f, Unary) and f.op == "G" and future_free(f.arg)
    return False


class _Context:
    """Compiled property parts of one spec, shared by its monitors."""

    def __init__(self, spec: Spec) -> None:
        self.spec = spec
        self.gen = PropertyCodegen(spec)
        self.state_index = {name: k for k, name in enumerate(spec.state_names)}
        self.inputs = frozenset(spec.inputs)
        self.defaults = {n: i.default for n, i in spec.inputs.items() if i.default is not None}
        # Comparisons measured by distance: those that read a real input or a timer (what a
        # trace controls); the others count as satisfied or violated by any amount.
        self.measured = {n for n, i in spec.inputs.items() if isinstance(i.domain, RealDomain)}
        self.measured |= set(spec.timers)
        sup = compile(spec)
        init = sup.initial()
        self.initial = (init.state, init.outputs, init.counts)
        self._bool: dict[int, Callable[..., bool]] = {}
        self._num: dict[int, Callable[..., float]] = {}
        self._plans: dict[int, tuple[Any, ...]] = {}
        self._robust: dict[int, Callable[[tuple[Any, ...]], float]] = {}
        self._keep: list[ex.Expr] = []  # keeps the nodes alive, so ids stay unique

    def arguments(
        self, tick: Tick, sample: Mapping[str, Any] | Any, prev: tuple[Any, ...]
    ) -> tuple[Any, ...]:
        """What the generated property functions take, for this tick."""
        invalid = tick.invalid is not None
        inputs: Mapping[str, Any]
        if invalid or not (type(sample) is dict or isinstance(sample, Mapping)):
            inputs = {}
        elif self.defaults and not self.defaults.keys() <= sample.keys():
            inputs = {**self.defaults, **sample}
        else:
            inputs = sample
        s = self.state_index[tick.state]
        o: tuple[Value, ...] = tick.output_values
        return (inputs, s, o, tick.timer_counts, *prev, invalid)

    def truth(self, node: ex.Expr) -> Callable[..., bool]:
        fn = self._bool.get(id(node))
        if fn is None:
            fn = self._bool[id(node)] = self.gen.property_function(node)
            self._keep.append(node)
        return fn

    def number(self, node: ex.Expr) -> Callable[..., float]:
        fn = self._num.get(id(node))
        if fn is None:
            fn = self._num[id(node)] = self.gen.numeric_function(node)
            self._keep.append(node)
        return fn

    def numeric(self, node: ex.Expr) -> bool:
        kind = self.gen.operand(node).kind
        return kind in ("exact", "float")

    def _compare_plan(self, node: ex.Compare) -> tuple[Any, ...]:
        """How :meth:`robustness` measures a comparison, worked out once per node: by
        distance (its truth, whether it reads an input, both operands' functions), split
        into pairs (a chain), or by truth only."""
        plan = self._plans.get(id(node))
        if plan is not None:
            return plan
        names = ex.names(node)
        if (
            len(node.ops) == 1
            and names & self.measured
            and all(self.numeric(o) for o in node.operands)
        ):
            left, right = (self.number(o) for o in node.operands)
            plan = ("distance", self.truth(node), bool(names & self.inputs), left, right)
        elif len(node.ops) > 1:
            pairs = tuple(
                ex.Compare((node.operands[k], node.operands[k + 1]), (op,), node.offset)
                for k, op in enumerate(node.ops)
            )
            self._keep.extend(pairs)
            plan = ("pairs", pairs)
        else:
            plan = ("truth", self.truth(node))
        self._plans[id(node)] = plan
        self._keep.append(node)
        return plan

    def robustness(self, node: ex.Expr, args: tuple[Any, ...]) -> float:
        """Quantitative value of ``node``: its sign is its truth (where not 0)."""
        fn = self._robust.get(id(node))
        if fn is None:
            fn = self._robust[id(node)] = self._robustness_function(node)
            self._keep.append(node)
        return fn(args)

    def _robustness_function(self, node: ex.Expr) -> Callable[[tuple[Any, ...]], float]:
        """:meth:`robustness` of ``node`` as a closure over its parts' functions, worked out
        once per node (the same operations in the same order, so the same floats)."""
        match node:
            case ex.Not(operand=a):
                fa = self._robustness_function(a)
                return lambda args: -fa(args)
            case ex.BoolOp(op=op, operands=ops):
                fs = [self._robustness_function(o) for o in ops]
                pick = min if op == "and" else max
                return lambda args: pick([f(args) for f in fs])
            case ex.Implies(left=a, right=b):
                fa, fb = self._robustness_function(a), self._robustness_function(b)
                return lambda args: max(-fa(args), fb(args))
            case ex.Compare():
                plan = self._compare_plan(node)
                if plan[0] == "distance":
                    _, truth, reads_inputs, left, right = plan

                    def distance(args: tuple[Any, ...]) -> float:
                        holds = truth(*args)
                        if args[-1] and reads_inputs:
                            return _INF if holds else -_INF  # no inputs on an invalid tick
                        d: float = abs(left(*args) - right(*args))
                        return d if holds else -d

                    return distance
                if plan[0] == "pairs":
                    fs = [self._robustness_function(p) for p in plan[1]]
                    return lambda args: min(f(args) for f in fs)
        truth_of = self.truth(node)
        return lambda args: _INF if truth_of(*args) else -_INF


Truth = Callable[[ex.Expr], bool]  # an expression's value on the tick being judged
MonitorState = Any  # what a monitor remembers between ticks: hashable, small


class Monitor:
    """One property, checked online. Build them with :func:`monitors`.

    Call :meth:`step` with each tick the supervisor returned and the sample it was given, in
    order; it returns False on the tick where the property is violated. :meth:`reset` starts
    a new run. The verdict logic is one pure function, :meth:`advance`, which the fuzzer's
    tables also evaluate on the abstraction's edges, so both judge alike.
    """

    name: str
    kind: str
    line: int

    def __init__(self, prop: Property, ctx: _Context) -> None:
        self.name = prop.name
        self.kind = prop.kind
        self.line = prop.line
        self.property = prop
        self._ctx = ctx
        self._args: tuple[Any, ...] = ()
        self._due = False
        self.violated_at: int | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the run: the next :meth:`step` is its first tick."""
        self._prev = self._ctx.initial
        self._args = ()
        self._memory = self.initial()
        self._before = self._memory
        self.violated_at = None
        self._count = 0

    def initial(self) -> MonitorState:
        """What the monitor remembers before the first tick."""
        return None

    def advance(self, memory: MonitorState, truth: Truth, invalid: bool) -> tuple[Any, bool]:
        """One tick: the new memory, and whether the property held on it."""
        raise NotImplementedError

    def reads(self) -> tuple[ex.Expr, ...]:
        """Every expression :meth:`advance` may ask ``truth`` for (the same objects): its
        step is a function of its memory, their values and whether the tick was invalid."""
        raise NotImplementedError

    def step(self, tick: Tick, sample: Mapping[str, Any] | Any) -> bool:
        """Advance one tick; False when the property is violated on this tick."""
        return self._step_args(self._ctx.arguments(tick, sample, self._prev))

    def _step_args(self, args: tuple[Any, ...]) -> bool:
        self._args = args
        self._prev = (args[1], args[2], args[3])
        self._before = self._memory
        self._memory, ok = self._advance_on(args)
        if not ok and self.violated_at is None:
            self.violated_at = self._count
        self._due = not ok
        self._count += 1
        return ok

    def _advance_on(self, args: tuple[Any, ...]) -> tuple[Any, bool]:
        truth = self._ctx.truth
        return self.advance(self._memory, lambda node: truth(node)(*args), args[-1])

    @property
    def measured(self) -> bool:
        """Whether the property compares a real input or a timer: only then can
        :attr:`margin` be finite (elsewhere it is only ``+inf`` or ``-inf``)."""
        parts = list(self.property.parts.values())
        if self.property.formula is not None:
            parts += expressions(self.property.formula)
        return any(ex.names(p) & self._ctx.measured for p in parts)

    @property
    def margin(self) -> float:
        """Robustness of the latest tick (``inf`` before the first)."""
        return self._margin(self._args) if self._args else _INF

    def _margin(self, args: tuple[Any, ...]) -> float:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"<Monitor {self.kind} {self.name}>"


class _Invariant(Monitor):
    def __init__(self, prop: Property, ctx: _Context) -> None:
        self._expr = prop.parts[""]
        self._skip_invalid = not required_on_invalid_ticks(self._expr, ctx.spec)
        self._fn = ctx.truth(self._expr)
        super().__init__(prop, ctx)

    def advance(self, memory: MonitorState, truth: Truth, invalid: bool) -> tuple[Any, bool]:
        return None, (invalid and self._skip_invalid) or truth(self._expr)

    def reads(self) -> tuple[ex.Expr, ...]:
        return (self._expr,)

    def _advance_on(self, args: tuple[Any, ...]) -> tuple[Any, bool]:
        # The same as advance, without the indirection (invariants are most monitors).
        return None, (args[-1] and self._skip_invalid) or self._fn(*args)

    def _margin(self, args: tuple[Any, ...]) -> float:
        if args[-1] and self._skip_invalid:
            return _INF
        return self._ctx.robustness(self._expr, args)


class _Response(Monitor):
    """``if`` -> ``then`` within N ticks. The triggers of the last N ticks not yet answered
    are the bits of one integer (a ``then`` answers them all): O(1) for a fixed N."""

    def __init__(self, prop: Property, ctx: _Context) -> None:
        self._if, self._then = prop.parts["if"], prop.parts["then"]
        self._within = prop.within or 0
        self._due_bit = 1 << self._within
        super().__init__(prop, ctx)

    def initial(self) -> MonitorState:
        return 0  # bit k: a trigger k ticks ago, unanswered since

    def advance(self, memory: MonitorState, truth: Truth, invalid: bool) -> tuple[Any, bool]:
        if truth(self._then):
            return 0, True
        pending = (memory << 1) | truth(self._if)
        if pending & self._due_bit:
            return pending ^ self._due_bit, False  # reported once; the others stay pending
        return pending, True

    def reads(self) -> tuple[ex.Expr, ...]:
        return (self._then, self._if)

    def _margin(self, args: tuple[Any, ...]) -> float:
        rob_then = self._ctx.robustness(self._then, args)
        if self._due:
            return rob_then
        if self._within == 0:
            return max(-self._ctx.robustness(self._if, args), rob_then)
        return _INF


class _Precedence(Monitor):
    def __init__(self, prop: Property, ctx: _Context) -> None:
        self._b, self._t = prop.parts["before"], prop.parts["then"]
        super().__init__(prop, ctx)

    def initial(self) -> MonitorState:
        return False  # whether 'before' has held on an earlier tick

    def advance(self, memory: MonitorState, truth: Truth, invalid: bool) -> tuple[Any, bool]:
        ok = memory or not truth(self._t)
        return memory or truth(self._b), ok

    def reads(self) -> tuple[ex.Expr, ...]:
        return (self._t, self._b)

    def _margin(self, args: tuple[Any, ...]) -> float:
        return _INF if self._before else -self._ctx.robustness(self._t, args)


class _PastLTL(Monitor):
    """``G p`` with ``p`` over atoms and past operators: p on every tick."""

    def __init__(self, prop: Property, ctx: _Context) -> None:
        assert isinstance(prop.formula, Unary)
        self._body: Formula = prop.formula.arg
        self._past = PastMonitor([self._body])
        super().__init__(prop, ctx)

    def initial(self) -> MonitorState:
        return self._past.initial()

    def advance(self, memory: MonitorState, truth: Truth, invalid: bool) -> tuple[Any, bool]:
        def look(atom: Atom) -> bool:
            return atom.text == "true" if atom.expr is None else truth(atom.expr)

        ok = self._past.value(self._body, look, memory)
        return self._past.update(look, memory), ok

    def reads(self) -> tuple[ex.Expr, ...]:
        unique = {id(e): e for e in expressions(self._body)}
        return tuple(unique.values())

    def _margin(self, args: tuple[Any, ...]) -> float:
        return self._rob(self._body, args)

    def _rob(self, f: Formula, args: tuple[Any, ...]) -> float:
        ctx = self._ctx
        if isinstance(f, Atom):
            if f.expr is None:
                return _INF if f.text == "true" else -_INF
            return ctx.robustness(f.expr, args)
        if isinstance(f, Unary) and f.op == "not":
            return -self._rob(f.arg, args)
        if isinstance(f, Binary) and f.op in ("and", "or", "->"):
            left, right = self._rob(f.left, args), self._rob(f.right, args)
            if f.op == "and":
                return min(left, right)
            return max(right, left if f.op == "or" else -left)

        def look(atom: Atom) -> bool:
            return atom.text == "true" if atom.expr is None else ctx.truth(atom.expr)(*args)

        # A past operator: its truth on this tick, from the memory before it.
        return _INF if self._past.value(f, look, self._before) else -_INF


_KINDS: dict[str, type[Monitor]] = {
    "invariant": _Invariant,
    "response": _Response,
    "precedence": _Precedence,
    "ltl": _PastLTL,
}


def monitors(spec: Spec, names: Iterable[str] | None = None) -> tuple[Monitor, ...]:
    """A fresh monitor for each monitorable property of ``spec`` (or of those ``names``)."""
    ctx = _Context(spec)
    wanted = None if names is None else set(names)
    return tuple(
        _KINDS[p.kind](p, ctx)
        for p in parse_properties(spec)
        if monitorable(p) and (wanted is None or p.name in wanted)
    )


def first_violation(spec: Spec, name: str) -> Callable[[Sequence[Any]], int | None]:
    """A function giving the first tick of a trace where property ``name`` is violated (None
    when it holds throughout); the supervisor and the monitor are compiled once."""
    sup = compile(spec)
    (m,) = monitors(spec, [name])

    def first(samples: Sequence[Any]) -> int | None:
        m.reset()
        state = sup.initial()
        for k, sample in enumerate(samples):
            state, tick = sup.step(state, sample)
            if not m.step(tick, sample):
                return k
        return None

    return first


def step_all(ms: Sequence[Monitor], tick: Tick, sample: Mapping[str, Any] | Any) -> int:
    """Step monitors of one spec that have seen the same ticks; bit j set when ``ms[j]``
    is violated on this tick. Cheaper than stepping each."""
    if not ms:
        return 0
    args = ms[0]._ctx.arguments(tick, sample, ms[0]._prev)
    bits = 0
    for j, m in enumerate(ms):
        if not m._step_args(args):
            bits |= 1 << j
    return bits


def monitor_trace(spec: Spec, samples: Sequence[Any]) -> MonitorRun:
    """Run the supervisor and every monitor over ``samples``; first violation of each."""
    sup = compile(spec)
    ms = monitors(spec)
    state = sup.initial()
    ticks: list[Tick] = []
    found: dict[str, Violation] = {}
    for k, sample in enumerate(samples):
        state, tick = sup.step(state, sample)
        ticks.append(tick)
        bits = step_all(ms, tick, sample)
        for j, m in enumerate(ms):
            if bits >> j & 1 and m.name not in found:
                line = sample.get("_line", k + 1) if isinstance(sample, Mapping) else k + 1
                found[m.name] = Violation(
                    property=m.name, tick=k, line=int(line), t=tick.t, margin=m.margin
                )
    order = {m.name: j for j, m in enumerate(ms)}
    violations = tuple(sorted(found.values(), key=lambda v: (v.tick, order[v.property])))
    return MonitorRun(tuple(ticks), violations, tuple(m.name for m in ms))
