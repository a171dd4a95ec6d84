"""Expressions -> Python closures, with the number semantics of the spec language.

Numbers come in two kinds, decided statically:

* *exact*: literals, parameters and timers. They are :class:`~fractions.Fraction` values, so a
  timer of 20 ticks at a period of 0.1 s reads exactly 2 and equals ``M_tol: 2.0``.
* *float*: anything that involves a real input. It is an IEEE double, and an exact operand
  meeting it is rounded to the nearest double first, so ``alpha: 0.6`` equals ``T_h: 0.6``.

Sub-expressions without inputs, timers or ``state`` are folded to constants at compile time;
``timer OP constant`` is compiled to an integer comparison on the tick count.

Each closure takes ``(inputs, counts, state)``: the sample's inputs by name, the timers' tick
counts in spec order, and the index of the current state.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction
from typing import Any, Literal, NamedTuple

from . import expr as ex
from .model import BoolDomain, EnumDomain, RealDomain, Spec

Fn = Callable[[Mapping[str, Any], Sequence[int], int], Any]
Kind = Literal["bool", "exact", "float", "enum", "state", "sym"]

_CMP: dict[str, Callable[[Any, Any], bool]] = {
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
    "==": operator.eq,
    "!=": operator.ne,
}
_FLIP = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "==", "!=": "!="}
_ARITH: dict[str, Callable[[Any, Any], Any]] = {
    "+": operator.add,
    "-": operator.sub,
    "*": operator.mul,
    "/": operator.truediv,
}


class Compiled(NamedTuple):
    fn: Fn
    kind: Kind
    const: Any = None  # the value when the node folded to a constant
    is_const: bool = False
    timer: int | None = None  # index when the node is a bare timer


def _const(value: Any, kind: Kind) -> Compiled:
    return Compiled(lambda i, c, s: value, kind, value, True)


class Scope:
    """What names mean when compiling expressions over one spec."""

    def __init__(self, spec: Spec) -> None:
        self.spec = spec
        self.period = spec.period
        self.parameters = {p.name: p.value for p in spec.parameters.values()}
        self.timer_index = {name: k for k, name in enumerate(spec.timers)}
        self.state_index = {name: k for k, name in enumerate(spec.states)}

    def name(self, ident: str) -> Compiled:
        if ident in self.parameters:
            return _const(self.parameters[ident], "exact")
        inp = self.spec.inputs.get(ident)
        if inp is not None:
            kind: Kind
            if isinstance(inp.domain, RealDomain):
                kind = "float"
            elif isinstance(inp.domain, EnumDomain):
                kind = "enum"
            else:
                assert isinstance(inp.domain, BoolDomain)
                kind = "bool"
            return Compiled(lambda i, c, s: i[ident], kind)
        if ident in self.timer_index:
            k = self.timer_index[ident]
            period = self.period
            return Compiled(lambda i, c, s: c[k] * period, "exact", timer=k)
        if ident == "state":
            return Compiled(lambda i, c, s: s, "state")
        return _const(ident, "sym")


def compile_expr(node: ex.Expr, scope: Scope) -> Compiled:
    """Compile a type-checked expression into a closure."""
    out = _compile(node, scope)
    if out.kind == "sym":
        raise ex.ExprError(f"{out.const!r} is a value, not an expression", node.offset)
    return out


def _fold(out: Compiled) -> Compiled:
    """Evaluate a node whose children are all constant."""
    value = out.fn({}, (), 0)
    return _const(value, out.kind)


def _compile(node: ex.Expr, scope: Scope) -> Compiled:
    match node:
        case ex.Num(value=v):
            return _const(v, "exact")
        case ex.Literal_(value=v):
            return _const(v, "bool")
        case ex.Name(id=ident):
            return scope.name(ident)
        case ex.Not(operand=a):
            ca = _compile(a, scope)
            fa = ca.fn
            out = Compiled(lambda i, c, s: not fa(i, c, s), "bool")
            return _fold(out) if ca.is_const else out
        case ex.BoolOp(op=op, operands=operands):
            parts = [_compile(a, scope) for a in operands]
            return _boolop(op, parts)
        case ex.Neg(operand=a):
            ca = _compile(a, scope)
            fa = ca.fn
            out = Compiled(lambda i, c, s: -fa(i, c, s), ca.kind)
            return _fold(out) if ca.is_const else out
        case ex.BinOp(op=op, left=a, right=b):
            return _arith(op, _compile(a, scope), _compile(b, scope), node)
        case ex.Compare(operands=operands, ops=ops):
            parts = [_compile(a, scope) for a in operands]
            pairs = [_compare(op, parts[k], parts[k + 1], scope) for k, op in enumerate(ops)]
            return pairs[0] if len(pairs) == 1 else _boolop("and", pairs)
        case ex.In(item=item, options=options):
            ci = _compile(item, scope)
            opts = [_compile(o, scope) for o in options]
            return _boolop("or", [_compare("==", ci, o, scope) for o in opts])
        case ex.Call(func=f, offset=off):
            raise ex.ExprError(f"{f}() is not available here", off)
    raise AssertionError(node)  # pragma: no cover


def _boolop(op: str, parts: list[Compiled]) -> Compiled:
    # Constants first: they decide or vanish.
    dynamic: list[Compiled] = []
    for p in parts:
        if p.is_const:
            if op == "and" and not p.const:
                return _const(False, "bool")
            if op == "or" and p.const:
                return _const(True, "bool")
        else:
            dynamic.append(p)
    if not dynamic:
        return _const(op == "and", "bool")
    fn = dynamic[0].fn
    for p in dynamic[1:]:
        fn = _pair(op, fn, p.fn)
    return Compiled(fn, "bool")


def _pair(op: str, fa: Fn, fb: Fn) -> Fn:
    if op == "and":
        return lambda i, c, s: fa(i, c, s) and fb(i, c, s)
    return lambda i, c, s: fa(i, c, s) or fb(i, c, s)


def _as_float(x: Compiled) -> Compiled:
    if x.kind == "float":
        return x
    if x.is_const:
        return _const(float(x.const), "float")
    fx = x.fn
    return Compiled(lambda i, c, s: float(fx(i, c, s)), "float")


def _arith(op: str, a: Compiled, b: Compiled, node: ex.Expr) -> Compiled:
    if op == "/" and b.is_const and b.const == 0:
        raise ex.ExprError("division by zero", node.offset)
    if a.kind == "float" or b.kind == "float":
        a, b, kind = _as_float(a), _as_float(b), "float"
    else:
        kind = "exact"
    f = _ARITH[op]
    if b.is_const:
        fa, vb = a.fn, b.const
        out = Compiled(lambda i, c, s: f(fa(i, c, s), vb), kind)  # type: ignore[arg-type]
    else:
        fa, fb = a.fn, b.fn
        out = Compiled(lambda i, c, s: f(fa(i, c, s), fb(i, c, s)), kind)  # type: ignore[arg-type]
    return _fold(out) if a.is_const and b.is_const else out


def _compare(op: str, a: Compiled, b: Compiled, scope: Scope) -> Compiled:
    f = _CMP[op]
    if a.kind == "sym" or b.kind == "sym":
        # An enum value or state name, compared with an enum variable or with `state`.
        sym, other = (a, b) if a.kind == "sym" else (b, a)
        value = sym.const
        if other.kind == "state":
            value = scope.state_index[value]
        if other.is_const:
            return _const(f(other.const, value), "bool")
        fo = other.fn
        return Compiled(lambda i, c, s: f(fo(i, c, s), value), "bool")
    if a.kind in ("exact", "float") and (a.kind == "float" or b.kind == "float"):
        a, b = _as_float(a), _as_float(b)
    elif a.kind == "exact" and b.kind == "exact":
        fast = _timer_compare(op, a, b, scope) or _timer_compare(_FLIP[op], b, a, scope)
        if fast is not None:
            return fast
    if a.is_const and b.is_const:
        return _const(f(a.const, b.const), "bool")
    if b.is_const:
        fa, vb = a.fn, b.const
        return Compiled(lambda i, c, s: f(fa(i, c, s), vb), "bool")
    if a.is_const:
        va, fb = a.const, b.fn
        return Compiled(lambda i, c, s: f(va, fb(i, c, s)), "bool")
    fa, fb = a.fn, b.fn
    return Compiled(lambda i, c, s: f(fa(i, c, s), fb(i, c, s)), "bool")


def timer_threshold(op: str, bound: Fraction, period: Fraction) -> tuple[str, int] | bool:
    """``count * period OP bound`` as ``count OP' n`` with an integer n, or a constant verdict."""
    q = bound / period
    if op in (">", "<="):
        return op, math.floor(q)
    if op in (">=", "<"):
        return op, math.ceil(q)
    if q.denominator != 1:
        return op == "!="
    return op, int(q)


def _timer_compare(op: str, a: Compiled, b: Compiled, scope: Scope) -> Compiled | None:
    if a.timer is None or not b.is_const:
        return None
    k = a.timer
    got = timer_threshold(op, Fraction(b.const), scope.period)
    if isinstance(got, bool):
        return _const(got, "bool")
    op2, n = got
    f = _CMP[op2]
    return Compiled(lambda i, c, s: f(c[k], n), "bool")
