"""The executable supervisor: :func:`compile` turns a :class:`~automaton.model.Spec` into it.

One tick of the supervisor, for one sample:

1. The sample is validated. An invalid one (not an object, a missing field without default, a
   value of the wrong type or out of range, an unknown enum value, ``t`` not increasing) sends
   the supervisor to the ``on_invalid`` state, resets every timer (their condition is unknown
   on that tick) and records the reason. Nothing raises; the next sample is processed as usual.
2. Each timer counts: one more if its ``while`` holds on this sample in the current state,
   else 0.
3. The first transition, in list order, whose ``from`` matches the current state and whose
   ``when`` holds is taken, and the timers it lists in ``reset`` drop to 0. If none holds, the
   state stays.
4. The new state's outputs are computed; ``hold`` keeps the previous value.

    >>> from automaton import load, compile
    >>> sup = compile(load("specs/pick_and_place.yaml"))
    >>> state = sup.initial()
    >>> state, tick = sup.step(state, {"t": 0.1, "action": "A04", "alpha": 0.9})
    >>> tick.state, tick.outputs["goal"], tick.outputs["speed"]
    ('GTR', 'ring', 0.9)
    >>> state, tick = sup.step(state, {"t": 0.2, "action": "A04", "alpha": 1.5})
    >>> tick.state, tick.invalid
    ('ERR', 'alpha: 1.5 is above the maximum 1.0')

``step`` is pure: the :class:`SupervisorState` it takes is never changed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import TYPE_CHECKING, Any

from ._evaluate import Compiled, Fn, Scope, compile_expr
from .model import BoolDomain, EnumDomain, Hold, Input, RealDomain, Spec, Value

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

__all__ = ["BadLine", "Supervisor", "SupervisorState", "Tick", "compile"]


@dataclass(frozen=True, slots=True)
class BadLine:
    """A trace line that is not a JSON object; stepping it gives an invalid tick with ``reason``."""

    reason: str


@dataclass(frozen=True, slots=True)
class SupervisorState:
    """Everything the supervisor remembers between ticks.

    ``state`` indexes :attr:`Supervisor.state_names`; ``counts`` are the timers' tick counts in
    spec order; ``outputs`` the last output values (what ``hold`` keeps); ``last_t`` the time of
    the last sample whose ``t`` was accepted.
    """

    tick: int
    state: int
    counts: tuple[int, ...]
    outputs: tuple[Value, ...]
    last_t: float | None = None


@dataclass(frozen=True, slots=True)
class Tick:
    """What one sample did: the state entered, outputs, timers (seconds) and why it was invalid."""

    tick: int
    t: float | None
    state: str
    outputs: Mapping[str, Value]
    timers: Mapping[str, float]
    invalid: str | None = None
    transition: str | None = None  # the name of the transition taken, None when the state stayed

    def to_json(self) -> dict[str, Any]:
        """The ``taskvet run --json`` record of this tick."""
        return {
            "tick": self.tick,
            "t": self.t,
            "state": self.state,
            "outputs": dict(self.outputs),
            "timers": dict(self.timers),
            "transition": self.transition,
            "invalid": self.invalid,
        }


_MISSING = object()
Validator = Callable[[Any], tuple[Any, str | None]]


def _validator(inp: Input) -> Validator:
    domain = inp.domain
    name = inp.name
    if isinstance(domain, RealDomain):
        lo, hi = domain.min, domain.max

        def real(value: Any) -> tuple[Any, str | None]:
            kind = type(value)
            if kind is not float:
                if kind is int:
                    value = float(value)
                else:
                    return None, f"{name}: expected a number, got {_describe(value)}"
            if not math.isfinite(value):
                return None, f"{name}: {value!r} is not a finite number"
            if value < lo:
                return None, f"{name}: {value!r} is below the minimum {lo!r}"
            if value > hi:
                return None, f"{name}: {value!r} is above the maximum {hi!r}"
            return value, None

        return real
    if isinstance(domain, EnumDomain):
        values = frozenset(domain.values)
        listing = ", ".join(domain.values)

        def enum(value: Any) -> tuple[Any, str | None]:
            if type(value) is str and value in values:
                return value, None
            if isinstance(value, str):
                return None, f"{name}: unknown value {value!r} (expected one of {listing})"
            return None, f"{name}: expected one of {listing}, got {_describe(value)}"

        return enum
    assert isinstance(domain, BoolDomain)

    def boolean(value: Any) -> tuple[Any, str | None]:
        if value is True or value is False:
            return value, None
        return None, f"{name}: expected true or false, got {_describe(value)}"

    return boolean


def _describe(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return "a list"
    return repr(value)


class Supervisor:
    """A compiled spec. Build it with :func:`compile`."""

    def __init__(self, spec: Spec) -> None:
        self.spec = spec
        scope = Scope(spec)
        self.state_names: tuple[str, ...] = spec.state_names
        self.timer_names: tuple[str, ...] = tuple(spec.timers)
        self.output_names: tuple[str, ...] = tuple(spec.outputs)
        self._period: Fraction = spec.period
        self._index = {name: k for k, name in enumerate(self.state_names)}
        self._validators: list[tuple[str, Validator, Any]] = [
            (i.name, _validator(i), _MISSING if i.default is None else i.default)
            for i in spec.inputs.values()
        ]
        self._known_fields = frozenset(spec.inputs) | {"t"}
        self._whiles: list[Fn] = [compile_expr(t.while_, scope).fn for t in spec.timers.values()]
        # Per state: the transitions that may leave it, in list order, as (guard, target, resets).
        by_state: list[list[tuple[Fn, int, tuple[int, ...], str]]] = [[] for _ in self.state_names]
        timer_index = {name: k for k, name in enumerate(self.timer_names)}
        self._guards: list[Compiled] = []
        for tr in spec.transitions:
            guard = compile_expr(tr.when, scope)
            self._guards.append(guard)
            resets = tuple(timer_index[n] for n in tr.reset)
            for src in tr.sources:
                if guard.is_const and not guard.const:
                    continue
                by_state[self._index[src]].append(
                    (guard.fn, self._index[tr.target], resets, tr.name)
                )
        self._leaving = [tuple(lst) for lst in by_state]
        # Per state: how to compute each output (a constant, hold, or a closure).
        self._outputs: list[tuple[tuple[int, Any, Fn | None], ...]] = []
        for st in spec.states.values():
            row: list[tuple[int, Any, Fn | None]] = []
            for name in self.output_names:
                value = st.outputs[name]
                if isinstance(value, Hold):
                    row.append((1, None, None))
                elif isinstance(value, str | float | bool):
                    row.append((0, value, None))
                else:
                    compiled = compile_expr(value, scope)
                    real = isinstance(spec.outputs[name].domain, RealDomain)
                    fn = _as_output(compiled, real)
                    row.append((2, None, fn))
            self._outputs.append(tuple(row))
        self._invalid_state = self._index[spec.on_invalid]
        self._initial_state = self._index[spec.initial_state]
        # The loader guarantees the initial state's outputs are constants.
        self._initial_outputs: tuple[Value, ...] = tuple(
            const for _kind, const, _fn in self._outputs[self._initial_state]
        )
        self._batch: Any = None

    # ------------------------------------------------------------------ scalar

    def initial(self) -> SupervisorState:
        """The state before any tick."""
        return SupervisorState(
            0, self._initial_state, (0,) * len(self.timer_names), self._initial_outputs, None
        )

    def validate(
        self, sample: Any, last_t: float | None = None
    ) -> tuple[dict[str, Any], float | None, str | None]:
        """Check one sample: ``(inputs, t, reason)``; ``reason`` is None for a valid sample."""
        if isinstance(sample, BadLine):
            return {}, None, sample.reason
        if not isinstance(sample, Mapping):
            return {}, None, f"a sample must be a JSON object, got {_describe(sample)}"
        inputs: dict[str, Any] = {}
        reasons: list[str] = []
        t = sample.get("t", _MISSING)
        t_ok: float | None = None
        if t is _MISSING:
            reasons.append("t: missing (every sample needs its time t)")
        elif type(t) not in (int, float):
            reasons.append(f"t: expected a number, got {_describe(t)}")
        elif not math.isfinite(t):
            reasons.append(f"t: {t!r} is not a finite number")
        elif last_t is not None and not t > last_t:
            reasons.append(f"t: {t!r} does not increase (previous sample at t={last_t!r})")
        else:
            t_ok = float(t)
        for name, check, default in self._validators:
            value = sample.get(name, _MISSING)
            if value is _MISSING:
                if default is _MISSING:
                    reasons.append(f"{name}: missing, and the input has no default")
                    continue
                inputs[name] = default
                continue
            converted, reason = check(value)
            if reason is not None:
                reasons.append(reason)
            else:
                inputs[name] = converted
        for key in sample:
            if key not in self._known_fields and not (isinstance(key, str) and key[:1] == "_"):
                reasons.append(
                    f"{key}: unknown field (the inputs are {', '.join(self.spec.inputs)}; "
                    "annotations start with _)"
                )
        return inputs, t_ok, ("; ".join(reasons) if reasons else None)

    def step(self, state: SupervisorState, sample: Any) -> tuple[SupervisorState, Tick]:
        """One tick: the new state and what happened. Never raises for a bad sample."""
        inputs, t, reason = self.validate(sample, state.last_t)
        last_t = state.last_t if t is None else t
        current = state.state
        transition: str | None = None
        if reason is None:
            try:
                prev = state.counts
                held = self._count(current, inputs, prev)
                counts = [prev[k] + 1 if h else 0 for k, h in enumerate(held)]
                target, resets, transition = self._select(current, inputs, counts)
                for k in resets:
                    counts[k] = 0
                outputs = self._compute_outputs(target, inputs, counts, state.outputs)
            except ArithmeticError as exc:  # e.g. a division by an input that was 0
                reason = f"evaluation failed: {exc}"
        if reason is not None:
            target = self._invalid_state
            counts = [0] * len(self._whiles)
            transition = None
            outputs = self._compute_outputs(target, {}, counts, state.outputs)
        new = SupervisorState(state.tick + 1, target, tuple(counts), outputs, last_t)
        period = self._period
        tick = Tick(
            tick=state.tick,
            t=t,
            state=self.state_names[target],
            outputs=dict(zip(self.output_names, outputs, strict=True)),
            timers={n: _seconds(c, period) for n, c in zip(self.timer_names, counts, strict=True)},
            invalid=reason,
            transition=transition,
        )
        return new, tick

    def _compute_outputs(
        self, target: int, inputs: Mapping[str, Any], counts: Sequence[int], last: tuple[Value, ...]
    ) -> tuple[Value, ...]:
        out: list[Value] = []
        for k, (kind, const, fn) in enumerate(self._outputs[target]):
            if kind == 0:
                out.append(const)
            elif kind == 1:
                out.append(last[k])
            else:
                assert fn is not None
                out.append(fn(inputs, counts, target))
        return tuple(out)

    def run(self, samples: Iterable[Any], state: SupervisorState | None = None) -> list[Tick]:
        """Step through ``samples`` from the initial state (or ``state``); one Tick per sample."""
        current = self.initial() if state is None else state
        ticks: list[Tick] = []
        for sample in samples:
            current, tick = self.step(current, sample)
            ticks.append(tick)
        return ticks

    # ------------------------------------------------------------------ batch

    def run_batch(
        self,
        inputs: Mapping[str, npt.ArrayLike],
        valid: npt.ArrayLike | None = None,
    ) -> np.ndarray:
        """Run many traces at once: arrays shaped ``(n_traces, T)`` in, state indices out.

        An enum is given as the index of its value in the spec's ``values`` list, a bool as
        bool, a real as float; ticks are implicit (no ``t``). ``valid`` (bool, same shape)
        marks samples known to be invalid. Out-of-range values, NaN and bad enum indices are
        invalid samples too, exactly as :meth:`step` treats them. The result indexes
        :attr:`state_names` and equals what :meth:`step` gives on every trace.

        Needs numpy; raises :class:`~automaton.errors.UnsupportedSpecError` for specs whose
        guards compare a real input other than monotonically against constants.
        """
        if self._batch is None:
            from ._batch import BatchRunner

            self._batch = BatchRunner(self)
        result: np.ndarray = self._batch.run(inputs, valid)
        return result

    # ------------------------------------------------------------------ internals used by
    # the batch runner and the abstraction, so they share this module's semantics.

    def _select(
        self, state: int, inputs: Mapping[str, Any], counts: list[int]
    ) -> tuple[int, tuple[int, ...], str | None]:
        """The transition rule of step 3: target, timers reset, transition name."""
        for guard, to, resets, name in self._leaving[state]:
            if guard(inputs, counts, state):
                return to, resets, name
        return state, (), None

    def _count(self, state: int, inputs: Mapping[str, Any], prev: Sequence[int]) -> list[bool]:
        """Which timers' ``while`` holds (step 2)."""
        return [bool(w(inputs, prev, state)) for w in self._whiles]


def _seconds(count: int, period: Fraction) -> float:
    return float(count * period)


def _as_output(compiled: Compiled, real: bool) -> Fn:
    fn = compiled.fn
    if compiled.is_const:
        value = float(compiled.const) if real else compiled.const
        return lambda i, c, s: value
    if real and compiled.kind == "exact":
        return lambda i, c, s: float(fn(i, c, s))
    return fn


def compile(spec: Spec) -> Supervisor:
    """Compile a loaded spec into an executable :class:`Supervisor`.

    >>> from automaton import load, compile
    >>> sup = compile(load("specs/pick_and_place.yaml"))
    >>> sup.state_names
    ('I', 'GTR', 'G', 'GTT', 'R', 'End', 'ERR', 'UI')
    """
    return Supervisor(spec)
