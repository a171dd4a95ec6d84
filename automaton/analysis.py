"""What analyses of a spec may use of the automaton package: its public contract with
``verify`` (the checker, the fuzzer, the exporters) and any other tool built on taskvet.

- **Expressions to code**: :class:`Codegen` compiles an expression of the spec language into a
  Python function (the one place where an expression's meaning is decided); :class:`Fragment`
  is a compiled sub-expression, :data:`Kind` its type, :func:`uses` whether generated code reads
  a variable, :data:`MIRRORED` a comparison with its operands swapped.
- **Finite partitions**: :func:`partition` splits every real input into the regions that the
  given expressions cannot tell apart, and every timer's count into regions (with a saturation
  count); :func:`comparisons` lists the comparisons of an expression, :func:`region_of` the
  region of a value, :func:`first_int` the first count where a monotone condition holds,
  :func:`ordinal` and :func:`from_ordinal` a double's position among all doubles and back.
- **The rule over classes**: :class:`TransitionRule` (``Supervisor.rule``) applies steps 2–4 of
  a tick on chosen inputs and counts; :class:`RuleTables` tabulates it over partitions;
  :func:`strides` and :func:`representatives` index the classes in mixed radix.
- **Table walks**: :func:`walk_states` and :func:`walk_product` run classes through flat
  next-configuration tables (:func:`pack_product` packs the product's into one),
  :func:`regions` encodes real values by their cuts; compiled (numba, the ``taskvet[fast]``
  extra) where :data:`COMPILED`, numpy otherwise, same arrays;
  :func:`jit` compiles another package's loop the same way, :func:`use_compiled` says whether
  a call runs compiled.
- **The console**: :func:`console` finds, from the guards, the states that wait for the
  operator's acknowledgement and those that ask for the next action; :func:`values_compared`;
  :func:`reads` and :func:`through_timers` what a guard reads, through the timers it reads;
  :func:`in_state` the part of an expression that matters in one state.
- **Scopes**: :func:`scope_of` and :func:`make_scope` give the names an expression may use.
- **Caching**: :func:`per_spec` remembers a derived value per spec object.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any, TypeVar

from ._compose import IN_RANGE, component_moves, over_product
from ._console import Console, console, in_state, reads, through_timers, values_compared
from ._evaluate import MIRRORED, Codegen, Fn, Fragment, Kind, local, uses
from ._hints import did_you_mean
from ._kernel import (
    COMPILED,
    jit,
    pack_product,
    regions,
    use_compiled,
    walk_product,
    walk_states,
)
from ._regions import (
    InputPartition,
    TimerPartition,
    comparisons,
    first_int,
    from_ordinal,
    ordinal,
    partition,
    region_of,
)
from ._rule import TransitionRule
from ._scope import make_scope, scope_of
from ._tables import RuleTables, representatives, strides
from .model import Spec

__all__ = [
    "COMPILED",
    "IN_RANGE",
    "MIRRORED",
    "Codegen",
    "Console",
    "Fn",
    "Fragment",
    "InputPartition",
    "Kind",
    "RuleTables",
    "TimerPartition",
    "TransitionRule",
    "comparisons",
    "component_moves",
    "console",
    "did_you_mean",
    "first_int",
    "from_ordinal",
    "in_state",
    "jit",
    "local",
    "make_scope",
    "ordinal",
    "over_product",
    "pack_product",
    "partition",
    "per_spec",
    "reads",
    "region_of",
    "regions",
    "representatives",
    "scope_of",
    "strides",
    "through_timers",
    "use_compiled",
    "uses",
    "values_compared",
    "walk_product",
    "walk_states",
]

T = TypeVar("T")

_REMEMBERED: OrderedDict[tuple[str, int], tuple[Spec, Any]] = OrderedDict()
_CAPACITY = 64


def per_spec(kind: str, spec: Spec, make: Callable[[Spec], T]) -> T:
    """``make(spec)``, remembered under ``kind`` for the last few specs.

    Specs are keyed by identity: a Spec never changes after loading, and the entry holds the
    spec, so its id cannot be reused while the entry is remembered.

    >>> from automaton import load
    >>> spec, made = load("specs/pick_and_place.yaml"), []
    >>> count = lambda s: made.append(s) or len(s.states)
    >>> per_spec("state count", spec, count), per_spec("state count", spec, count), len(made)
    (8, 8, 1)
    """
    key = (kind, id(spec))
    got = _REMEMBERED.get(key)
    if got is not None and got[0] is spec:
        _REMEMBERED.move_to_end(key)
        value: T = got[1]
        return value
    made = make(spec)
    _REMEMBERED[key] = (spec, made)
    while len(_REMEMBERED) > _CAPACITY:
        _REMEMBERED.popitem(last=False)
    return made
