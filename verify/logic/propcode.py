"""Property expressions -> Python functions, with the supervisor's own number semantics.

A property reads a tick's inputs, the state, outputs and timers after it, and ``prev(x)``
before it. The generated function is ``f(i, s, o, c, ps, po, pc, _inv)``: inputs (a mapping),
state index, outputs tuple, timer counts tuple, the same three for the previous tick, and
whether the tick's sample was invalid. On an invalid tick the inputs are unknown, and every
comparison that reads one is false (a bare bool input too); the logic around it applies as
usual, so ``alpha <= T_l -> state == ERR`` holds there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from fractions import Fraction
from typing import Any

from automaton import Spec
from automaton import expr as ex
from automaton.analysis import Codegen, Fragment, Kind, local, uses
from automaton.model import BoolDomain, EnumDomain, Hold, RealDomain

PropertyFn = Callable[..., bool]


def _kind(domain: object) -> Kind:
    if isinstance(domain, RealDomain):
        return "float"
    if isinstance(domain, EnumDomain):
        return "enum"
    assert isinstance(domain, BoolDomain)
    return "bool"


class PropertyCodegen(Codegen):
    def __init__(self, spec: Spec) -> None:
        super().__init__(spec)
        self.output_index = {name: k for k, name in enumerate(spec.outputs)}

    def name(self, ident: str) -> Fragment:
        inp = self.spec.inputs.get(ident)
        if inp is not None and isinstance(inp.domain, BoolDomain):
            return Fragment(f"(not _inv and {local('i_', ident)})", "bool")
        if ident in self.spec.outputs:
            return Fragment(local('o_', ident), _kind(self.spec.outputs[ident].domain))
        return super().name(ident)

    def call(self, node: ex.Call) -> Fragment:
        if node.func != "prev":
            return super().call(node)
        (arg,) = node.args
        assert isinstance(arg, ex.Name)
        ident = arg.id
        if ident == "state":
            return Fragment("ps", "state")
        if ident in self.spec.outputs:
            return Fragment(local('po_', ident), _kind(self.spec.outputs[ident].domain))
        count = local("pc_", ident)
        return Fragment(f"({count} * _P)", "exact", timer_count=count)

    def compare(self, op: str, a: Fragment, b: Fragment) -> Fragment:
        """A comparison; one that reads an input is false on an invalid tick (``_inv``)."""
        frag = super().compare(op, a, b)
        if not frag.is_const and any(uses(frag.code, local('i_', n)) for n in self.spec.inputs):
            return Fragment(f"(not _inv and {frag.code})", "bool")
        return frag

    def property_function(self, node: ex.Expr) -> PropertyFn:
        """``f(i, s, o, c, ps, po, pc, _inv)``; ``_inv`` marks an invalid tick (no inputs)."""
        fn: PropertyFn = self._function(self.expr(node), "bool")
        return fn

    def numeric_function(self, node: ex.Expr) -> Callable[..., float]:
        """The value of a numeric operand, as a float, with the same arguments."""
        fn: Callable[..., float] = self._function(self.as_float(self.operand(node)), "float")
        return fn

    def _function(self, frag: Fragment, result: str) -> Any:
        return self.statements_function([], f"{result}({frag.code})")

    def statements_function(self, body: list[str], result: str) -> Any:
        """``f(i, s, o, c, ps, po, pc, _inv)`` running the generated statements ``body``
        (indented as at the top of a function) and returning the expression ``result``;
        both may use ``bool``, ``float``, ``abs``, ``min``, ``max`` and ``_INF``."""
        code = "\n".join([*body, result])
        lines = ["def _f(i, s, o, c, ps, po, pc, _inv=False):"]
        for name in self.spec.inputs:
            if uses(code, local('i_', name)):
                lines.append(f"    {local('i_', name)} = i.get({name!r})")
        for k, name in enumerate(self.spec.outputs):
            if uses(code, local('o_', name)):
                lines.append(f"    {local('o_', name)} = o[{k}]")
            if uses(code, local('po_', name)):
                lines.append(f"    {local('po_', name)} = po[{k}]")
        for k, name in enumerate(self.spec.timers):
            if uses(code, local('c_', name)):
                lines.append(f"    {local('c_', name)} = c[{k}]")
            if uses(code, local('pc_', name)):
                lines.append(f"    {local('pc_', name)} = pc[{k}]")
        lines.extend(f"    {line}" for line in body)
        lines.append(f"    return {result}")
        self.namespace.update(bool=bool, float=float, abs=abs, min=min, max=max, _INF=math.inf)
        return self.function("\n".join(lines) + "\n")["_f"]


def required_on_invalid_ticks(node: ex.Expr, spec: Spec) -> bool:
    """Whether an invariant ``node`` must hold on a tick whose sample was invalid: only when
    it reads no input (the inputs of such a tick are unknown). ``check``, the monitors and the
    fuzz tables all judge invariants by this rule."""
    return not (ex.names(node) & set(spec.inputs))


def prev_names(node: ex.Expr) -> set[str]:
    """Names read through ``prev`` in ``node``."""
    return {
        n.args[0].id
        for n in ex.walk(node)
        if isinstance(n, ex.Call) and n.func == "prev" and isinstance(n.args[0], ex.Name)
    }


def substitute_outputs(node: ex.Expr, values: dict[str, ex.Expr]) -> ex.Expr:
    """``node`` with output names (and ``prev`` of them) replaced by expressions.

    ``prev(state)`` is kept (:func:`specialize` fixes it per source state); ``prev`` of a timer
    becomes the timer, which is all the input partition needs.
    """

    def swap(n: ex.Expr) -> ex.Expr | None:
        match n:
            case ex.Name(id=ident) if ident in values:
                return values[ident]
            case ex.Call(func="prev", args=(ex.Name(id=ident),)) if ident in values:
                return values[ident]
            case ex.Call(func="prev", args=(ex.Name(id="state"),)):
                return n
            case ex.Call(func="prev", args=(arg,)):
                return ex.replace(arg, swap)
        return None

    return ex.replace(node, swap)


def specialize(node: ex.Expr, previous_state: str, states: frozenset[str]) -> ex.Expr:
    """``node`` with ``prev(state)`` known to be ``previous_state``, simplified.

    Comparisons between state names fold to true or false, and so do the ``and``, ``or``,
    ``not`` and ``->`` around them, so that only the atoms that matter after
    ``previous_state`` remain.
    """

    def lit(n: ex.Expr) -> bool | None:
        return n.value if isinstance(n, ex.Literal_) else None

    def name_of(n: ex.Expr) -> str | None:
        if isinstance(n, ex.Call) and n.func == "prev":
            arg = n.args[0]
            if isinstance(arg, ex.Name) and arg.id == "state":
                return previous_state
        if isinstance(n, ex.Name) and n.id in states:
            return n.id
        return None

    def walk(n: ex.Expr) -> ex.Expr:
        match n:
            case ex.Compare(operands=(a, b), ops=(op,)) if op in ("==", "!="):
                x, y = name_of(a), name_of(b)
                if (
                    x is not None
                    and y is not None
                    and (isinstance(a, ex.Call) or isinstance(b, ex.Call))
                ):
                    return ex.Literal_((x == y) == (op == "=="), n.offset)
                return n
            case ex.In(item=item, options=options):
                x = name_of(item)
                opts = [name_of(o) for o in options]
                if isinstance(item, ex.Call) and x is not None and None not in opts:
                    return ex.Literal_(x in opts, n.offset)
                return n
            case ex.Not(operand=a):
                a2 = walk(a)
                v = lit(a2)
                return ex.Literal_(not v, n.offset) if v is not None else ex.Not(a2, n.offset)
            case ex.BoolOp(op=op, operands=ops):
                kept: list[ex.Expr] = []
                for o in ops:
                    o2 = walk(o)
                    v = lit(o2)
                    if v is None:
                        kept.append(o2)
                    elif v == (op == "or"):
                        return ex.Literal_(v, n.offset)
                if not kept:
                    return ex.Literal_(op == "and", n.offset)
                return kept[0] if len(kept) == 1 else ex.BoolOp(op, tuple(kept), n.offset)
            case ex.Implies(left=a, right=b):
                a2, b2 = walk(a), walk(b)
                va, vb = lit(a2), lit(b2)
                if va is False or vb is True:
                    return ex.Literal_(True, n.offset)
                if va is True:
                    return b2
                if vb is False:
                    return walk(ex.Not(a2, n.offset))
                return ex.Implies(a2, b2, n.offset)
        return n

    return walk(node)


def output_expr(value: Any) -> ex.Expr | None:
    """What a state gives an output, as an expression (None for ``hold``)."""
    if isinstance(value, Hold):
        return None
    if isinstance(value, bool):
        return ex.Literal_(value)
    if isinstance(value, float):
        return ex.Num(Fraction(value))
    if isinstance(value, str):
        return ex.Name(value)
    expr: ex.Expr = value
    return expr
