"""Hypothesis strategies that draw traces for a spec, so hypothesis can shrink failing ones.

A drawn trace is a list of samples in the format :func:`automaton.read_trace` yields and
:meth:`automaton.Supervisor.step` takes: dicts with ``t`` and every input, and, for
invalid lines, :class:`automaton.BadLine`. The strategies draw the trace and nothing else, so
a failing test shrinks to a minimal failing trace that ``taskvet run`` replays once written
with :func:`automaton.trace.dump_samples`.

* :func:`traces` works for any spec. Each input is drawn from its declared domain; real values
  are drawn near every constant the spec compares them with (the exact boundaries
  :mod:`automaton._regions` finds, and the doubles just below them), and samples are held for
  as many ticks as the timers' comparisons need, so timers cross their thresholds.
* :func:`task_traces` draws task-like traces for specs shaped like
  ``specs/pick_and_place.yaml`` (see :func:`task_shape` for what a spec needs): a nominal
  progression of actions with per-user timing, the confidence models of :func:`confidence`,
  misclassified and out-of-order actions from a confusion model, operator inputs in the states
  that wait for them, timing jitter and invalid samples of every kind.
* :func:`invalid_sample` draws one invalid sample of a kind in :data:`INVALID_KINDS`.

Every invalid sample except a :class:`~automaton.BadLine` carries the annotation
``"_fuzz": KIND`` (fields starting with ``_`` are ignored by the supervisor), so a test can
tell what was meant to be wrong; a valid sample has no annotation.

    >>> from hypothesis import find, settings
    >>> from automaton import load, compile
    >>> spec = load("specs/pick_and_place.yaml")
    >>> sup = compile(spec)
    >>> find(traces(spec, max_ticks=5),
    ...      lambda trace: any(tick.state == "ERR" for tick in sup.run(trace)),
    ...      settings=settings(derandomize=True, database=None))
    [{'t': 0.1, 'action': 'A01', 'alpha': 0.0, 'at_goal': False, 'user': 'none'}]
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from statistics import NormalDist
from typing import Any, NamedTuple

from hypothesis import strategies as st

from automaton import Spec, Supervisor, TaskvetError, UnsupportedSpecError, compile
from automaton import expr as ex
from automaton.analysis import comparisons, partition, per_spec
from automaton.model import BoolDomain, EnumDomain, Hold, Input, RealDomain
from verify.fuzz.invalid import (
    INVALID_KINDS,
    Corruption,
    Sample,
    accepted_t,
    admits,
    corrupt,
    corruptions,
)
from verify.fuzz.shape import TaskShape, task_shape
from verify.logic.properties import (
    Assumption,
    Property,
    parse_assumptions,
    parse_properties,
    property_expressions,
)

__all__ = [
    "ANNOTATION",
    "CONFIDENCE_MODELS",
    "INVALID_KINDS",
    "Sample",
    "TaskShape",
    "confidence",
    "invalid_sample",
    "task_shape",
    "task_traces",
    "traces",
]

ANNOTATION = "_fuzz"
"""The annotation field that names the kind of an invalid sample."""

CONFIDENCE_MODELS: tuple[str, ...] = (
    "jitter",
    "dropout",
    "spike",
    "hover_under",
    "hover_over",
    "oscillate",
    "drift",
)
"""The confidence models of :func:`confidence`; the first is the nominal one."""

_NORMAL = NormalDist()
_BIG_COUNT = 1 << 24


class FuzzError(TaskvetError, ValueError):
    """A fuzzing tool was asked for something it cannot do: a strategy for what it cannot
    draw (bad bounds, an unknown model), a campaign for fewer than one trace or tick, a
    shrink of a trace that does not violate the property."""


# --------------------------------------------------------------------------- constants


def _guard_exprs(spec: Spec) -> list[ex.Expr]:
    """Guards, timer conditions and output expressions: what ``step`` compares."""
    exprs: list[ex.Expr] = [t.when for t in spec.transitions]
    exprs += [t.while_ for t in spec.timers.values()]
    for state in spec.states.values():
        exprs += [v for v in state.outputs.values() if not isinstance(v, Hold | str | float | bool)]
    return exprs


def _property_exprs(spec: Spec) -> list[ex.Expr]:
    try:
        props: list[Property | Assumption] = [*parse_properties(spec), *parse_assumptions(spec)]
    except TaskvetError:
        return []
    return [e for p in props for e in property_expressions(p)]


def _boundaries(spec: Spec) -> tuple[dict[str, tuple[float, ...]], dict[str, tuple[int, ...]]]:
    """Per real input, the doubles at and just below every boundary the spec compares it with;
    per timer, the tick counts at and next to every cut of its comparisons."""
    reals: dict[str, set[float]] = {
        n: set() for n, i in spec.inputs.items() if isinstance(i.domain, RealDomain)
    }
    counts: dict[str, set[int]] = {n: set() for n in spec.timers}
    for e in [*_guard_exprs(spec), *_property_exprs(spec)]:
        for a, op, b in comparisons(e):
            try:
                parts, timers = partition(spec, [ex.Compare((a, b), (op,))])
            except (UnsupportedSpecError, ex.ExprError, ArithmeticError, KeyError, TypeError):
                continue  # an atom the exact partition cannot split (e.g. output vs input)
            for part in parts:
                for cut in part.cuts:
                    reals[part.name] |= {cut, math.nextafter(cut, -math.inf)}
            for tp in timers:
                for n in tp.cuts:
                    counts[tp.name] |= {n - 1, n, n + 1}
    for name, inp in spec.inputs.items():
        d = inp.domain
        if isinstance(d, RealDomain):
            lo, hi = d.min, d.max
            for bound in (lo, hi):
                if math.isfinite(bound):
                    reals[name].add(bound)
            if lo <= 0.0 <= hi:
                reals[name].add(0.0)
            reals[name] = {x for x in reals[name] if lo <= x <= hi and math.isfinite(x)}
    return (
        {n: tuple(sorted(v)) for n, v in reals.items()},
        {n: tuple(sorted(c for c in v if c > 0)) for n, v in counts.items()},
    )


# --------------------------------------------------------------------------- per-spec context


@dataclass(frozen=True, slots=True)
class _Context:
    spec: Spec
    sup: Supervisor
    values: Mapping[str, st.SearchStrategy[Any]]  # a valid value per input
    holds: tuple[int, ...]  # tick counts a generic sample is held for
    kinds: tuple[str, ...]  # the invalid kinds this spec admits
    hold: st.SearchStrategy[int]
    corruption: st.SearchStrategy[Corruption]


def _context(spec: Spec) -> _Context:
    ctx: _Context = per_spec("fuzz context", spec, _make_context)
    return ctx


def _make_context(spec: Spec) -> _Context:
    reals, counts = _boundaries(spec)
    values: dict[str, st.SearchStrategy[Any]] = {}
    for name, inp in spec.inputs.items():
        values[name] = _value_strategy(inp, reals.get(name, ()))
    holds = sorted({1, 2, *(n for v in counts.values() for n in v)})
    kinds = [k for k in INVALID_KINDS if admits(spec, k)]
    ctx = _Context(
        spec=spec,
        sup=compile(spec),
        values=values,
        holds=tuple(holds),
        kinds=tuple(kinds),
        hold=st.sampled_from(holds),
        corruption=st.nothing(),
    )
    return dataclasses.replace(ctx, corruption=_corruption(ctx, ctx.kinds))


def _value_strategy(inp: Input, favoured: Sequence[float]) -> st.SearchStrategy[Any]:
    d = inp.domain
    if isinstance(d, EnumDomain):
        return st.sampled_from(d.values)
    if isinstance(d, BoolDomain):
        return st.booleans()
    assert isinstance(d, RealDomain)
    lo = d.min if math.isfinite(d.min) else None
    hi = d.max if math.isfinite(d.max) else None
    anywhere = st.floats(lo, hi, allow_nan=False, allow_infinity=False)
    if not favoured:
        return anywhere
    return st.one_of(st.sampled_from(tuple(favoured)), anywhere)


def _time(spec: Spec, tick: int, tenths: int = 0) -> float:
    """The time of sample ``tick`` (0-based), ``tenths`` of a period late or early."""
    return float(spec.period * Fraction(10 * (tick + 1) + tenths, 10))


def _check_bounds(min_ticks: int, max_ticks: int) -> None:
    if not 0 <= min_ticks <= max_ticks:
        raise FuzzError(
            f"need 0 <= min_ticks <= max_ticks, got min_ticks={min_ticks}, max_ticks={max_ticks}"
        )


def _rare(one_in: int) -> st.SearchStrategy[bool]:
    """True about once in ``one_in`` draws; shrinks to False."""
    return st.integers(0, one_in - 1).map(lambda k: k == one_in - 1)


_RARE_10 = _rare(10)


# --------------------------------------------------------------------------- invalid samples


def invalid_sample(
    spec: Spec,
    t: float,
    last_t: float | None = None,
    kinds: Sequence[str] | None = None,
) -> st.SearchStrategy[Sample]:
    """One invalid sample at time ``t``, of a kind in ``kinds`` (default: every kind).

    ``last_t`` is the time of the last accepted sample (None before any); ``t_not_increasing``
    needs it and is left out without it, as are kinds the spec cannot have (``out_of_range``
    without a bounded real input, ``unknown_enum`` without an enum input).

    >>> from hypothesis import find, settings
    >>> from automaton import load
    >>> spec = load("specs/pick_and_place.yaml")
    >>> find(invalid_sample(spec, 0.1, kinds=["nan"]), lambda sample: True,
    ...      settings=settings(derandomize=True, database=None))  # doctest: +NORMALIZE_WHITESPACE
    {'t': nan, 'action': 'A01', 'alpha': 0.0, 'at_goal': False, 'user': 'none',
     '_fuzz': 'nan'}
    """
    ctx = _context(spec)
    spec = ctx.spec
    chosen = [k for k in (kinds if kinds is not None else INVALID_KINDS) if k in ctx.kinds]
    unknown = [k for k in (kinds or ()) if k not in INVALID_KINDS]
    if unknown:
        raise FuzzError(f"unknown invalid kind {unknown[0]!r} (kinds: {', '.join(INVALID_KINDS)})")
    if last_t is None:
        chosen = [k for k in chosen if k != "t_not_increasing"]
    if not chosen:
        raise FuzzError("no kind of invalid sample left to draw for this spec")
    return st.builds(
        _apply,
        c=_corruption(ctx, tuple(chosen)),
        values=st.fixed_dictionaries({name: ctx.values[name] for name in spec.inputs}),
        t=st.just(t),
        last_t=st.just(last_t),
        period=st.just(float(spec.period)),
    )


def _corruption(ctx: _Context, kinds: tuple[str, ...]) -> st.SearchStrategy[Corruption]:
    """A corruption of one of ``kinds``, drawn apart from the sample (so it shrinks on its
    own): the kind, then the field, then the value, each towards the first."""
    fields: dict[str, dict[str, list[Corruption]]] = {}
    for k in kinds:
        for c in corruptions(ctx.spec, k):
            fields.setdefault(k, {}).setdefault(c.key, []).append(c)

    @st.composite
    def draw_one(draw: st.DrawFn) -> Corruption:
        by_field = fields[draw(st.sampled_from(kinds))]
        one: Corruption = draw(st.sampled_from(by_field[draw(st.sampled_from(list(by_field)))]))
        return one

    return draw_one()


def _apply(
    c: Corruption, values: dict[str, Any], t: float, last_t: float | None, period: float
) -> Sample:
    """The sample at ``t`` with ``values``, made invalid by ``c`` and annotated with its kind
    (a line that is not a JSON object carries no annotation)."""
    sample = corrupt(c=c, values=values, t=t, last_t=last_t, period=period)
    if isinstance(sample, dict):
        sample[ANNOTATION] = c.kind
    return sample


# --------------------------------------------------------------------------- generic traces


def traces(
    spec: Spec,
    *,
    min_ticks: int = 1,
    max_ticks: int = 50,
    invalid: bool = False,
) -> st.SearchStrategy[list[Sample]]:
    """Traces of ``min_ticks`` to ``max_ticks`` samples for any spec.

    Every sample has ``t`` (one period apart, from one period on) and every input, drawn from
    the input's domain: enums from their values, bools, reals anywhere in their bounds or at
    and just below each boundary of a comparison the spec makes (guards, timer conditions,
    outputs and properties), its bounds and 0. A sample is held for 1 or 2 ticks or as many as
    a timer comparison needs to flip, so timers reach their thresholds. With ``invalid``,
    about one sample in ten is an invalid one (see :func:`invalid_sample`).

    Parameters
    ----------
    spec
        A loaded spec; its inputs, period and compared constants shape the traces.
    min_ticks, max_ticks
        Bounds on the number of samples.
    invalid
        Mix in invalid samples of every kind.

    Returns
    -------
    SearchStrategy[list[Sample]]
        Shrinks to fewer, shorter-held samples with simpler values.

    Examples
    --------
    >>> from hypothesis import find, settings
    >>> from automaton import load
    >>> spec = load("specs/pick_and_place.yaml")
    >>> find(traces(spec, max_ticks=3), lambda trace: len(trace) == 2,
    ...      settings=settings(derandomize=True, database=None))  # doctest: +NORMALIZE_WHITESPACE
    [{'t': 0.1, 'action': 'A01', 'alpha': 0.0, 'at_goal': False, 'user': 'none'},
     {'t': 0.2, 'action': 'A01', 'alpha': 0.0, 'at_goal': False, 'user': 'none'}]
    """
    _check_bounds(min_ticks, max_ticks)
    ctx = _context(spec)
    return _generic(ctx, min_ticks, max_ticks, invalid)


class _Segment(NamedTuple):
    values: dict[str, Any]
    hold: int
    bad: Corruption | None


@st.composite
def _segment(draw: st.DrawFn, ctx: _Context, invalid: bool) -> _Segment:
    values = {name: draw(ctx.values[name]) for name in ctx.spec.inputs}
    hold = draw(ctx.hold)
    bad = draw(ctx.corruption) if invalid and draw(_RARE_10) else None
    return _Segment(values, hold, bad)


@st.composite
def _generic(
    draw: st.DrawFn, ctx: _Context, min_ticks: int, max_ticks: int, invalid: bool
) -> list[Sample]:
    spec = ctx.spec
    period = float(spec.period)
    # A list, so the shrinker deletes whole segments and every later one stays aligned.
    segments = draw(
        st.lists(_segment(ctx, invalid), min_size=min(min_ticks, 1), max_size=max(max_ticks, 1))
    )
    while sum(1 if seg.bad else seg.hold for seg in segments) < min_ticks:
        segments.append(draw(_segment(ctx, invalid)))
    out: list[Sample] = []
    last_t: float | None = None
    for seg in segments:
        if seg.bad is not None:  # one invalid sample
            sample = _apply(
                c=seg.bad, values=seg.values, t=_time(spec, len(out)), last_t=last_t, period=period
            )
            out.append(sample)
            last_t = accepted_t(sample, last_t)
            continue
        for _ in range(seg.hold):
            t = _time(spec, len(out))
            out.append({"t": t, **seg.values})
            last_t = t
    return out[:max_ticks]


# --------------------------------------------------------------------------- confidence


def _bounds(spec: Spec, shape: TaskShape) -> tuple[float, float]:
    d = spec.inputs[shape.confidence].domain
    assert isinstance(d, RealDomain)
    lo = d.min if math.isfinite(d.min) else shape.low - 1.0
    hi = d.max if math.isfinite(d.max) else shape.high + 1.0
    return lo, hi


def _clip(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


class _Model(NamedTuple):
    """A confidence model's parameters for one segment; per-tick draws come separately."""

    name: str
    level: float = 1.0  # the confident level (jitter, dropout, spike down, drift start)
    sigma: float = 0.0
    start: int = 0  # dropout / spike start (clamped into the segment)
    run: int = 1  # dropout / spike length
    up: bool = False  # spike upwards from an uncertain level
    base: float = 0.0  # the uncertain level a spike up starts from
    period: int = 1  # oscillation half-period, ticks
    below: float = 0.0
    above: float = 0.0
    end: float = 0.0  # drift end level


class _Levels(NamedTuple):
    lo: float
    hi: float
    confident: st.SearchStrategy[float]
    drops: st.SearchStrategy[float]
    inside: st.SearchStrategy[float]
    per_tick: dict[tuple[str, bool], st.SearchStrategy[tuple[float, float]]]


def _levels(spec: Spec, shape: TaskShape) -> _Levels:
    lo, hi = _bounds(spec, shape)
    low, high = shape.low, shape.high
    confident = st.one_of(
        st.sampled_from((hi, high)),
        st.floats(high, hi, allow_nan=False, allow_infinity=False),
    ).filter(lambda x: not shape.low_values(x) and not shape.in_band(x))
    drops = st.one_of(
        st.sampled_from((low, math.nextafter(low, -math.inf), lo)),
        st.floats(lo, low, allow_nan=False, allow_infinity=False),
    ).filter(shape.low_values)
    inside: st.SearchStrategy[float]
    if math.nextafter(low, math.inf) < high:
        inside = st.one_of(
            st.sampled_from((math.nextafter(low, math.inf), math.nextafter(high, -math.inf))),
            st.floats(
                min_value=low, max_value=high, exclude_min=True, exclude_max=True, allow_nan=False
            ),
        ).filter(shape.in_band)
    else:  # one threshold, no band between: "uncertain" is just around it
        around = {math.nextafter(low, -math.inf), low, high, math.nextafter(high, math.inf)}
        inside = st.sampled_from(sorted(_clip(x, lo, hi) for x in around))
    return _Levels(lo=lo, hi=hi, confident=confident, drops=drops, inside=inside, per_tick={})


@st.composite
def _model(draw: st.DrawFn, lv: _Levels, shape: TaskShape, name: str) -> _Model:
    high = shape.high
    if name == "jitter":
        return _Model(name, draw(lv.confident), draw(st.sampled_from((0.02, 0.0, 0.05, 0.1))))
    if name == "dropout":
        return _Model(
            name=name,
            level=draw(lv.confident),
            sigma=draw(st.sampled_from((0.0, 0.02))),
            start=draw(st.integers(0, 39)),
            run=draw(st.integers(1, 40)),
        )
    if name == "spike":
        up = draw(st.booleans())
        return _Model(
            name=name,
            level=draw(lv.confident),
            start=draw(st.integers(0, 39)),
            run=draw(st.integers(1, 2)),
            up=up,
            base=draw(lv.inside) if up else 0.0,
        )
    if name == "oscillate":
        below = draw(st.sampled_from((math.nextafter(high, -math.inf), high - 0.01, high - 0.05)))
        above = draw(st.sampled_from((high, math.nextafter(high, math.inf), high + 0.05)))
        return _Model(
            name,
            period=draw(st.integers(1, 4)),
            below=_clip(below, lv.lo, lv.hi),
            above=_clip(above, lv.lo, lv.hi),
        )
    if name == "drift":
        return _Model(
            name, draw(lv.confident), end=draw(st.one_of(lv.drops, lv.inside, lv.confident))
        )
    return _Model(name, draw(lv.confident))  # hover: the confident tick before the band


def _tick_draw(lv: _Levels, m: _Model) -> st.SearchStrategy[tuple[float, float]]:
    """What one tick of a segment draws for model ``m``: a jitter quantile and a level."""
    key = (m.name, m.up)
    got = lv.per_tick.get(key)
    if got is None:
        got = lv.per_tick[key] = _make_tick_draw(lv, m)
    return got


def _make_tick_draw(lv: _Levels, m: _Model) -> st.SearchStrategy[tuple[float, float]]:
    if m.name == "jitter":
        return _QUANTILE.map(lambda d: (d, 0.0))
    if m.name == "dropout":
        return st.tuples(_QUANTILE, lv.drops)
    if m.name == "spike":
        alt = lv.confident if m.up else lv.drops
    elif m.name.startswith("hover"):
        alt = lv.inside
    else:
        return st.just((0.0, 0.0))  # oscillate, drift: nothing per tick
    return alt.map(lambda x: (0.0, x))


def _hover_length(shape: TaskShape, m: _Model) -> int:
    assert shape.tolerance is not None
    return 1 + shape.tolerance - (1 if m.name == "hover_under" else 0)


def _values(lv: _Levels, m: _Model, draws: Sequence[tuple[float, float]]) -> list[float]:
    """The confidence values of a segment, from its model and per-tick draws."""
    n = len(draws)
    if n == 0:
        return []

    def jittered(k: int) -> float:
        d = draws[k][0]
        return _clip(m.level + m.sigma * _NORMAL.inv_cdf(0.5 + d), lv.lo, lv.hi)

    if m.name == "jitter":
        return [jittered(k) for k in range(n)]
    if m.name in ("dropout", "spike"):
        start = min(m.start, n - 1)
        stop = min(n, start + m.run)
        if m.name == "dropout":
            return [draws[k][1] if start <= k < stop else jittered(k) for k in range(n)]
        base = m.base if m.up else m.level
        return [draws[k][1] if start <= k < stop else base for k in range(n)]
    if m.name.startswith("hover"):
        return [m.level, *(draws[k][1] for k in range(1, n))]
    if m.name == "oscillate":
        return [m.above if (k // m.period) % 2 == 0 else m.below for k in range(n)]
    if n == 1:
        return [m.level]
    return [_clip(m.level + (m.end - m.level) * k / (n - 1), lv.lo, lv.hi) for k in range(n)]


def confidence(
    spec: Spec, model: str = "jitter", ticks: int = 20
) -> st.SearchStrategy[list[float]]:
    """Confidence values for ``ticks`` ticks, following one model of :data:`CONFIDENCE_MODELS`.

    With ``low``, ``high`` and ``tolerance`` of :func:`task_shape`:

    ``jitter``
        Gaussian jitter (σ of 0 to 0.1) around a confident level at or above ``high``.
    ``dropout``
        Confident jitter, with a run of ticks at values where the low comparison holds.
    ``spike``
        A one- or two-tick jump: down to a dropout from a confident level, or up to a confident
        value from an uncertain one.
    ``hover_under``, ``hover_over``
        One confident tick outside the band, then ``tolerance - 1`` (under) or ``tolerance``
        (over) ticks just inside the band (the timer condition holds): from outside the band,
        the tolerance guard stays false / becomes true on the last tick. These two have their
        own length and ignore ``ticks``.
    ``oscillate``
        Alternating just below and at or above ``high``, every 1 to 4 ticks.
    ``drift``
        A slow linear drift between two levels across the whole segment.

    Values are finite and inside the confidence input's bounds.

    >>> from hypothesis import find, settings
    >>> from automaton import load
    >>> values = find(confidence(load("specs/pick_and_place.yaml"), "hover_over"),
    ...               lambda values: True, settings=settings(derandomize=True, database=None))
    >>> len(values), values[:2]   # one tick outside the band, then 24 inside it
    (25, [1.0, 0.12500000000000003])
    """
    if model not in CONFIDENCE_MODELS:
        raise FuzzError(
            f"unknown confidence model {model!r} (models: {', '.join(CONFIDENCE_MODELS)})"
        )
    if ticks < 1:
        raise FuzzError(f"ticks must be at least 1, got {ticks}")
    shape = task_shape(spec)
    if model.startswith("hover") and shape.tolerance is None:
        raise FuzzError(
            f"the {model} model needs a timer whose condition reads {shape.confidence} and that "
            "a guard compares with a duration; this spec has none"
        )
    return _confidence(_levels(spec, shape), shape, model, ticks)


@st.composite
def _confidence(
    draw: st.DrawFn, lv: _Levels, shape: TaskShape, name: str, ticks: int
) -> list[float]:
    m = draw(_model(lv, shape, name))
    n = _hover_length(shape, m) if name.startswith("hover") else ticks
    draws = draw(st.lists(_tick_draw(lv, m), min_size=n, max_size=n))
    return _values(lv, m, draws)


# --------------------------------------------------------------------------- task traces

_TEMPI = ((1, 8), (4, 16), (10, 30))
"""Per-user timing: the ticks one action lasts for a fast, a medium and a slow user."""
_EVENTS = ("next", "next", "next", "next", "next", "repeat", "skip", "back")  # 5 in 8 nominal
# Jitter quantiles from a fixed table, smallest first (so shrinking removes jitter): a float
# strategy would take hypothesis's "interesting" constants — the bounds, and literals of
# whatever local modules are loaded — 15% of the time, which makes the jitter depend on what
# else the process has imported.
_QUANTILE = st.sampled_from(tuple(sorted((k / 200 for k in range(-99, 100)), key=abs)))
_TENTHS = st.integers(-4, 4)
_RARE_50 = _rare(50)
_SHOWN = st.integers(0, 19)
_OPERATOR = st.integers(0, 30 * 64 - 1)  # roll (op % 30) and pick (op // 30) at once
_PICK = st.integers(0, 63)
_STEPS = {"next": 1, "repeat": 0, "skip": 2, "back": -1}


def task_traces(
    spec: Spec,
    *,
    min_ticks: int = 1,
    max_ticks: int = 200,
    models: Sequence[str] = CONFIDENCE_MODELS,
    invalid: bool = True,
    jitter: bool = True,
    confusion: bool = True,
) -> st.SearchStrategy[list[Sample]]:
    """Task-like traces: the actions of the task in order, as a perception stream would give.

    A trace is a sequence of phases. Each phase shows one action (the next in task order; or,
    out of order, the same again, one skipped, or the previous one) for a number of ticks set
    by the user's tempo (a fast user takes 1 to 8 ticks an action, a medium one 4 to 16, a
    slow one 10 to 30), with confidence values from one of ``models`` (see
    :func:`confidence`). Per tick:

    * with ``confusion``, the action is sometimes misclassified (about 3 ticks in 20): a
      neighbour in task order most often, else any action;
    * flags (``at_goal``) are true from a per-user delay into each phase;
    * the operator input is its default, except in the attention states (``ERR``, ``UI``),
      where the operator answers (2 ticks in 3) with one of the values those states' guards
      compare with, and rarely elsewhere (a press at the wrong time). The supervisor runs
      alongside, so answers land in the states that wait for them;
    * with ``jitter``, ``t`` is up to 0.4 periods early or late (still increasing);
    * with ``invalid``, about one sample in 50 is an invalid one (see :func:`invalid_sample`),
      ``t`` not increasing included.

    Inputs the shape does not cover are drawn as in :func:`traces`, once per phase. Every
    choice is drawn before the trace is put together and none depends on the supervisor's
    state, so hypothesis deletes whole phases and ticks when it shrinks.

    Parameters
    ----------
    spec
        A task spec; see :func:`task_shape` for what it needs.
    min_ticks, max_ticks
        Bounds on the number of samples.
    models
        The confidence models to draw phases from; the first is the one shrinking goes to.
    invalid, jitter, confusion
        Turn invalid samples, timing jitter and misclassified actions on or off.

    Returns
    -------
    SearchStrategy[list[Sample]]
        Shrinks to fewer, shorter, nominal phases.

    Examples
    --------
    >>> from hypothesis import find, settings
    >>> from automaton import load
    >>> spec = load("specs/pick_and_place.yaml")
    >>> trace = find(task_traces(spec), lambda trace: trace[-1]["action"] == "A04",
    ...              settings=settings(derandomize=True, database=None))
    >>> trace[0]["action"], len(trace) <= 4   # from the first action, shrunk to a few ticks
    ('A01', True)
    """
    _check_bounds(min_ticks, max_ticks)
    shape = task_shape(spec)
    models = tuple(models)
    bad = [m for m in models if m not in CONFIDENCE_MODELS]
    if bad or not models:
        raise FuzzError(
            f"unknown confidence model {bad[0]!r}" if bad else "models must not be empty"
        )
    if shape.tolerance is None:
        models = tuple(m for m in models if not m.startswith("hover")) or ("jitter",)
    ctx = _context(spec)
    options = _TaskOptions(models, invalid, jitter, confusion)
    return _task(
        ctx=ctx,
        shape=shape,
        lv=_levels(spec, shape),
        min_ticks=min_ticks,
        max_ticks=max_ticks,
        o=options,
    )


class _TaskOptions(NamedTuple):
    models: tuple[str, ...]
    invalid: bool
    jitter: bool
    confusion: bool


class _Tick(NamedTuple):
    """One tick's draws: confidence, timing, corruption, confusion and operator."""

    confidence: tuple[float, float]
    tenths: int
    bad: Corruption | None
    shown: int  # 0..16: the right action; 17: the next; 18: the previous; 19: ``other``
    other: int
    roll: int  # the operator: answers when >= 10 in an attention state; 29: a stray press
    pick: int


class _PhaseDraw(NamedTuple):
    event: str
    model: _Model
    held: dict[str, Any]
    ticks: list[_Tick]


@st.composite
def _tick(draw: st.DrawFn, ctx: _Context, lv: _Levels, m: _Model, o: _TaskOptions) -> _Tick:
    conf = draw(_tick_draw(lv, m))
    tenths = draw(_TENTHS) if o.jitter else 0
    bad = draw(ctx.corruption) if o.invalid and draw(_RARE_50) else None
    shown = draw(_SHOWN) if o.confusion else 0
    other = draw(_PICK) if shown == 19 else 0
    op = draw(_OPERATOR)
    return _Tick(
        confidence=conf,
        tenths=tenths,
        bad=bad,
        shown=shown,
        other=other,
        roll=op % 30,
        pick=op // 30,
    )


@st.composite
def _phase(
    draw: st.DrawFn,
    ctx: _Context,
    shape: TaskShape,
    lv: _Levels,
    tempo: tuple[int, int],
    others: tuple[str, ...],
    o: _TaskOptions,
) -> _PhaseDraw:
    event = draw(st.sampled_from(_EVENTS))
    m = draw(_model(lv, shape, draw(st.sampled_from(o.models))))
    held = {name: draw(ctx.values[name]) for name in others}
    if m.name.startswith("hover"):
        n = _hover_length(shape, m)
        ticks = draw(st.lists(_tick(ctx, lv, m, o), min_size=n, max_size=n))
    else:
        # min_size 1 whatever the tempo, so the list shrinks alike for every user; a slow
        # user's short phase is padded to the tempo's minimum by holding its last reading.
        low, high = tempo
        ticks = draw(st.lists(_tick(ctx, lv, m, o), min_size=1, max_size=high))
        ticks += [ticks[-1]._replace(bad=None)] * (low - len(ticks))
    return _PhaseDraw(event, m, held, ticks)


@st.composite
def _task(
    draw: st.DrawFn,
    ctx: _Context,
    shape: TaskShape,
    lv: _Levels,
    min_ticks: int,
    max_ticks: int,
    o: _TaskOptions,
) -> list[Sample]:
    spec = ctx.spec
    tempo = draw(st.sampled_from(_TEMPI))
    delay = draw(st.integers(0, 10))  # ticks into a phase before a flag rises
    covered = {shape.confidence, *shape.flags, shape.action, shape.operator}
    others = tuple(name for name in spec.inputs if name not in covered)
    phase = _phase(ctx=ctx, shape=shape, lv=lv, tempo=tempo, others=others, o=o)
    # A list, so the shrinker deletes whole phases (and ticks) and the rest stays aligned.
    phases = draw(st.lists(phase, min_size=min(min_ticks, 1), max_size=max(max_ticks, 1)))
    while sum(len(p.ticks) for p in phases) < min_ticks:
        phases.append(draw(phase))
    return _assemble(ctx=ctx, shape=shape, lv=lv, phases=phases, n=max_ticks, delay=delay)


def _assemble(
    ctx: _Context,
    shape: TaskShape,
    lv: _Levels,
    phases: Sequence[_PhaseDraw],
    n: int,
    delay: int,
) -> list[Sample]:
    """The trace from its draws; the supervisor runs alongside for the operator's answers."""
    spec, sup = ctx.spec, ctx.sup
    period = float(spec.period)
    actions = shape.actions or ("",)
    state = sup.initial()
    out: list[Sample] = []
    last_t: float | None = None
    index = 0
    for p, phase in enumerate(phases):
        if p > 0:
            index = min(max(index + _STEPS[phase.event], 0), len(actions) - 1)
        values = _values(lv, phase.model, [tk.confidence for tk in phase.ticks])
        for k, (tk, alpha) in enumerate(zip(phase.ticks, values, strict=True)):
            if len(out) >= n:
                return out
            t = _time(spec, len(out), tk.tenths)
            sample_values: dict[str, Any] = {}
            for name in spec.inputs:
                if name == shape.confidence:
                    sample_values[name] = alpha
                elif name == shape.action:
                    sample_values[name] = _shown(actions, index, tk)
                elif name in shape.flags:
                    sample_values[name] = k >= delay
                elif name == shape.operator:
                    sample_values[name] = _answer(shape, sup.state_names[state.state], spec, tk)
                else:
                    sample_values[name] = phase.held[name]
            if tk.bad is not None:
                sample = _apply(c=tk.bad, values=sample_values, t=t, last_t=last_t, period=period)
            else:
                sample = {"t": t, **sample_values}
            out.append(sample)
            last_t = accepted_t(sample, last_t)
            state, _ = sup.step(state, sample)
    return out


def _shown(actions: tuple[str, ...], index: int, tk: _Tick) -> str:
    """The action perception reports: right most of the time, else a confusion."""
    if tk.shown < 17:
        return actions[index]
    if tk.shown == 17:
        return actions[min(index + 1, len(actions) - 1)]
    if tk.shown == 18:
        return actions[max(index - 1, 0)]
    return actions[tk.other % len(actions)]


def _answer(shape: TaskShape, state: str, spec: Spec, tk: _Tick) -> str:
    """The operator's input: an answer in the states that wait for one, else the default."""
    assert shape.operator is not None and shape.operator_default is not None
    answers = shape.answers.get(state)
    if answers is not None:
        if tk.roll >= 10 and answers:
            return answers[tk.pick % len(answers)]
        return shape.operator_default
    if tk.roll == 29:  # a press at the wrong time
        domain = spec.inputs[shape.operator].domain
        assert isinstance(domain, EnumDomain)
        return domain.values[tk.pick % len(domain.values)]
    return shape.operator_default
