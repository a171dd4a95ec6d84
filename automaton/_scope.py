"""Names and values of expressions over a spec: the scope an expression is checked in, the
types of inputs and outputs, and the exact value of a constant sub-expression."""

from __future__ import annotations

from collections.abc import Mapping
from fractions import Fraction

from . import expr as ex
from .model import (
    BoolDomain,
    Domain,
    EnumDomain,
    Input,
    Output,
    Parameter,
    RealDomain,
    Spec,
    Timer,
)

__all__ = ["constant_value", "make_scope", "scope_of", "type_of"]


def constant_value(node: ex.Expr, parameters: Mapping[str, Fraction]) -> Fraction | None:
    """The exact value of a sub-expression made of numbers and parameters, else None."""
    match node:
        case ex.Num(value=v):
            return v
        case ex.Name(id=ident):
            return parameters.get(ident)
        case ex.Neg(operand=a):
            va = constant_value(a, parameters)
            return None if va is None else -va
        case ex.BinOp(op=op, left=a, right=b):
            va, vb = constant_value(a, parameters), constant_value(b, parameters)
            if va is None or vb is None or (op == "/" and vb == 0):
                return None
            return {"+": va + vb, "-": va - vb, "*": va * vb}[op] if op != "/" else va / vb
    return None


def type_of(name: str, domain: Domain) -> ex.Type:
    """The expression type of a variable of ``domain``."""
    if isinstance(domain, EnumDomain):
        return ex.EnumType(name, domain.values)
    if isinstance(domain, BoolDomain):
        return "bool"
    return "num"


def make_scope(
    states: tuple[str, ...],
    parameters: Mapping[str, Parameter],
    inputs: Mapping[str, Input],
    timers: Mapping[str, Timer] | None = None,
    outputs: Mapping[str, Output] | None = None,
) -> dict[str, ex.VarInfo]:
    """The names an expression may use, for :func:`automaton.expr.check`."""
    scope: dict[str, ex.VarInfo] = {"state": ex.VarInfo("state", ex.EnumType("state", states))}
    for p in parameters.values():
        scope[p.name] = ex.VarInfo("parameter", "num")
    for i in inputs.values():
        real = isinstance(i.domain, RealDomain)
        scope[i.name] = ex.VarInfo("input", type_of(i.name, i.domain), real)
    for t in (timers or {}).values():
        scope[t.name] = ex.VarInfo("timer", "num")
    for o in (outputs or {}).values():
        real = isinstance(o.domain, RealDomain)
        scope[o.name] = ex.VarInfo("output", type_of(o.name, o.domain), real)
    return scope


def scope_of(spec: Spec, *, timers: bool = True, outputs: bool = False) -> dict[str, ex.VarInfo]:
    """The scope of expressions over a loaded spec (guards by default). With top-level
    ``variables:``, ``state`` takes the locations as written (see ``over_product``)."""
    anonymous = spec.components and not spec.components[0].qualified
    return make_scope(
        tuple(spec.components[0].states) if anonymous else spec.state_names,
        spec.parameters,
        spec.inputs,
        spec.timers if timers else None,
        spec.outputs if outputs else None,
    )
