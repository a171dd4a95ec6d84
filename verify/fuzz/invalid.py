"""Invalid samples: every kind the supervisor recognises, written once for every generator.

A *corruption* is what makes one sample invalid: its kind, the field it touches and the value
it puts there. :func:`corruptions` lists every corruption of a kind that a spec admits,
simplest first; the hypothesis strategies (:mod:`verify.fuzz.strategies`) draw one of them and
shrink towards the first, the numpy trace generator (:mod:`verify.fuzz.tracegen`) picks one
by position. :func:`corrupt` applies it to a sample.

One fallback rule: where a corruption cannot be made (a kind the spec cannot have, or
``t_not_increasing`` before any accepted sample), the sample becomes a line that is not a JSON
object (:data:`FALLBACK`), which every spec rejects.

    >>> from automaton import load
    >>> spec = load("specs/pick_and_place.yaml")
    >>> corruptions(spec, "nan")
    (Corruption(kind='nan', key='t', value=nan), Corruption(kind='nan', key='alpha', value=nan))
    >>> corrupt(corruptions(spec, "missing")[1], {"action": "A01", "alpha": 0.9}, 0.1, None, 0.1)
    {'t': 0.1, 'alpha': 0.9}
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, TypeAlias

from automaton import BadLine, Spec
from automaton.model import EnumDomain, RealDomain

__all__ = [
    "FALLBACK",
    "INVALID_KINDS",
    "Corruption",
    "Sample",
    "accepted_t",
    "admits",
    "corrupt",
    "corruptions",
]

Sample: TypeAlias = dict[str, Any] | BadLine
"""One line of a trace: a sample dict, or a line that is not a JSON object."""

INVALID_KINDS: tuple[str, ...] = (
    "bad_type",
    "missing",
    "nan",
    "inf",
    "out_of_range",
    "unknown_enum",
    "unknown_field",
    "t_not_increasing",
    "bad_line",
)
"""Every kind of invalid sample the supervisor recognises.

``bad_type``: a value of the wrong JSON type (a string or null for a real, a number for an enum,
1 for a bool, a string for ``t``); ``missing``: an input without a default (or ``t``) left out;
``nan``, ``inf``: a real input (or ``t``) that is not finite; ``out_of_range``: a real below its
``min`` or above its ``max``; ``unknown_enum``: a string that is not one of an enum's values;
``unknown_field``: a field that is no input (a typo of one); ``t_not_increasing``: ``t`` not
after the last accepted one; ``bad_line``: a line that is not a JSON object.
"""


class Corruption(NamedTuple):
    """What makes a sample invalid: for ``unknown_field`` the key is the typo and the value
    the input it copies; for ``t_not_increasing`` the value is how many periods before the
    last accepted time; for ``bad_line`` the value is the reason."""

    kind: str
    key: str = ""
    value: Any = None


FALLBACK = Corruption("bad_line", "", "not a JSON object")
"""What a corruption that cannot be made becomes."""

_BAD_LINES = (
    "expected a JSON object, got a list",
    "not valid JSON: Expecting value at column 1",
    "empty line (expected a JSON object)",
    "expected a JSON object, got 3",
)


def admits(spec: Spec, kind: str) -> bool:
    """Whether ``spec`` can have an invalid sample of ``kind`` at all."""
    return bool(corruptions(spec, kind))


def corruptions(spec: Spec, kind: str) -> tuple[Corruption, ...]:
    """Every corruption of ``kind`` for ``spec``, simplest first (empty: none is possible)."""
    make = _KINDS.get(kind)
    if make is None:
        raise KeyError(kind)
    return tuple(Corruption(kind, key, value) for key, value in make(spec))


def _bad_line(spec: Spec) -> list[tuple[str, Any]]:
    return [("", reason) for reason in _BAD_LINES]


def _bad_type(spec: Spec) -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for key in ["t", *spec.inputs]:
        domain = spec.inputs[key].domain if key != "t" else RealDomain()
        if isinstance(domain, RealDomain):
            wrong: tuple[Any, ...] = ("0.5", None, True, [0.5], {"value": 1})
        elif isinstance(domain, EnumDomain):
            wrong = (0, None, True, [domain.values[0]])
        else:
            wrong = (1, 0, "true", None)
        out += [(key, w) for w in wrong]
    return out


def _missing(spec: Spec) -> list[tuple[str, Any]]:
    return [("t", None), *((i.name, None) for i in spec.inputs.values() if i.default is None)]


def _reals(spec: Spec) -> list[str]:
    return ["t", *(i.name for i in spec.inputs.values() if isinstance(i.domain, RealDomain))]


def _nan(spec: Spec) -> list[tuple[str, Any]]:
    return [(key, math.nan) for key in _reals(spec)]


def _inf(spec: Spec) -> list[tuple[str, Any]]:
    return [(key, v) for key in _reals(spec) for v in (math.inf, -math.inf)]


def _out_of_range(spec: Spec) -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for i in spec.inputs.values():
        d = i.domain
        if not isinstance(d, RealDomain):
            continue
        if math.isfinite(d.min):
            out += [(i.name, math.nextafter(d.min, -math.inf)), (i.name, d.min - 1.0)]
        if math.isfinite(d.max):
            out += [(i.name, math.nextafter(d.max, math.inf)), (i.name, d.max + 0.5)]
    return out


def _unknown_enum(spec: Spec) -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for i in spec.inputs.values():
        if isinstance(i.domain, EnumDomain):
            values = i.domain.values
            candidates = [v.lower() for v in values] + [v + "x" for v in values] + ["high", ""]
            out += [(i.name, c) for c in candidates if c not in set(values)]
    return out


def _unknown_field(spec: Spec) -> list[tuple[str, Any]]:
    fields = {"t", *spec.inputs}
    typos = [(n[:-1], n) for n in spec.inputs if len(n) > 1]
    typos += [(n + "s", n) for n in spec.inputs]
    typos = [(typo, n) for typo, n in typos if typo not in fields and typo[:1] != "_"]
    return typos or [("unknown", "")]


def _t_not_increasing(spec: Spec) -> list[tuple[str, Any]]:
    return [("t", 0), ("t", 1)]  # periods before the last accepted time


_KINDS = {
    "bad_type": _bad_type,
    "missing": _missing,
    "nan": _nan,
    "inf": _inf,
    "out_of_range": _out_of_range,
    "unknown_enum": _unknown_enum,
    "unknown_field": _unknown_field,
    "t_not_increasing": _t_not_increasing,
    "bad_line": _bad_line,
}
assert tuple(_KINDS) == INVALID_KINDS


def corrupt(
    c: Corruption, values: dict[str, Any], t: float, last_t: float | None, period: float
) -> Sample:
    """The sample at ``t`` with ``values`` (every input, or some), made invalid by ``c``.

    ``last_t`` is the last accepted time (None before any): a ``t_not_increasing`` without it
    cannot be made, and gives :data:`FALLBACK` instead.
    """
    if c.kind == "t_not_increasing" and last_t is None:
        c = FALLBACK
    if c.kind == "bad_line":
        return BadLine(str(c.value))
    sample: dict[str, Any] = {"t": t, **values}
    if c.kind == "missing":
        sample.pop(c.key, None)
    elif c.kind == "unknown_field":
        sample[c.key] = sample.get(c.value, 0.5)
    elif c.kind == "t_not_increasing":
        assert last_t is not None
        sample["t"] = last_t - c.value * period
    else:
        sample[c.key] = c.value
    return sample


def accepted_t(sample: Sample, last_t: float | None) -> float | None:
    """The last accepted time once ``sample`` is processed (as ``Supervisor.validate`` says)."""
    if isinstance(sample, BadLine):
        return last_t
    value = sample.get("t")
    if type(value) is float and math.isfinite(value) and (last_t is None or value > last_t):
        return value
    return last_t
