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


def through_timers(spec: Spec, node: ex.Expr) -> tuple[ex.Expr, ...]:
    """``node`` and the ``while`` conditions of the timers it reads: what a guard depends on.

    A guard ``held > 0.1`` on a timer ``held: {while: action == A04}`` reads ``action`` as
    surely as ``action == A04`` does (over the ticks the timer counts).
    """
    used = ex.names(node)
    return (node, *(t.while_ for name, t in spec.timers.items() if name in used))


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
                for e in through_timers(spec, tr.when):
                    compared += [v for v in values_compared(e, operator) if v in values]
        others = [v for v in compared if v not in actions and v != idle]
        if others:
            acks[state] = others[0]
        if any(v in actions for v in compared):
            asks.append(state)
    return Console(input=operator, idle=idle, acks=MappingProxyType(acks), asks=tuple(asks))
