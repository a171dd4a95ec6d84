"""Expressions -> Python source, with the number semantics of the spec language.

This module is the one place where the meaning of an expression is decided; the supervisor's
``step``, its batch tables and the input partitions are all generated from it.

Numbers come in two kinds, decided statically:

* *exact*: literals, parameters and timers. They are :class:`~fractions.Fraction` values, so a
  timer of 20 ticks at a period of 0.1 s reads exactly 2 and equals ``M_tol: 2.0``.
* *float*: anything that involves a real input. It is an IEEE double, and an exact operand
  meeting it is rounded to the nearest double first, so ``alpha: 0.6`` equals ``T_h: 0.6``.

Sub-expressions without inputs, timers or ``state`` are folded to constants at compile time;
``timer OP constant`` becomes an integer comparison on the tick count.

Generated code names an input ``i_<name>`` (its validated value), a timer ``c_<name>`` (its
tick count) and the current state's index ``s``. User text never reaches the generated source:
names are checked identifiers, and every constant is bound in the namespace by a generated name.
"""

from __future__ import annotations

import math
import operator
import re
from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction
from typing import Any, Literal, NamedTuple

from . import expr as ex
from .model import BoolDomain, EnumDomain, RealDomain, Spec

Fn = Callable[[Mapping[str, Any], Sequence[int], int], Any]
Kind = Literal["bool", "exact", "float", "enum", "state", "sym"]

MIRRORED = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "==", "!=": "!="}
"""The comparison with its operands swapped: ``a < b`` is ``b > a``."""


class Fragment(NamedTuple):
    """A compiled sub-expression: Python source and what it computes."""

    code: str
    kind: Kind
    const: Any = None  # the value when the node folded to a constant
    is_const: bool = False
    timer_count: str | None = None  # the local holding the count, when the node is a bare timer


class Codegen:
    """Compiles expressions over one spec into Python source, and source into functions."""

    def __init__(self, spec: Spec) -> None:
        self.spec = spec
        self.period = spec.period
        self.parameters = {p.name: p.value for p in spec.parameters.values()}
        self.timer_index = {name: k for k, name in enumerate(spec.timers)}
        self.timer_names = list(spec.timers)
        self.state_index = {name: k for k, name in enumerate(spec.states)}
        self.namespace: dict[str, Any] = {"__builtins__": {}, "_P": spec.period}
        self._bound: dict[tuple[type, Any], str] = {}
        self._state: int | None = None  # the current state's index, where it is known

    # ------------------------------------------------------------------ constants

    def bind(self, value: Any) -> str:
        """A generated name for ``value`` in the generated code's namespace."""
        key = (type(value), value)
        name = self._bound.get(key)
        if name is None:
            name = f"_k{len(self._bound)}"
            self._bound[key] = name
            self.namespace[name] = value
        return name

    def const(self, value: Any, kind: Kind) -> Fragment:
        if kind == "bool":
            code = "True" if value else "False"
        elif kind == "float" and math.isfinite(value):
            code = repr(float(value))
        else:
            code = self.bind(value)
        return Fragment(code, kind, value, True)

    def fold(self, frag: Fragment) -> Fragment:
        """Evaluate a fragment without variables, once, at compile time."""
        value = self.function(f"lambda: {frag.code}")()
        return self.const(value, frag.kind)

    def function(self, source: str) -> Any:
        """Compile generated source (an expression or a module of defs) in the namespace."""
        if source.startswith("lambda"):
            return _run(f"_f = {source}", self.namespace)["_f"]
        return _run(source, self.namespace)

    # ------------------------------------------------------------------ expressions

    def expr(self, node: ex.Expr) -> Fragment:
        """Compile a type-checked expression."""
        out = self._compile(node)
        if out.kind == "sym":
            raise ex.ExprError(f"{out.const!r} is a value, not an expression", node.offset)
        return out

    def expr_in_state(self, node: ex.Expr, state: int) -> Fragment:
        """``node`` compiled where the current state is known to be ``state`` (the index), so
        its comparisons with ``state`` fold to constants."""
        self._state = state
        try:
            return self.expr(node)
        finally:
            self._state = None

    def operand(self, node: ex.Expr) -> Fragment:
        """Compile one side of a comparison (an enum value or state name is allowed)."""
        return self._compile(node)

    def name(self, ident: str) -> Fragment:
        if ident in self.parameters:
            return self.const(self.parameters[ident], "exact")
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
            return Fragment(local("i_", ident), kind)
        if ident in self.timer_index:
            count = local("c_", ident)
            return Fragment(f"({count} * _P)", "exact", timer_count=count)
        if ident == "state":
            if self._state is not None:
                return Fragment(repr(self._state), "state", self._state, True)
            return Fragment("s", "state")
        return Fragment(repr(ident), "sym", ident, True)

    def _compile(self, node: ex.Expr) -> Fragment:
        match node:
            case ex.Num(value=v):
                return self.const(v, "exact")
            case ex.Literal_(value=v):
                return self.const(v, "bool")
            case ex.Name(id=ident):
                return self.name(ident)
            case ex.Not(operand=a):
                fa = self._compile(a)
                out = Fragment(f"(not {fa.code})", "bool")
                return self.fold(out) if fa.is_const else out
            case ex.BoolOp(op=op, operands=operands):
                return self.boolop(op, [self._compile(a) for a in operands])
            case ex.Implies(left=a, right=b):
                fa = self._compile(a)
                negated = Fragment(f"(not {fa.code})", "bool")
                if fa.is_const:
                    negated = self.fold(negated)
                return self.boolop("or", [negated, self._compile(b)])
            case ex.Neg(operand=a):
                fa = self._compile(a)
                out = Fragment(f"(-{fa.code})", fa.kind)
                return self.fold(out) if fa.is_const else out
            case ex.BinOp(op=op, left=a, right=b):
                return self.arith(op, self._compile(a), self._compile(b), node)
            case ex.Compare(operands=operands, ops=ops):
                parts = [self._compile(a) for a in operands]
                pairs = [self.compare(op, parts[k], parts[k + 1]) for k, op in enumerate(ops)]
                return pairs[0] if len(pairs) == 1 else self.boolop("and", pairs)
            case ex.In(item=item, options=options):
                fi = self._compile(item)
                return self.boolop(
                    "or", [self.compare("==", fi, self._compile(o)) for o in options]
                )
            case ex.Call():
                return self.call(node)
        raise AssertionError(node)  # pragma: no cover

    def call(self, node: ex.Call) -> Fragment:
        """A function call; none are available in guards (properties add ``prev``)."""
        raise ex.ExprError(f"{node.func}() is not available here", node.offset)

    def boolop(self, op: str, parts: list[Fragment]) -> Fragment:
        dynamic: list[Fragment] = []
        for p in parts:  # constants decide, or vanish
            if p.is_const:
                if op == "and" and not p.const:
                    return self.const(False, "bool")
                if op == "or" and p.const:
                    return self.const(True, "bool")
            else:
                dynamic.append(p)
        if not dynamic:
            return self.const(op == "and", "bool")
        if len(dynamic) == 1:
            return dynamic[0]
        return Fragment("(" + f" {op} ".join(p.code for p in dynamic) + ")", "bool")

    def as_float(self, x: Fragment) -> Fragment:
        """``x`` as a float: the exact value rounded once."""
        if x.kind == "float":
            return x
        if x.is_const:
            return self.const(float(x.const), "float")
        if x.timer_count is not None:
            # count * period rounded once, by integer true division (correctly rounded, as
            # float() of the Fraction is): the same float, without a Fraction per tick.
            p = self.period
            return Fragment(f"({x.timer_count} * {p.numerator} / {p.denominator})", "float")
        return Fragment(f"float({x.code})", "float")

    def arith(self, op: str, a: Fragment, b: Fragment, node: ex.Expr) -> Fragment:
        if op == "/" and b.is_const and b.const == 0:
            raise ex.ExprError("division by zero", node.offset)
        if a.kind == "float" or b.kind == "float":
            a, b, kind = self.as_float(a), self.as_float(b), "float"
        else:
            kind = "exact"
        out = Fragment(f"({a.code} {op} {b.code})", kind)  # type: ignore[arg-type]
        return self.fold(out) if a.is_const and b.is_const else out

    def compare(self, op: str, a: Fragment, b: Fragment) -> Fragment:
        if a.kind == "sym" or b.kind == "sym":
            # An enum value or state name, against an enum variable or `state`.
            sym, other = (a, b) if a.kind == "sym" else (b, a)
            value: Any = sym.const
            if other.kind == "state":
                value = self.state_index[value]
            if other.is_const:
                return self.const(_apply(op, other.const, value), "bool")
            return Fragment(f"({other.code} {op} {value!r})", "bool")
        if a.kind in ("exact", "float") and (a.kind == "float" or b.kind == "float"):
            a, b = self.as_float(a), self.as_float(b)
        elif a.kind == "exact" and b.kind == "exact":
            fast = self._timer_compare(op, a, b) or self._timer_compare(MIRRORED[op], b, a)
            if fast is not None:
                return fast
        if a.is_const and b.is_const:
            return self.const(_apply(op, a.const, b.const), "bool")
        return Fragment(f"({a.code} {op} {b.code})", "bool")

    def _timer_compare(self, op: str, a: Fragment, b: Fragment) -> Fragment | None:
        if a.timer_count is None or not b.is_const:
            return None
        got = timer_threshold(op, Fraction(b.const), self.period)
        if isinstance(got, bool):
            return self.const(got, "bool")
        op2, n = got
        return Fragment(f"({a.timer_count} {op2} {n})", "bool")

    # ------------------------------------------------------------------ functions

    def callable(self, frag: Fragment) -> Fn:
        """A function ``(inputs, counts, state) -> value`` computing ``frag``."""
        lines = ["def _f(i, c, s):"]
        for name in self.spec.inputs:
            if uses(frag.code, local("i_", name)):
                lines.append(f"    {local('i_', name)} = i[{name!r}]")
        for k, name in enumerate(self.timer_names):
            if uses(frag.code, local("c_", name)):
                lines.append(f"    {local('c_', name)} = c[{k}]")
        lines.append(f"    return {frag.code}")
        fn: Fn = self.function("\n".join(lines) + "\n")["_f"]
        return fn


_OPS: dict[str, Callable[[Any, Any], Any]] = {
    "<": operator.lt,
    "<=": operator.le,
    ">": operator.gt,
    ">=": operator.ge,
    "==": operator.eq,
    "!=": operator.ne,
}


def _apply(op: str, a: Any, b: Any) -> bool:
    return bool(_OPS[op](a, b))


def local(prefix: str, name: str) -> str:
    """The generated code's local for a spec name (``i_alpha``, ``c_band``): a component's
    name ``gate.moving`` becomes ``c_gate·moving`` (a middle dot may continue a Python
    identifier; a spec's own names are ASCII, so no two names meet)."""
    return prefix + name.replace(".", "\u00b7")


def uses(code: str, variable: str) -> bool:
    """Whether generated ``code`` reads the local ``variable`` (``i_alpha``, ``c_band``)."""
    return re.search(rf"\b{re.escape(variable)}\b", code) is not None


def _run(source: str, namespace: dict[str, Any]) -> dict[str, Any]:
    scope = dict(namespace)
    exec(compile(source, "<taskvet generated>", "exec"), scope)
    return scope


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
