"""The task structure that :func:`~verify.fuzz.strategies.task_traces` draws from, found in a
spec's guards (never from names): the confidence input and its thresholds, the tolerance
timer, the action input and its order, flags, the operator's input and the states that ask
for attention."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

from automaton import Spec, UnsupportedSpecError
from automaton import expr as ex
from automaton.analysis import MIRRORED, Codegen, comparisons, first_int, per_spec, reads
from automaton.model import BoolDomain, EnumDomain, RealDomain

__all__ = ["TaskShape", "task_shape"]

_BIG_COUNT = 1 << 24

@dataclass(frozen=True, slots=True)
class TaskShape:
    """What :func:`task_traces` reads from a spec, found from its guards (never from names).

    Attributes
    ----------
    confidence
        The real input that guards and timer conditions compare with constants most often.
    low, high
        The lowest and highest constant it is compared with (``T_l`` and ``T_h`` in the
        bundled spec). Dropouts go to values where the low comparison holds, confident
        readings to values where the high one holds.
    low_values
        A predicate: the low comparison holds at this confidence (``alpha <= T_l``).
    tolerance_timer
        A timer whose condition reads the confidence and that a guard compares with a duration
        (``band``), or None.
    tolerance
        The smallest tick count at which that guard's timer comparison holds (21 for
        ``band > M_tol`` at ``M_tol: 2.0`` and a period of 0.1 s), or None.
    action
        The enum input the guards of the task's own states compare (the perceived action), or
        None. Its values are taken to be listed in task order.
    actions
        Its values, in task order.
    flags
        Bool inputs that guards read (``at_goal``): true from a per-user delay into each phase.
    operator
        An enum input read by the guards that leave the attention states (``user``), or None.
    attention
        The states that wait for the operator: ``on_invalid`` and the targets of transitions
        whose guard reads the tolerance timer (ERR and UI).
    answers
        Per attention state, the operator values its guards compare with.
    """

    confidence: str
    low: float
    high: float
    low_values: Callable[[float], bool]
    in_band: Callable[[float], bool]
    tolerance_timer: str | None
    tolerance: int | None
    action: str | None
    actions: tuple[str, ...]
    flags: tuple[str, ...]
    operator: str | None
    operator_default: str | None
    attention: tuple[str, ...]
    answers: Mapping[str, tuple[str, ...]]


def _const(gen: Codegen, node: ex.Expr) -> Fraction | float | None:
    try:
        frag = gen.operand(node)
    except (ex.ExprError, KeyError, ArithmeticError):
        return None
    if frag.is_const and frag.kind in ("exact", "float"):
        value: Fraction | float = frag.const
        return value
    return None


def _var_atoms(
    spec: Spec, gen: Codegen, exprs: Sequence[ex.Expr], var: str
) -> list[tuple[str, float]]:
    """``var OP c`` atoms of ``exprs`` (flipped when written ``c OP var``)."""
    out = []
    for e in exprs:
        for a, op, b in comparisons(e):
            if isinstance(a, ex.Name) and a.id == var:
                c = _const(gen, b)
                if c is not None:
                    out.append((op, float(c)))
            elif isinstance(b, ex.Name) and b.id == var:
                c = _const(gen, a)
                if c is not None:
                    out.append((MIRRORED[op], float(c)))
    return out


def _equal_values(exprs: Sequence[ex.Expr], var: str, values: Sequence[str]) -> list[str]:
    found: list[str] = []
    for e in exprs:
        for a, op, b in comparisons(e):
            if op != "==":
                continue
            for x, y in ((a, b), (b, a)):
                if (
                    isinstance(x, ex.Name)
                    and x.id == var
                    and isinstance(y, ex.Name)
                    and y.id in values
                    and y.id not in found
                ):
                    found.append(y.id)
    return found


_OPS: dict[str, Callable[[float, float], bool]] = {
    "<": lambda x, c: x < c,
    "<=": lambda x, c: x <= c,
    ">": lambda x, c: x > c,
    ">=": lambda x, c: x >= c,
}


def task_shape(spec: Spec) -> TaskShape:
    """The task structure :func:`task_traces` draws from, found in the spec's guards.

    What a spec needs for the richer traces: a real input that guards compare with constants
    (the confidence; required). Optional, each enabling more: a timer whose ``while`` reads the
    confidence and that a guard compares with a duration (the hover models); an enum input
    compared in the guards of the other states, its values in task order (the progression and
    the confusion model); bool inputs in guards (flags raised during each phase); an enum input
    read by the guards leaving ``on_invalid`` or the tolerance timer's target (operator
    answers in those states).

    Raises :class:`~automaton.UnsupportedSpecError` when no real input is compared with a
    constant.

    >>> from automaton import load
    >>> shape = task_shape(load("specs/pick_and_place.yaml"))
    >>> shape.confidence, shape.low, shape.high, shape.tolerance_timer, shape.tolerance
    ('alpha', 0.125, 0.93, 'band', 24)
    >>> shape.action, shape.flags, shape.operator, shape.attention
    ('action', ('at_goal',), 'user', ('ERR', 'UI'))
    """
    return _task_shape(spec)


def _task_shape(spec: Spec) -> TaskShape:
    shape: TaskShape = per_spec("fuzz task shape", spec, _make_task_shape)
    return shape


def _make_task_shape(spec: Spec) -> TaskShape:
    gen = Codegen(spec)
    guards = [t.when for t in spec.transitions]
    conf, atoms = _confidence_input(spec, gen, [*guards, *(t.while_ for t in spec.timers.values())])
    low = min(c for _, c in atoms)
    high = max(c for _, c in atoms)
    low_ops = [op for op, c in atoms if c == low and op in ("<", "<=")]
    low_op = "<=" if "<=" in low_ops else "<"

    def low_values(x: float, _c: float = low, _op: str = low_op) -> bool:
        return _OPS[_op](x, _c)

    tolerance_timer, tolerance, band_fn = _tolerance(spec, gen, conf)
    if band_fn is None:

        def between(x: float) -> bool:
            return low < x < high

        band_fn = between
    attention = _attention_states(spec, tolerance_timer)
    action, operator = _action_and_operator(spec, attention)
    actions: tuple[str, ...] = ()
    if action is not None:
        domain = spec.inputs[action].domain
        assert isinstance(domain, EnumDomain)
        actions = domain.values
    operator_default, answers = _operator_answers(spec, operator, attention)
    flags = tuple(
        n
        for n, i in spec.inputs.items()
        if isinstance(i.domain, BoolDomain) and any(n in ex.names(g) for g in guards)
    )
    return TaskShape(
        confidence=conf,
        low=low,
        high=high,
        low_values=low_values,
        in_band=band_fn,
        tolerance_timer=tolerance_timer,
        tolerance=tolerance,
        action=action,
        actions=actions,
        flags=flags,
        operator=operator,
        operator_default=operator_default,
        attention=tuple(attention),
        answers=answers,
    )


def _confidence_input(
    spec: Spec, gen: Codegen, compared: list[ex.Expr]
) -> tuple[str, list[tuple[str, float]]]:
    """The real input compared with constants most often, and those comparisons."""
    best: tuple[int, str] | None = None
    atoms_of: dict[str, list[tuple[str, float]]] = {}
    for name, inp in spec.inputs.items():
        if not isinstance(inp.domain, RealDomain):
            continue
        atoms = _var_atoms(spec, gen, compared, name)
        atoms = [(op, c) for op, c in atoms if op in _OPS]
        atoms_of[name] = atoms
        if atoms and (best is None or len(atoms) > best[0]):
            best = (len(atoms), name)
    if best is None:
        raise UnsupportedSpecError(
            f"task_traces needs a real input that the guards of spec {spec.name!r} compare "
            "with a constant (the confidence); use verify.fuzz.traces(spec) for this spec"
        )
    return best[1], atoms_of[best[1]]


def _tolerance(
    spec: Spec, gen: Codegen, conf: str
) -> tuple[str | None, int | None, Callable[[float], bool] | None]:
    """The tolerance timer (its while reads the confidence; a guard compares it with a
    duration), its first count that a guard accepts, and the confidences it counts on."""
    guards = [t.when for t in spec.transitions]
    initial = spec.state_names.index(spec.initial_state)
    timer_names = list(spec.timers)
    for name, timer in spec.timers.items():
        if conf not in ex.names(timer.while_):
            continue
        first = _first_count(spec=spec, gen=gen, guards=guards, timer=name, names=timer_names)
        if first is None:
            continue
        while_fn = gen.callable(gen.expr(timer.while_))
        defaults = _representative_inputs(spec)
        zeros = (0,) * len(timer_names)

        def timer_holds(
            x: float, _f: Any = while_fn, _d: dict[str, Any] = defaults, _z: Any = zeros
        ) -> bool:
            return bool(_f({**_d, conf: x}, _z, initial))

        return name, first, timer_holds
    return None, None, None


def _attention_states(spec: Spec, tolerance_timer: str | None) -> list[str]:
    """The states that wait for the operator: the invalid-sample state and the targets of
    transitions on the tolerance timer."""
    attention = [spec.on_invalid]
    if tolerance_timer is not None:
        for tr in spec.transitions:
            if tolerance_timer in ex.names(tr.when) and tr.target not in attention:
                attention.append(tr.target)
    return attention


def _action_and_operator(spec: Spec, attention: list[str]) -> tuple[str | None, str | None]:
    """The enum the task's transitions read (the action), and the one only transitions out
    of the attention states read (the operator's command); a guard reads what the timers it
    reads do."""
    enums = [n for n, i in spec.inputs.items() if isinstance(i.domain, EnumDomain)]
    from_attention = [tr.when for tr in spec.transitions if set(tr.sources) & set(attention)]
    elsewhere = [tr.when for tr in spec.transitions if not set(tr.sources) <= set(attention)]

    def read_elsewhere(n: str) -> bool:
        return any(reads(spec, w, n) for w in elsewhere)

    operator = next(
        (
            n
            for n in enums
            if any(reads(spec, w, n) for w in from_attention) and not read_elsewhere(n)
        ),
        None,
    )
    action = next((n for n in enums if n != operator and read_elsewhere(n)), None)
    return action, operator


def _operator_answers(
    spec: Spec, operator: str | None, attention: list[str]
) -> tuple[str | None, dict[str, tuple[str, ...]]]:
    """The operator's default command, and per attention state the commands it answers."""
    answers: dict[str, tuple[str, ...]] = {}
    if operator is None:
        return None, answers
    domain = spec.inputs[operator].domain
    assert isinstance(domain, EnumDomain)
    default = spec.inputs[operator].default
    for state in attention:
        whens = [tr.when for tr in spec.transitions if state in tr.sources]
        answers[state] = tuple(_equal_values(whens, operator, domain.values))
    return (default if isinstance(default, str) else domain.values[0]), answers


def _representative_inputs(spec: Spec) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name, inp in spec.inputs.items():
        d = inp.domain
        if inp.default is not None:
            out[name] = inp.default
        elif isinstance(d, EnumDomain):
            out[name] = d.values[0]
        elif isinstance(d, BoolDomain):
            out[name] = False
        else:
            out[name] = max(min(0.0, d.max), d.min)
    return out


def _first_count(
    spec: Spec, gen: Codegen, guards: Sequence[ex.Expr], timer: str, names: list[str]
) -> int | None:
    """The smallest tick count at which a guard's ``timer > c`` (or ``>=``) comparison holds."""
    k = names.index(timer)
    best: int | None = None
    for g in guards:
        for a, op, b in comparisons(g):
            if isinstance(a, ex.Name) and a.id == timer:
                other, op2 = b, op
            elif isinstance(b, ex.Name) and b.id == timer:
                other, op2 = a, MIRRORED[op]
            else:
                continue
            if op2 not in (">", ">=") or _const(gen, other) is None:
                continue
            fn = gen.callable(gen.compare(op2, gen.expr(ex.Name(timer)), gen.operand(other)))

            def holds(n: int, _fn: Any = fn) -> bool:
                counts = [0] * len(names)
                counts[k] = n
                return bool(_fn({}, counts, 0))

            first = first_int(holds, 0, _BIG_COUNT)
            if not first:  # holds from 0 on, or never
                continue
            best = first if best is None else min(best, first)
    del spec
    return best


