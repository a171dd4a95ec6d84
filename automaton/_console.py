"""The operator's console as a spec's guards use it: which states wait for an
acknowledgement, which ask for the next action (found from the guards, never from names)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

from . import expr as ex
from .model import EnumDomain, Spec


@dataclass(frozen=True, slots=True)
class Console:
    """How the operator's enum input answers the states that wait for it.

    Attributes
    ----------
    input
        The operator's input (``user``).
    idle
        Its value when the operator does nothing (the input's default, else its first value).
    acks
        Per state that waits for an acknowledgement, the value that gives it: a value of the
        input that the guards leaving the state compare it with and that is not an action
        (``{ERR: ack}``).
    asks
        The states whose exits read an action from the operator: the supervisor asks which
        action comes next (``(UI,)``), in the spec's order.
    """

    input: str
    idle: str
    acks: Mapping[str, str]
    asks: tuple[str, ...]

    @property
    def waiting(self) -> frozenset[str]:
        """The states that wait for the operator (those that ask and those that want an
        acknowledgement)."""
        return frozenset((*self.asks, *self.acks))

    def misread_move(self, source: str, target: str, read: object, truth: object) -> bool:
        """Whether a move from ``source`` to ``target``, taken on an action-driven transition
        while the action was read as ``read`` and the surgeon did ``truth``, is perception's
        mistake. A move into or out of a waiting state is the operator's answer, not a
        reading, so it never counts."""
        return read != truth and source not in self.waiting and target not in self.waiting


def values_compared(node: ex.Expr, var: str) -> list[str]:
    """The names that ``var`` is compared equal with (``==`` or ``in``) in ``node``, in order."""
    out: list[str] = []

    def add(name: str) -> None:
        if name not in out:
            out.append(name)

    for n in ex.walk(node):
        if isinstance(n, ex.Compare) and len(n.ops) == 1 and n.ops[0] == "==":
            a, b = n.operands
            for x, y in ((a, b), (b, a)):
                if isinstance(x, ex.Name) and x.id == var and isinstance(y, ex.Name):
                    add(y.id)
        elif isinstance(n, ex.In) and isinstance(n.item, ex.Name) and n.item.id == var:
            for o in n.options:
                if isinstance(o, ex.Name):
                    add(o.id)
    return out


def through_timers(
    spec: Spec, node: ex.Expr, state: str | None = None
) -> tuple[ex.Expr, ...]:
    """``node`` and the ``while`` conditions of the timers it reads: what a guard depends on.

    A guard ``held > 0.1`` on a timer ``held: {while: action == A04}`` reads ``action`` as
    surely as ``action == A04`` does (over the ticks the timer counts). With ``state``, each
    expression is taken :func:`in_state` that state: what the guard of a transition leaving
    it depends on there (a timer counts, and a guard is read, in the state the tick starts
    in).
    """
    used = ex.names(node)
    exprs = (node, *(t.while_ for name, t in spec.timers.items() if name in used))
    return exprs if state is None else tuple(in_state(e, state) for e in exprs)


def in_state(node: ex.Expr, state: str) -> ex.Expr:
    """``node`` with every comparison of ``state`` with a state name replaced by its value in
    ``state``, and the connectives around it simplified: the parts of ``node`` that matter
    while the supervisor is in ``state``.

    >>> ex.unparse(in_state(ex.parse("state == I and action == A04 or state == G and x"), "G"))
    'x'
    """

    def fixed(n: ex.Expr) -> ex.Expr | None:
        if isinstance(n, ex.Compare) and len(n.ops) == 1 and n.ops[0] in ("==", "!="):
            a, b = n.operands
            for x, y in ((a, b), (b, a)):
                if isinstance(x, ex.Name) and x.id == "state" and isinstance(y, ex.Name):
                    return ex.Literal_((y.id == state) == (n.ops[0] == "=="), n.offset)
        if (
            isinstance(n, ex.In)
            and isinstance(n.item, ex.Name)
            and n.item.id == "state"
            and all(isinstance(o, ex.Name) for o in n.options)
        ):
            return ex.Literal_(any(getattr(o, "id", None) == state for o in n.options), n.offset)
        return None

    return _simplified(ex.replace(node, fixed))


def _simplified(node: ex.Expr) -> ex.Expr:
    """``node`` with constant operands of ``not``, ``and``, ``or`` and ``->`` folded away."""
    match node:
        case ex.Not(operand=a):
            inner = _simplified(a)
            if isinstance(inner, ex.Literal_):
                return ex.Literal_(not inner.value, node.offset)
            return ex.Not(inner, node.offset)
        case ex.BoolOp(op=op, operands=ops):
            absorbing = op == "or"  # True absorbs an or, False an and
            kept: list[ex.Expr] = []
            for operand in map(_simplified, ops):
                if isinstance(operand, ex.Literal_):
                    if operand.value == absorbing:
                        return ex.Literal_(absorbing, node.offset)
                    continue
                kept.append(operand)
            if not kept:
                return ex.Literal_(not absorbing, node.offset)
            return kept[0] if len(kept) == 1 else ex.BoolOp(op, tuple(kept), node.offset)
        case ex.Implies(left=a, right=b):
            left, right = _simplified(a), _simplified(b)
            if isinstance(left, ex.Literal_):
                return right if left.value else ex.Literal_(True, node.offset)
            if isinstance(right, ex.Literal_) and right.value:
                return right
            return ex.Implies(left, right, node.offset)
    return node


def reads(spec: Spec, node: ex.Expr, var: str) -> bool:
    """Whether ``node`` reads ``var``, directly or through a timer."""
    return any(var in ex.names(e) for e in through_timers(spec, node))


def console(spec: Spec, operator: str, actions: Sequence[str]) -> Console | None:
    """The console of ``spec`` whose operator input is ``operator`` and whose action values
    are ``actions``; None when the spec has no such enum input."""
    inp = spec.inputs.get(operator)
    if inp is None or not isinstance(inp.domain, EnumDomain):
        return None
    values = inp.domain.values
    idle = inp.default if isinstance(inp.default, str) else values[0]
    acks: dict[str, str] = {}
    asks: list[str] = []
    for state in spec.state_names:
        compared: list[str] = []
        for tr in spec.transitions:
            if state in tr.sources:
                for e in through_timers(spec, tr.when, state):
                    compared += [v for v in values_compared(e, operator) if v in values]
        others = [v for v in compared if v not in actions and v != idle]
        if others:
            acks[state] = others[0]
        if any(v in actions for v in compared):
            asks.append(state)
    return Console(input=operator, idle=idle, acks=MappingProxyType(acks), asks=tuple(asks))
