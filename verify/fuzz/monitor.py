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

import functools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, NamedTuple

from automaton import Spec, Supervisor, Tick, compile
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
        return self.robust_function(node)(*args)

    def robust_function(self, node: ex.Expr) -> Callable[..., float]:
        """:meth:`robustness` of ``node`` as a function of the tick's arguments."""
        fn = self._robust.get(id(node))
        if fn is None:
            body: list[str] = []
            result = self._emit_robustness(node, body)
            fn = self._robust[id(node)] = self.gen.statements_function(body, result)
            self._keep.append(node)
        return fn

    def _emit_robustness(self, node: ex.Expr, body: list[str]) -> str:
        """Statements computing the robustness of ``node`` appended to ``body``; the local
        that holds it. One generated function for a whole expression (no call per part),
        doing the same operations in the same order as a walk over it, so the same floats:
        a comparison measured by distance is ``abs(left - right)``, signed by its truth, and
        infinite on an invalid tick when it reads an input (no inputs there)."""
        match node:
            case ex.Not(operand=a):
                value = f"-{self._emit_robustness(a, body)}"
            case ex.BoolOp(op=op, operands=ops):
                parts = ", ".join([self._emit_robustness(o, body) for o in ops])
                value = f"{'min' if op == 'and' else 'max'}([{parts}])"
            case ex.Implies(left=a, right=b):
                left = self._emit_robustness(a, body)
                value = f"max(-{left}, {self._emit_robustness(b, body)})"
            case ex.Compare() if self._compare_plan(node)[0] == "distance":
                return self._emit_distance(node, body, reads_inputs=self._compare_plan(node)[2])
            case ex.Compare() if self._compare_plan(node)[0] == "pairs":
                pairs = self._compare_plan(node)[1]
                parts = ", ".join([self._emit_robustness(p, body) for p in pairs])
                value = f"min([{parts}])"
            case _:
                value = f"_INF if bool({self.gen.expr(node).code}) else -_INF"
        out = f"_r{len(body)}"  # the body's length: a name no other part has
        body.append(f"{out} = {value}")
        return out

    def _float_code(self, operand: ex.Expr) -> str:
        """Code for an operand's value as a float; a constant's converted here, once (a
        parameter is a Fraction: its float is the same value every tick)."""
        frag = self.gen.operand(operand)
        if frag.is_const and math.isfinite(value := float(frag.const)):
            return repr(value)
        return self.gen.as_float(frag).code

    def _emit_distance(self, node: ex.Compare, body: list[str], reads_inputs: bool) -> str:
        k = len(body)
        left, right = (self._float_code(o) for o in node.operands)
        body.append(f"_h{k} = bool({self.gen.expr(node).code})")
        distance = [
            f"_d{k} = abs({left} - {right})",
            f"_r{k} = _d{k} if _h{k} else -_d{k}",
        ]
        if reads_inputs:
            body.append("if _inv:")
            body.append(f"    _r{k} = _INF if _h{k} else -_INF")
            body.append("else:")
            body.extend(f"    {line}" for line in distance)
        else:
            body.extend(distance)
        return f"_r{k}"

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

    def lowest_margin(self, sup: Supervisor, samples: Iterable[Any]) -> float:
        """The smallest :attr:`margin` over a fresh run of ``sup`` (the supervisor of this
        monitor's spec) on ``samples``: the run's robustness (``inf`` for no samples).
        Only the margin is followed (:meth:`reset` the monitor before stepping it again)."""
        self.reset()
        arguments, margin = self._ctx.arguments, self._margin
        step_args = None if self._memoryless else self._step_args
        state = sup.initial()
        prev = self._prev
        lowest = _INF
        for sample in samples:
            state, tick = sup.step(state, sample)
            args = arguments(tick, sample, prev)
            if step_args is not None:
                step_args(args)
            prev = (args[1], args[2], args[3])
            lowest = min(lowest, margin(args))
        return lowest

    _memoryless = False  # whether margin needs no step first (then lowest_margin skips it)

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

    _memoryless = True  # its margin reads only the tick's arguments

    def _margin(self, args: tuple[Any, ...]) -> float:
        if args[-1] and self._skip_invalid:
            return _INF
        return self._robustness(*args)

    @functools.cached_property
    def _robustness(self) -> Callable[..., float]:
        # looked up once, not per tick (a run asks the margin on every tick)
        return self._ctx.robust_function(self._expr)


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
    """``G p`` with ``p`` over atoms and past operators: p on every tick.

    The formula is compiled once into closures (its verdict and memory update, from a truth
    function for the tables or from a tick's arguments for :meth:`step`, and its
    robustness): a tick then costs no walk over the formula's tree."""

    def __init__(self, prop: Property, ctx: _Context) -> None:
        assert isinstance(prop.formula, Unary)
        self._body: Formula = prop.formula.arg
        past = self._past = PastMonitor([self._body])
        self._value_by_truth = past.compiled(self._body, _atom_by_truth)
        self._update_by_truth = past.compiled_update(_atom_by_truth)
        by_args = _atoms_by_arguments(ctx)
        self._value_by_args = past.compiled(self._body, by_args)
        self._update_by_args = past.compiled_update(by_args)
        self._rob = self._robustness_function(self._body, ctx, by_args)
        super().__init__(prop, ctx)

    def initial(self) -> MonitorState:
        return self._past.initial()

    def advance(self, memory: MonitorState, truth: Truth, invalid: bool) -> tuple[Any, bool]:
        return self._update_by_truth(truth, memory), self._value_by_truth(truth, memory)

    def _advance_on(self, args: tuple[Any, ...]) -> tuple[Any, bool]:
        memory = self._memory
        return self._update_by_args(args, memory), self._value_by_args(args, memory)

    def reads(self) -> tuple[ex.Expr, ...]:
        unique = {id(e): e for e in expressions(self._body)}
        return tuple(unique.values())

    def _margin(self, args: tuple[Any, ...]) -> float:
        return self._rob(args, self._before)

    def _robustness_function(
        self,
        f: Formula,
        ctx: _Context,
        by_args: Callable[[Atom], Callable[[tuple[Any, ...]], bool]],
    ) -> Callable[[tuple[Any, ...], MonitorState], float]:
        """Robustness of ``f`` on a tick, from its arguments and the memory before it (the
        same operations in the same order as a walk over ``f``, so the same floats)."""
        match f:
            case Atom(expr=None, text=text):
                constant = _INF if text == "true" else -_INF
                return lambda args, before: constant
            case Atom(expr=node):
                assert node is not None
                return lambda args, before: ctx.robustness(node, args)
            case Unary(op="not", arg=a):
                fa = self._robustness_function(a, ctx, by_args)
                return lambda args, before: -fa(args, before)
            case Binary(op="and", left=a, right=b):
                fa, fb = (self._robustness_function(x, ctx, by_args) for x in (a, b))
                return lambda args, before: min(fa(args, before), fb(args, before))
            case Binary(op="or", left=a, right=b):
                fa, fb = (self._robustness_function(x, ctx, by_args) for x in (a, b))
                return lambda args, before: _max_swapped(fa(args, before), fb(args, before))
            case Binary(op="->", left=a, right=b):
                fa, fb = (self._robustness_function(x, ctx, by_args) for x in (a, b))
                return lambda args, before: _max_swapped(-fa(args, before), fb(args, before))
        # A past operator: its truth on this tick, from the memory before it.
        holds = self._past.compiled(f, by_args)
        return lambda args, before: _INF if holds(args, before) else -_INF


def _max_swapped(left: float, right: float) -> float:
    # The right operand first, as a walk does: of equal values (0.0 and -0.0) it keeps it.
    return max(right, left)


def _atom_by_truth(atom: Atom) -> Callable[[Truth], bool]:
    """An atom's truth from the truth function the tables give :meth:`Monitor.advance`."""
    if atom.expr is None:
        constant = atom.text == "true"
        return lambda truth: constant
    node = atom.expr
    return lambda truth: truth(node)


def _atoms_by_arguments(ctx: _Context) -> Callable[[Atom], Callable[[tuple[Any, ...]], bool]]:
    """An atom's truth from a tick's arguments (its generated property function)."""

    def leaf(atom: Atom) -> Callable[[tuple[Any, ...]], bool]:
        if atom.expr is None:
            constant = atom.text == "true"
            return lambda args: constant
        fn = ctx.truth(atom.expr)
        return lambda args: fn(*args)

    return leaf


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
