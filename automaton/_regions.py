"""Exact partitions of input domains and timer counts, derived from the executable semantics.

Every comparison in a spec's expressions is an *atom*. Within one region of a partition, every
atom has the same truth value, so one representative stands for the whole region. Regions of a
real input are ranges of IEEE doubles; they are found by bisection over the doubles themselves,
evaluating the very closures the supervisor runs, so the partition cannot drift from ``step``:

* an atom ``f(alpha) OP g`` where ``f`` is monotone in ``alpha`` (built from ``alpha``,
  constants, ``+ -``, and ``* /`` by constants) and ``g`` is constant splits ``alpha``'s domain
  into three consecutive ranges: below, equal, above. Each boundary is the first double of the
  next range, so ``alpha <= T_l`` yields the point region ``{T_l}`` between two open ones.
* an atom ``f(timer) OP g`` likewise splits the timer's tick counts at integer cuts.

Atoms of any other shape (two real inputs, a timer against an input, a product of inputs)
raise :class:`~automaton.errors.UnsupportedSpecError`: the partition would not be exact.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from . import expr as ex
from ._evaluate import Codegen, Fragment
from .errors import UnsupportedSpecError
from .model import BoolDomain, EnumDomain, RealDomain, Spec

__all__ = [
    "InputPartition",
    "TimerPartition",
    "comparisons",
    "first_int",
    "from_ordinal",
    "ordinal",
    "partition",
    "region_of",
]

_MAX = 1.7976931348623157e308
_MAX_COUNT = 1 << 48


@dataclass(frozen=True, slots=True)
class InputPartition:
    """The classes of one input: enum values, False/True, or ranges of doubles.

    For a real input, ``cuts`` are the first doubles of regions 1.. (region 0 starts at the
    domain's minimum); ``representatives`` has one value per region, the boundary itself for
    a one-double region.
    """

    name: str
    representatives: tuple[Any, ...]
    cuts: tuple[float, ...] = ()

    @property
    def size(self) -> int:
        return len(self.representatives)


@dataclass(frozen=True, slots=True)
class TimerPartition:
    """Tick counts of one timer: region k is ``[cuts[k-1], cuts[k])``; counts saturate at
    ``saturation`` (the last cut) without changing any atom."""

    name: str
    cuts: tuple[int, ...]

    @property
    def saturation(self) -> int:
        return self.cuts[-1] if self.cuts else 0

    @property
    def size(self) -> int:
        return len(self.cuts) + 1

    def representative(self, region: int) -> int:
        return 0 if region == 0 else self.cuts[region - 1]


def partition(
    spec: Spec, exprs: Iterable[ex.Expr]
) -> tuple[tuple[InputPartition, ...], tuple[TimerPartition, ...]]:
    """Partitions of every input and timer that make every atom of ``exprs`` constant."""
    scope = Codegen(spec)
    real_cuts: dict[str, set[float]] = {
        n: set() for n, i in spec.inputs.items() if isinstance(i.domain, RealDomain)
    }
    timer_cuts: dict[str, set[int]] = {n: set() for n in spec.timers}
    for e in exprs:
        for a, op, b in comparisons(e):
            _add_cuts(spec, scope, a, op, b, real_cuts, timer_cuts)
    inputs = []
    for name, inp in spec.inputs.items():
        d = inp.domain
        if isinstance(d, EnumDomain):
            inputs.append(InputPartition(name, d.values))
        elif isinstance(d, BoolDomain):
            inputs.append(InputPartition(name, (False, True)))
        else:
            cuts = tuple(sorted(real_cuts[name]))
            inputs.append(InputPartition(name, _representatives(d, cuts), cuts))
    timers = tuple(TimerPartition(n, tuple(sorted(timer_cuts[n]))) for n in spec.timers)
    return tuple(inputs), timers


def comparisons(node: ex.Expr) -> Iterable[tuple[ex.Expr, str, ex.Expr]]:
    """Every comparison ``(left, op, right)`` in a boolean expression; ``x in [a, b]`` gives
    ``(x, "==", a)`` and ``(x, "==", b)``."""
    match node:
        case ex.Compare(operands=ops, ops=cmps):
            for k, op in enumerate(cmps):
                yield ops[k], op, ops[k + 1]
        case ex.In(item=item, options=options):
            for opt in options:
                yield item, "==", opt
        case ex.Not(operand=a):
            yield from comparisons(a)
        case ex.BoolOp(operands=ops):
            for a in ops:
                yield from comparisons(a)
        case ex.Implies(left=a, right=b):
            yield from comparisons(a)
            yield from comparisons(b)
        case _:
            pass


def _variables(node: ex.Expr, spec: Spec) -> tuple[set[str], set[str]]:
    names = ex.names(node)
    reals = {n for n in names if n in spec.inputs and isinstance(spec.inputs[n].domain, RealDomain)}
    timers = {n for n in names if n in spec.timers}
    return reals, timers


def _combine(a: int | None, b: int | None) -> int | None:
    if a is None or b is None:
        return None
    if a == 0:
        return b
    if b == 0 or a == b:
        return a
    return None


def _direction(node: ex.Expr, var: str, scope: Codegen) -> int | None:
    """+1 / -1 when ``node`` is nondecreasing / nonincreasing in ``var``, 0 when constant."""
    match node:
        case ex.Num() | ex.Literal_():
            return 0
        case ex.Name(id=ident):
            if ident == var:
                return 1
            return 0 if ident in scope.parameters else None
        case ex.Neg(operand=a):
            d = _direction(a, var, scope)
            return None if d is None else -d
        case ex.BinOp(op=op, left=a, right=b):
            da, db = _direction(a, var, scope), _direction(b, var, scope)
            if op == "+":
                return _combine(da, db)
            if op == "-":
                return _combine(da, None if db is None else -db)
            if op == "*":
                if da == 0 and db is not None:
                    return db * _sign(scope.expr(a))
                if db == 0 and da is not None:
                    return da * _sign(scope.expr(b))
                return None
            if db == 0 and da is not None:  # division by a constant
                return da * _sign(scope.expr(b))
            return None
    return None


def _sign(c: Fragment) -> int:
    assert c.is_const
    return int(c.const > 0) - int(c.const < 0)


def _add_cuts(
    spec: Spec,
    scope: Codegen,
    a: ex.Expr,
    op: str,
    b: ex.Expr,
    real_cuts: dict[str, set[float]],
    timer_cuts: dict[str, set[int]],
) -> None:
    ra, ta = _variables(a, spec)
    rb, tb = _variables(b, spec)
    reals, timers = ra | rb, ta | tb
    if not reals and not timers:
        return  # enums, bools, state and constants: exact over the product of classes
    if ex.unparse(a) == ex.unparse(b):
        return  # x OP x is constant for every valid (finite) value
    text = f"{ex.unparse(a)} {op} {ex.unparse(b)}"
    if len(reals) + len(timers) > 1:
        raise UnsupportedSpecError(
            f"the comparison {text!r} involves {', '.join(sorted(reals | timers))}; exact "
            "analysis needs each comparison to involve one real input or one timer"
        )
    (var,) = reals | timers
    direction = _combine(_direction(a, var, scope), _neg(_direction(b, var, scope)))
    if direction is None:
        raise UnsupportedSpecError(
            f"the comparison {text!r} is not monotone in {var}; exact analysis supports "
            f"{var} with constants, + and -, and * or / by constants"
        )
    if direction == 0:
        return
    ca, cb = scope.expr(a), scope.expr(b)
    lt = scope.callable(scope.compare("<", ca, cb))
    gt = scope.callable(scope.compare(">", ca, cb))

    if var in reals:
        domain = spec.inputs[var].domain
        assert isinstance(domain, RealDomain)

        def key_real(x: float) -> int:
            env = {var: x}
            r = int(bool(gt(env, (), 0))) - int(bool(lt(env, (), 0)))
            return int(direction * r)

        lo = max(domain.min, -_MAX)
        hi = min(domain.max, _MAX)
        for threshold in (0, 1):
            cut = _first_double(lambda x, th=threshold: key_real(x) >= th, lo, hi)
            if cut is not None and cut > lo:
                real_cuts[var].add(cut)
    else:
        k = scope.timer_index[var]
        n_timers = len(spec.timers)

        def key_timer(n: int) -> int:
            counts = [0] * n_timers
            counts[k] = n
            r = int(bool(gt({}, counts, 0))) - int(bool(lt({}, counts, 0)))
            return direction * r

        for threshold in (0, 1):
            cut_n = first_int(lambda n, th=threshold: key_timer(n) >= th, 0, _MAX_COUNT)
            if cut_n is not None and cut_n > 0:
                timer_cuts[var].add(cut_n)


def _neg(d: int | None) -> int | None:
    return None if d is None else -d


def _ordinal(x: float) -> int:
    i: int = struct.unpack("<q", struct.pack("<d", x))[0]
    return i if i >= 0 else -(i & 0x7FFFFFFFFFFFFFFF)


def _from_ordinal(o: int) -> float:
    bits = o if o >= 0 else (-o) | (1 << 63)
    value: float = struct.unpack("<d", struct.pack("<Q", bits))[0]
    return value


ordinal = _ordinal  # a double's position among all doubles (-0.0 and 0.0 share 0)
from_ordinal = _from_ordinal


def _first_double(pred: Any, lo: float, hi: float) -> float | None:
    """The smallest double in [lo, hi] where the monotone ``pred`` holds, or None."""
    if pred(lo):
        return lo
    if not pred(hi):
        return None
    a, b = _ordinal(lo), _ordinal(hi)  # pred(a) false, pred(b) true
    while b - a > 1:
        mid = (a + b) // 2
        if pred(_from_ordinal(mid)):
            b = mid
        else:
            a = mid
    return _from_ordinal(b)


def first_int(pred: Any, lo: int, hi: int) -> int | None:
    """The least ``n`` in ``[lo, hi]`` where the monotone ``pred`` holds (None if it never does)."""
    if pred(lo):
        return lo
    if not pred(hi):
        return None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if pred(mid):
            hi = mid
        else:
            lo = mid
    return hi


def _representatives(domain: RealDomain, cuts: tuple[float, ...]) -> tuple[float, ...]:
    lo = max(domain.min, -_MAX)
    hi = min(domain.max, _MAX)
    bounds = [lo, *cuts]
    reps = []
    for k, start in enumerate(bounds):
        last = math.nextafter(bounds[k + 1], -math.inf) if k + 1 < len(bounds) else hi
        reps.append(_nice(start, last))
    return tuple(reps)


def _nice(lo: float, hi: float) -> float:
    """A short decimal in [lo, hi] (the bound itself when the range is one double)."""
    if lo == hi:
        return lo
    if lo <= 0.0 <= hi and lo < 0.0 < hi:
        return 0.0
    mid = lo / 2 + hi / 2
    for digits in range(0, 18):
        for candidate in (round(mid, digits), math.floor(mid * 10**digits) / 10**digits):
            if lo < candidate < hi:
                return float(candidate)
    return mid


def region_of(part: InputPartition, value: Any) -> int:
    """The region index of a valid value."""
    if isinstance(value, float):
        return sum(1 for c in part.cuts if value >= c)
    return part.representatives.index(value)
