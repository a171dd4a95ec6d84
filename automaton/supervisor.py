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
    >>> state, tick = sup.step(state, {"t": 0.1, "action": "A04", "alpha": 0.95})
    >>> tick.state, tick.outputs["speed"]
    ('I', 0.0)
    >>> state, tick = sup.step(state, {"t": 0.2, "action": "A04", "alpha": 0.95})
    >>> tick.state, tick.outputs["goal"], tick.outputs["speed"]
    ('GTR', 'ring', 0.95)
    >>> state, tick = sup.step(state, {"t": 0.3, "action": "A04", "alpha": 1.5})
    >>> tick.state, tick.invalid
    ('ERR', 'alpha: 1.5 is above the maximum 1.0')

``step`` is pure: the :class:`SupervisorState` it takes is never changed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

from ._evaluate import Codegen, Fragment, local
from ._rule import TransitionRule
from .model import BoolDomain, EnumDomain, Hold, Input, RealDomain, Spec, Value

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

__all__ = ["BadLine", "Supervisor", "SupervisorState", "Tick", "compile"]

_MAX_FLOAT = 1.7976931348623157e308


class BadLine(NamedTuple):
    """A trace line that is not a JSON object; stepping it gives an invalid tick with ``reason``."""

    reason: str


class SupervisorState(NamedTuple):
    """Everything the supervisor remembers between ticks.

    ``state`` indexes :attr:`Supervisor.state_names`; ``counts`` are the timers' tick counts in
    spec order; ``outputs`` the last output values (what ``hold`` keeps); ``last_t`` the time of
    the last sample whose ``t`` was accepted (``-inf`` before any).
    """

    tick: int
    state: int
    counts: tuple[int, ...]
    outputs: tuple[Value, ...]
    last_t: float = -math.inf


class _TickFields(NamedTuple):
    tick: int
    t: float | None
    state: str
    output_values: tuple[Value, ...]
    timer_counts: tuple[int, ...]
    invalid: str | None = None
    transition: str | None = None  # the name of the transition taken, None when the state stayed


class Tick(_TickFields):
    """What one sample did: the state entered, its outputs and timers, why it was invalid.

    ``outputs`` maps output names to values and ``timers`` timer names to seconds (exact
    multiples of the period, rounded once to a double); both are built when read, from
    :attr:`output_values` and :attr:`timer_counts`, so a tick costs no dicts to make.
    """

    __slots__ = ()
    # Set on the per-spec subclass that ``compile`` makes.
    _output_names: tuple[str, ...] = ()
    _timer_names: tuple[str, ...] = ()
    _period: tuple[int, int] = (1, 1)

    @property
    def outputs(self) -> dict[str, Value]:
        """Output values by name."""
        return dict(zip(self._output_names, self[3], strict=True))

    @property
    def timers(self) -> dict[str, float]:
        """Timer values by name, in seconds."""
        num, den = self._period
        return {n: c * num / den for n, c in zip(self._timer_names, self[4], strict=True)}

    def to_json(self) -> dict[str, Any]:
        """The ``taskvet run --json`` record of this tick."""
        return {
            "tick": self.tick,
            "t": self.t,
            "state": self.state,
            "outputs": self.outputs,
            "timers": self.timers,
            "transition": self.transition,
            "invalid": self.invalid,
        }

    def __repr__(self) -> str:
        return (
            f"Tick(tick={self.tick}, t={self.t!r}, state={self.state!r}, "
            f"outputs={self.outputs!r}, timers={self.timers!r}, invalid={self.invalid!r}, "
            f"transition={self.transition!r})"
        )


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
                if kind is not int:
                    return None, f"{name}: expected a number, got {_describe(value)}"
                try:
                    value = float(value)
                except OverflowError:
                    return None, f"{name}: {value} is too large for a double"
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
        self.state_names: tuple[str, ...] = spec.state_names
        self.timer_names: tuple[str, ...] = tuple(spec.timers)
        self.output_names: tuple[str, ...] = tuple(spec.outputs)
        self.input_names: tuple[str, ...] = tuple(spec.inputs)
        self._index = {name: k for k, name in enumerate(self.state_names)}
        self._validators: list[tuple[str, Validator, Any]] = [
            (i.name, _validator(i), _MISSING if i.default is None else i.default)
            for i in spec.inputs.values()
        ]
        self._known_fields = frozenset(spec.inputs) | {"t"}
        generated = _generate(spec, self)
        self._advance: Callable[..., tuple[SupervisorState, Tick]] = generated["_advance"]
        self._invalid: Callable[..., tuple[SupervisorState, Tick]] = generated["_invalid"]
        self.rule = TransitionRule(
            spec, generated["_count"], generated["_select"], generated["_outputs"]
        )
        """The transition rule alone, for analyses that evaluate it on chosen inputs."""
        self.step: Callable[[SupervisorState, Any], tuple[SupervisorState, Tick]] = generated[
            "step"
        ]
        self._initial = SupervisorState(
            0,
            self._index[spec.initial_state],
            (0,) * len(self.timer_names),
            tuple(spec.states[spec.initial_state].outputs[n] for n in self.output_names),  # type: ignore[misc]
            -math.inf,
        )
        self._batch: Any = None

    # ------------------------------------------------------------------ scalar

    def initial(self) -> SupervisorState:
        """The state before any tick."""
        return self._initial

    def validate(
        self, sample: Any, last_t: float = -math.inf
    ) -> tuple[dict[str, Any], float | None, str | None]:
        """Check one sample: ``(inputs, t, reason)``; ``reason`` is None for a valid sample.

        ``t`` is the sample's time when it is a finite number after ``last_t``, else None.
        """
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
        elif type(t) is int and not -(2**1023) < t < 2**1023:
            reasons.append(f"t: {t} is too large for a double")
        elif not math.isfinite(t):
            reasons.append(f"t: {t!r} is not a finite number")
        elif not t > last_t:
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

    def _slow_step(self, state: SupervisorState, sample: Any) -> tuple[SupervisorState, Tick]:
        """``step`` for samples the generated fast path does not take (invalid, ints, notes)."""
        inputs, t, reason = self.validate(sample, state.last_t)
        if reason is not None:
            return self._invalid(state, t, reason)
        return self._advance(state, t, *[inputs[name] for name in self.input_names])

    def run(self, samples: Iterable[Any], state: SupervisorState | None = None) -> list[Tick]:
        """Step through ``samples`` from the initial state (or ``state``); one Tick per sample."""
        current = self._initial if state is None else state
        step = self.step
        ticks: list[Tick] = []
        for sample in samples:
            current, tick = step(current, sample)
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

            self._batch = BatchRunner(self.rule)
        result: np.ndarray = self._batch.run(inputs, valid)
        return result

_GENERATED_BUILTINS = {
    "float": float,
    "type": type,
    "str": str,
    "len": len,
    "dict": dict,
    "bool": bool,
    "ArithmeticError": ArithmeticError,
    "KeyError": KeyError,
    "TypeError": TypeError,
}


def _dispatch(lo: int, hi: int, body: Callable[[int], list[str]], var: str) -> list[str]:
    """``if`` tree over ``var`` in [lo, hi): O(log n) comparisons to reach a state's code."""
    if hi - lo == 1:
        return body(lo)
    mid = (lo + hi) // 2
    lines = [f"if {var} < {mid}:"]
    lines += ["    " + line for line in _dispatch(lo, mid, body, var)]
    lines.append("else:")
    lines += ["    " + line for line in _dispatch(mid, hi, body, var)]
    return lines


class _Source:
    """The Python source of ``step`` and its parts for one spec, one method per function.

    The transitions are compiled once (guards, targets, resets) and written out by one
    :meth:`branches` both for ``step`` and for ``_select``, which the batch tables and the
    abstraction call (through :class:`TransitionRule`).
    """

    def __init__(self, spec: Spec, gen: Codegen) -> None:
        self.spec = spec
        self.gen = gen
        self.inputs = list(spec.inputs.values())
        self.args = ", ".join(local("i_", i.name) for i in self.inputs)
        self.timers = list(spec.timers)
        self.whiles = [gen.expr(t.while_) for t in spec.timers.values()]
        self.index = {name: k for k, name in enumerate(spec.states)}
        self.n_states = len(spec.states)
        self.leaving = self._leaving()
        self.counts_tuple = "(" + "".join(f"{local('c_', t)}, " for t in self.timers) + ")"
        self.outs_tuple = "(" + "".join(f"o_{k}, " for k in range(len(spec.outputs))) + ")"
        self.unpack = "".join(f"{local('c_', t)}, " for t in self.timers) + "= "
        self.loads = [f"{local('i_', i.name)} = i[{i.name!r}]" for i in self.inputs]

    def _leaving(self) -> list[list[tuple[Fragment, int, tuple[int, ...], str]]]:
        """Per state, the transitions that may fire: guard, target, timers reset, name."""
        leaving: list[list[tuple[Fragment, int, tuple[int, ...], str]]] = [
            [] for _ in self.spec.states
        ]
        for tr in self.spec.transitions:
            guard = self.gen.expr(tr.when)
            if guard.is_const and not guard.const:
                continue  # can never fire
            resets = tuple(self.timers.index(n) for n in tr.reset)
            for source_state in tr.sources:
                leaving[self.index[source_state]].append(
                    (guard, self.index[tr.target], resets, tr.name)
                )
        return leaving

    # ------------------------------------------------------------------ rule fragments

    def branches(
        self, state: int, taken: Callable[[int, tuple[int, ...], str], list[str]], stay: list[str]
    ) -> list[str]:
        """The transitions out of ``state`` in order, as ``if``/``elif`` on their guards: the
        first that holds runs ``taken(target, resets, name)``, none runs ``stay``."""
        lines: list[str] = []
        for k, (guard, target, resets, name) in enumerate(self.leaving[state]):
            always = guard.is_const and guard.const
            if always:
                lines.append("else:" if k > 0 else "if True:")
            else:
                lines.append(f"{'if' if k == 0 else 'elif'} {guard.code}:")
            lines += _indent(taken(target, resets, name))
            if always:
                return lines
        if lines:
            return [*lines, "else:", *_indent(stay)]
        return stay

    def select_lines(self, state: int) -> list[str]:
        """Step 3 in ``state`` for the tables: ``s2``, ``tr`` and the resets ``rs``."""
        return self.branches(
            state,
            lambda target, resets, name: [f"s2 = {target}; tr = {name!r}", f"rs = {resets!r}"],
            [f"s2 = {state}; tr = None", "rs = ()"],
        )

    def move_lines(self, state: int) -> list[str]:
        """Steps 2 to 4 in ``state``, for ``step``, in one branch of its dispatch: the timers,
        the first transition that holds with its resets and its target's outputs (so there
        is no second dispatch on the new state), or the state's own outputs."""

        def taken(target: int, resets: tuple[int, ...], name: str) -> list[str]:
            return [
                f"s = {target}; tr = {name!r}",
                *(f"{local('c_', self.timers[r])} = 0" for r in resets),
                *self.output_lines(target),
            ]

        return self.timer_lines(state) + self.branches(
            state, taken, ["tr = None", *self.output_lines(state)]
        )

    def output_lines(self, state: int) -> list[str]:
        """Step 4 in ``state``: ``o_0, o_1, ...`` (``hold`` reads the previous ``o``)."""
        spec, gen = self.spec, self.gen
        lines = []
        values = spec.states[spec.state_names[state]].outputs
        for k, name in enumerate(spec.outputs):
            value = values[name]
            real = isinstance(spec.outputs[name].domain, RealDomain)
            if isinstance(value, Hold):
                code = f"o[{k}]"
            elif isinstance(value, str | float | bool):
                code = gen.const(value, "bool" if isinstance(value, bool) else "sym").code
            else:
                frag = gen.expr(value)
                if real and frag.kind != "float":
                    frag = Fragment(f"float({frag.code})", "float")
                code = frag.code
            lines.append(f"o_{k} = {code}")
        return lines or ["pass"]

    # ------------------------------------------------------------------ the functions

    def timer_lines(self, state: int) -> list[str]:
        """Step 2 in ``state``: each timer's count, its ``while`` folded for that state."""
        lines = []
        for name, timer in self.spec.timers.items():
            var = local("c_", name)
            w = self.gen.expr_in_state(timer.while_, state)
            if w.is_const:
                lines.append(f"{var} = {var} + 1" if w.const else f"{var} = 0")
            else:
                lines.append(f"{var} = {var} + 1 if {w.code} else 0")
        return lines

    def advance_body(self) -> list[str]:
        """One valid sample, from the state tuple to the new state and its Tick."""
        unpack_counts = [self.unpack + "c"] if self.timers else []
        body = [*unpack_counts, "try:"]
        body += _indent(_dispatch(0, self.n_states, self.move_lines, "s"))
        body += [
            "except ArithmeticError as exc:",
            "    return _invalid(state, t, 'evaluation failed: ' + str(exc))",
            f"outs = {self.outs_tuple}",
            f"counts = {self.counts_tuple}",
            "return (_new(_State, (n + 1, s, counts, outs, t)),",
            "        _new(_Tick, (n, t, _NAMES[s], outs, counts, None, tr)))",
        ]
        return body

    def advance(self, body: list[str]) -> list[str]:
        head = f"def _advance(state, t, {self.args}):" if self.args else "def _advance(state, t):"
        return [head, *_indent([_UNPACK, *body])]

    def invalid(self) -> list[str]:
        """The on_invalid state, timers reset, outputs constant or held."""
        bad = self.index[self.spec.on_invalid]
        body = ["o = state[3]", f"s = {bad}", *self.output_lines(bad)]
        body += [f"{local('c_', t)} = 0" for t in self.timers]
        body += [
            "n = state[0]",
            f"outs = {self.outs_tuple}",
            f"counts = {self.counts_tuple}",
            "return (_new(_State, (n + 1, s, counts, outs, state[4] if t is None else t)),",
            "        _new(_Tick, (n, t, _NAMES[s], outs, counts, reason, None)))",
        ]
        return ["def _invalid(state, t, reason):", *_indent(body)]

    def rule(self) -> list[str]:
        """``_select``, ``_count`` and ``_outputs``: the rule over a dict of inputs, for tables."""
        unpack = [self.unpack + "c"] if self.timers else []
        select = [*self.loads, *unpack]
        select += _dispatch(0, self.n_states, self.select_lines, "s")
        select.append("return s2, rs, tr")
        count = [*self.loads, "return (" + "".join(f"bool({w.code}), " for w in self.whiles) + ")"]
        outputs = [*self.loads, *unpack, *_dispatch(0, self.n_states, self.output_lines, "s")]
        outputs.append(f"return {self.outs_tuple}")
        return [
            "def _select(s, i, c):",
            *_indent(select),
            "def _count(s, i, c):",
            *_indent(count),
            "def _outputs(s, i, c, o):",
            *_indent(outputs),
        ]

    def valid_sample(self) -> str:
        """The condition under which the fast path takes a sample as it is."""
        checks = ["type(t) is float", f"last_t < t < {_MAX_FLOAT!r}"]
        for inp in self.inputs:
            var = local("i_", inp.name)
            d = inp.domain
            if isinstance(d, RealDomain):
                lo, hi = max(d.min, -_MAX_FLOAT), min(d.max, _MAX_FLOAT)
                checks += [f"type({var}) is float", f"{lo!r} <= {var} <= {hi!r}"]
            elif isinstance(d, EnumDomain):
                # An unhashable value raises TypeError here, which sends the sample to _slow.
                checks.append(f"{var} in {self.gen.bind(frozenset(d.values))}")
            else:
                checks.append(f"({var} is True or {var} is False)")
        return " and ".join(checks)

    def reads(self) -> list[str]:
        """Reads of a sample's fields, the default for an omitted one; ``fields`` counts the
        inputs and ``t`` it has (a membership test costs less than a ``get`` call)."""
        lines = ["t = sample['t']", f"fields = {1 + len(self.inputs)}"]
        for inp in self.inputs:
            var = local("i_", inp.name)
            if inp.default is None:
                lines.append(f"{var} = sample[{inp.name!r}]")
            else:
                lines += [
                    f"if {inp.name!r} in sample:",
                    f"    {var} = sample[{inp.name!r}]",
                    "else:",
                    f"    {var} = {self.gen.bind(inp.default)}",
                    "    fields -= 1",
                ]
        return lines

    def step(self, advance_body: list[str]) -> list[str]:
        """A fast path, inlined (one call less), for a dict whose fields all check out, with
        defaults for omitted ones and annotations (``_`` fields) allowed; ``_slow`` for
        anything else."""
        body = [
            "if type(sample) is dict:",
            "    " + _UNPACK,
            "    try:",
            *("        " + line for line in self.reads()),
            f"        valid = {self.valid_sample()}",
            "        if valid and len(sample) != fields and not _ALLOWED.issuperset(sample):",
            "            valid = _notes_only(sample)  # the other fields must be annotations",
            "    except (KeyError, TypeError):",
            "        valid = False",
            "    if valid:",
            *("        " + line for line in advance_body),
            "return _slow(state, sample)",
        ]
        return ["def step(state, sample):", *_indent(body)]

    def text(self) -> str:
        advance_body = self.advance_body()
        lines = [
            *self.advance(advance_body),
            *self.invalid(),
            *self.rule(),
            *self.step(advance_body),
        ]
        return "\n".join(lines) + "\n"


_UNPACK = "n, s, c, o, last_t = state"  # one unpacking costs less than a subscript per field


def _indent(lines: list[str]) -> list[str]:
    return ["    " + line for line in lines]


_REMEMBERED_NOTES = 256
"""Annotation names a supervisor remembers, so that a trace's notes cost one set test."""


def _annotations(known: frozenset[str]) -> dict[str, Any]:
    """``_ALLOWED``, the fields seen to be inputs, ``t`` or annotations, and ``_notes_only``,
    whether a sample's other fields are all annotations (remembering their names, up to
    :data:`_REMEMBERED_NOTES`)."""
    allowed = set(known)

    def notes_only(sample: dict[Any, Any]) -> bool:
        for key in sample:
            if key not in allowed:
                if type(key) is not str or key[:1] != "_":
                    return False
                if len(allowed) < len(known) + _REMEMBERED_NOTES:
                    allowed.add(key)
        return True

    return {"_ALLOWED": allowed, "_notes_only": notes_only}


def _generate(spec: Spec, sup: Supervisor) -> dict[str, Any]:
    """``step`` and its parts, compiled once per spec (see :class:`_Source`)."""
    gen = Codegen(spec)
    ns = gen.namespace
    ns.update(_GENERATED_BUILTINS)
    tick_type = type(
        "Tick",
        (Tick,),
        {
            "__slots__": (),
            "_output_names": tuple(spec.outputs),
            "_timer_names": tuple(spec.timers),
            "_period": (spec.period.numerator, spec.period.denominator),
        },
    )
    ns.update(
        _new=tuple.__new__,
        _State=SupervisorState,
        _Tick=tick_type,
        _NAMES=spec.state_names,
        _slow=sup._slow_step,
        **_annotations(frozenset(spec.inputs) | {"t"}),
    )
    source = _Source(spec, gen).text()
    scope: dict[str, Any] = gen.function(source)
    scope["__source__"] = source
    return scope


def compile(spec: Spec) -> Supervisor:
    """Compile a loaded spec into an executable :class:`Supervisor`.

    >>> from automaton import load, compile
    >>> sup = compile(load("specs/pick_and_place.yaml"))
    >>> sup.state_names
    ('I', 'GTR', 'G', 'GTT', 'R', 'End', 'ERR', 'UI')
    """
    return Supervisor(spec)
