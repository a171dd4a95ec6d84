"""Synthetic traces for fuzz campaigns: many at once, deterministic by seed.

A trace is a run of *segments* (a few ticks to a few seconds). In each segment every input
follows a model drawn for it, from what the spec itself compares against (the abstraction's
regions and timer thresholds), so the same generator serves any spec:

* an enum input progresses through its values in order (a task's actions), stays, or jumps
  (a misclassified or out-of-order action); an input with a default mostly keeps it and
  sometimes takes another value (a command);
* a real input (a confidence) sits high, in a band between two thresholds, below the lowest
  one (a dropout), exactly on a threshold, one double either side of it, drifts from one level
  to another, oscillates across a threshold, or spikes; Gaussian jitter is added per trace;
* a bool input holds a value per segment, with a per-trace rate;
* segment lengths are geometric, or one tick either side of a timer's threshold (hovering for
  just under and just over a tolerance time);
* a few traces carry invalid samples of every kind the supervisor recognises
  (:data:`INVALID_KINDS`, made by :mod:`verify.fuzz.invalid`, as the strategies make them).

:func:`generate` draws a batch: a key per trace, from which every random number of the trace
follows (:mod:`verify.fuzz.tracekernel`). The fuzzer's tables read only the samples' classes,
which a compiled loop draws for the whole batch in one pass without making the values
(:meth:`Batch.classes`); the values themselves (floats, enum indices, kinds of invalid
sample, times) are made in numpy for the traces that are cross-checked, shrunk or kept
(:meth:`Batch.values`), and for every trace where numba is not installed. :func:`samples`
renders one trace as the samples ``step`` and trace files take.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from automaton import Spec
from automaton.analysis import strides
from automaton.model import BoolDomain, EnumDomain, RealDomain
from verify.check.abstraction import Abstraction
from verify.fuzz import tracekernel as tk
from verify.fuzz.invalid import FALLBACK, Corruption, accepted_t, corrupt, corruptions
from verify.fuzz.invalid import INVALID_KINDS as _FUZZ_KINDS
from verify.fuzz.tracekernel import (
    BAND,
    DRIFT,
    EXACT,
    HIGH,
    LOW,
    NEAR,
    OSCILLATE,
    SPIKE,
    UNIFORM,
)

REAL_MODELS = ("high", "band", "low", "exact", "near", "drift", "oscillate", "spike", "uniform")
"""The real-input models, per segment, in the order of their codes."""

# Invalid-sample kinds (0: a valid sample).
INVALID_KINDS = ("valid", *_FUZZ_KINDS)
"""The kinds of :data:`verify.fuzz.invalid.INVALID_KINDS`, after ``valid`` (index 0)."""


class Plan(NamedTuple):
    """What the generator needs from a spec, read once."""

    names: tuple[str, ...]
    kinds: tuple[str, ...]  # "real", "enum", "bool" per input
    cuts: tuple[np.ndarray, ...]  # real: the region boundaries (first double of each region)
    bounds: tuple[tuple[float, float], ...]
    sizes: tuple[int, ...]  # enum: number of values
    defaults: tuple[int, ...]  # enum: index of the default, -1 if none
    durations: np.ndarray  # timer thresholds in ticks (for segment lengths)
    period: float
    corruptions: tuple[tuple[Corruption, ...], ...]  # per index into INVALID_KINDS
    parts: tuple[tuple[int, np.ndarray, int], ...]  # the tables' classes: size, cuts, stride
    width: int  # classes of the tables, the invalid one last
    loop: tuple[Any, ...] = ()  # the plan as the compiled loop reads it


def plan(spec: Spec, a: Abstraction) -> Plan:
    names, kinds, cuts, bounds, sizes, defaults = [], [], [], [], [], []
    parts = {p.name: p for p in a.inputs}
    for name, inp in spec.inputs.items():
        d = inp.domain
        names.append(name)
        if isinstance(d, RealDomain):
            kinds.append("real")
            lo = d.min if math.isfinite(d.min) else -1e6
            hi = d.max if math.isfinite(d.max) else 1e6
            cuts.append(np.array([c for c in parts[name].cuts if lo < c <= hi], dtype=float))
            bounds.append((lo, hi))
            sizes.append(0)
            defaults.append(-1)
        elif isinstance(d, EnumDomain):
            kinds.append("enum")
            cuts.append(np.zeros(0))
            bounds.append((0.0, 0.0))
            sizes.append(len(d.values))
            defaults.append(d.values.index(inp.default) if inp.default is not None else -1)
        else:
            assert isinstance(d, BoolDomain)
            kinds.append("bool")
            cuts.append(np.zeros(0))
            bounds.append((0.0, 0.0))
            sizes.append(2)
            defaults.append(-1)
    durations = sorted({c for t in a.timers for c in t.cuts if c > 1})
    class_strides = dict(
        zip((p.name for p in a.inputs), strides([p.size for p in a.inputs]), strict=True)
    )
    made = Plan(
        names=tuple(names),
        kinds=tuple(kinds),
        cuts=tuple(cuts),
        bounds=tuple(bounds),
        sizes=tuple(sizes),
        defaults=tuple(defaults),
        durations=np.array(durations, dtype=np.int64),
        period=float(spec.period),
        corruptions=((), *(corruptions(spec, kind) for kind in INVALID_KINDS[1:])),
        parts=tuple(
            (parts[n].size, np.asarray(parts[n].cuts, dtype=float), class_strides[n])
            for n in names
        ),
        width=len(a.representatives) + 1,
    )
    return made._replace(loop=_loop_config(made))


def _kind_code(p: Plan, k: int) -> int:
    if p.kinds[k] == "real":
        return tk.REAL
    if p.kinds[k] == "bool":
        return tk.BOOL
    return tk.COMMAND if p.defaults[k] >= 0 else tk.TASK


def _loop_config(p: Plan) -> tuple[Any, ...]:
    """The plan as the compiled loop reads it (see :func:`verify.fuzz.tracekernel.classes`)."""
    n_in = len(p.names)
    rows = []
    icfg = np.zeros((n_in, 8), dtype=np.int64)
    for k in range(n_in):
        part_size, part_cuts, stride = p.parts[k]
        lo, hi = p.bounds[k]
        cuts = p.cuts[k]
        edges = np.concatenate([[lo], cuts, [hi]]) if p.kinds[k] == "real" else np.zeros(0)
        near = [np.nextafter(cuts, -np.inf), np.nextafter(cuts, np.inf)]
        icfg[k] = (_kind_code(p, k), p.sizes[k], p.defaults[k], max(edges.size - 1, 0),
                   cuts.size, part_cuts.size, part_size, stride)  # fmt: skip
        rows.append(np.concatenate([[lo, hi], edges, cuts, *near, part_cuts]))
    fcfg = np.zeros((n_in, max((r.size for r in rows), default=0)))
    for k, r in enumerate(rows):
        fcfg[k, : r.size] = r
    return icfg, fcfg, p.durations


class Values(NamedTuple):
    """Some traces of a batch as arrays ``(rows, T)``: enum value indices, bools and floats
    per input; ``invalid`` the kind (index into :data:`INVALID_KINDS`) of each invalid
    sample, 0 elsewhere; ``t`` each sample's time."""

    arrays: dict[str, np.ndarray]
    invalid: np.ndarray
    t: np.ndarray


class Batch:
    """``n`` traces of ``length`` ticks, each a function of its key: :meth:`classes` gives
    every sample's class for the tables (compiled, where numba is), :meth:`values` the
    samples' values of chosen traces; ``arrays``, ``invalid`` and ``t`` are those of every
    trace, made when first asked for (and then what :func:`samples` reads)."""

    __slots__ = ("_all", "keys", "length", "plan")

    def __init__(self, p: Plan, keys: np.ndarray, length: int) -> None:
        self.plan = p
        self.keys = keys
        self.length = length
        self._all: Values | None = None

    def values(self, rows: Sequence[int] | np.ndarray) -> Values:
        """The values of traces ``rows`` (numpy; from the full arrays once they exist)."""
        idx = np.asarray(rows, dtype=np.intp)
        if self._all is not None:
            a = self._all
            return Values({k: v[idx] for k, v in a.arrays.items()}, a.invalid[idx], a.t[idx])
        return _values(self.plan, self.keys[idx], self.length)

    def _every(self) -> Values:
        if self._all is None:
            self._all = _values(self.plan, self.keys, self.length)
        return self._all

    @property
    def arrays(self) -> dict[str, np.ndarray]:
        return self._every().arrays

    @property
    def invalid(self) -> np.ndarray:
        return self._every().invalid

    @property
    def t(self) -> np.ndarray:
        return self._every().t

    def classes(self) -> np.ndarray:
        """Every sample's class for the fuzzer's tables, ``(n, T)`` int32 (their partition of
        the inputs in mixed radix; ``width - 1`` for an invalid sample), drawn by the compiled
        loop without making the values: what
        :meth:`verify.fuzz.product.Product.classes` gives for :meth:`values` of every row."""
        p = self.plan
        shape = np.array([self.length, _n_seg(self.length), p.width - 1], dtype=np.int64)
        return tk.classes(self.keys, shape, p.loop)


def trace_keys(seed: Sequence[int], n: int) -> np.ndarray:
    """The keys of ``n`` traces drawn from ``seed`` (a sequence of non-negative ints)."""
    digest = hashlib.blake2b(",".join(str(int(s)) for s in seed).encode(), digest_size=8)
    base = np.uint64(int.from_bytes(digest.digest(), "little"))
    keys: np.ndarray = tk.mix(base + tk.GAMMA * np.arange(1, n + 1, dtype=np.uint64))
    return keys


def generate(spec: Spec, p: Plan, n: int, length: int, seed: Sequence[int]) -> Batch:
    """``n`` traces of ``length`` ticks from ``seed`` (a sequence of non-negative ints)."""
    return Batch(p, trace_keys(seed, n), length)


def _n_seg(length: int) -> int:
    return length // 5 + 8  # enough for the mean length of 8; the last one is open-ended


class _Draws:
    """The random numbers of some traces (numpy): per trace, per segment, per tick."""

    def __init__(self, keys: np.ndarray, n_inputs: int, n_seg: int, length: int) -> None:
        self.keys = keys[:, None]
        self.common = n_inputs
        self.seg = np.arange(n_seg, dtype=np.uint64) * np.uint64(tk.SEGMENT_FIELDS * (n_inputs + 1))
        self.tick = np.arange(length, dtype=np.uint64) * np.uint64(tk.TICK_FIELDS * (n_inputs + 1))

    def _at(self, kind: int, index: Any) -> Any:
        return tk.mix(self.keys + tk.GAMMA * (tk.draw_index(kind, index) + np.uint64(1)))

    def trace(self, slot: int, field: int) -> Any:
        return self._at(tk.TRACE, np.array([slot * tk.TRACE_FIELDS + field]))

    def segment(self, slot: int, field: int) -> Any:
        return self._at(tk.SEGMENT, self.seg + np.uint64(slot * tk.SEGMENT_FIELDS + field))

    def ticks(self, slot: int, field: int) -> Any:
        return self._at(tk.TICK, self.tick + np.uint64(slot * tk.TICK_FIELDS + field))


class _Layout(NamedTuple):
    """Where each tick lies: its segment, as a flat index into ``(m, n_seg)`` arrays; each
    tick's position in its segment; each segment's drawn length."""

    flat: np.ndarray
    pos: np.ndarray
    lengths: np.ndarray


def _segments(p: Plan, rnd: _Draws, m: int, length: int) -> _Layout:
    n_seg = rnd.seg.size
    c = rnd.common
    lengths = 1 + np.searchsorted(tk.GEOMETRIC_CDF, tk.unit(rnd.segment(c, 0)), side="right")
    if p.durations.size:
        hover = tk.unit(rnd.segment(c, 1)) < 0.2
        around = (
            p.durations[tk.below(rnd.segment(c, 2), p.durations.size)]
            + tk.below(rnd.segment(c, 3), 3)
            - 1
        )
        lengths = np.where(hover, np.maximum(around, 1), lengths)
    ends = np.cumsum(lengths, axis=1)
    starts = ends - lengths
    ticks = np.arange(length)
    seg = np.zeros((m, length), dtype=np.int64)
    for s in range(1, n_seg):  # the number of segment ends at or before each tick
        hit = ends[:, s - 1 : s] <= ticks[None, :]
        if not hit.any():
            break
        seg += hit
    pos = ticks[None, :] - np.take_along_axis(starts, seg, axis=1)
    flat = seg + (np.arange(m) * n_seg)[:, None]
    return _Layout(flat, pos, lengths.reshape(-1))


def _real(p: Plan, k: int, rnd: _Draws, lay: _Layout) -> np.ndarray:
    lo, hi = p.bounds[k]
    cuts = p.cuts[k]
    edges = np.concatenate([[lo], cuts, [hi]])  # region r spans edges[r] .. edges[r + 1]
    n_reg = edges.size - 1
    events = tk.EVENT_RATES[tk.below(rnd.trace(k, 0), 5)]
    sigma = tk.SIGMAS[tk.below(rnd.trace(k, 1), 5)] * (hi - lo)
    model = np.searchsorted(tk.REAL_CDF, tk.unit(rnd.segment(k, 1)), side="right")
    model = np.where(tk.unit(rnd.segment(k, 0)) < events, model, HIGH)
    top = n_reg - 1
    region = tk.below(rnd.segment(k, 2), n_reg)
    region = np.where(model == HIGH, top, region)
    region = np.where(model == LOW, 0, region)
    band = 1 + tk.below(rnd.segment(k, 4), max(n_reg - 2, 1))
    region = np.where(model == BAND, np.minimum(band, top), region)
    e0 = edges[region]
    level = e0 + tk.unit(rnd.segment(k, 3)) * (edges[region + 1] - e0)
    across = level
    if cuts.size:
        c = tk.below(rnd.segment(k, 5), cuts.size)
        level = np.where(model == EXACT, cuts[c], level)
        side = tk.unit(rnd.segment(k, 6)) < 0.5
        near = np.where(side, np.nextafter(cuts, -np.inf)[c], np.nextafter(cuts, np.inf)[c])
        level = np.where(model == NEAR, near, level)
        across = cuts[tk.below(rnd.segment(k, 9), cuts.size)]
    level = np.where(model == UNIFORM, lo + tk.unit(rnd.segment(k, 7)) * (hi - lo), level)
    target = lo + tk.unit(rnd.segment(k, 8)) * (hi - lo)
    still = (model == EXACT) | (model == NEAR)
    seg_sigma = np.where(still, 0.0, sigma * np.ones(model.shape))
    flat = lay.flat
    m = model.reshape(-1)[flat]
    base = level.reshape(-1)[flat]
    x = base + tk.normal(rnd.ticks(k, 0)) * seg_sigma.reshape(-1)[flat]
    x = np.where(seg_sigma.reshape(-1)[flat] != 0.0, x, base)
    ramp = base + (target.reshape(-1)[flat] - base) * (lay.pos / np.maximum(lay.lengths[flat], 1))
    x = np.where(m == DRIFT, ramp, x)
    if cuts.size:
        half = tk.OSCILLATION * (hi - lo)
        swing = across.reshape(-1)[flat] + np.where(lay.pos % 2 == 0, -half, half)
        x = np.where(m == OSCILLATE, swing, x)
    else:
        x = np.where(m == OSCILLATE, base, x)
    u = tk.unit(rnd.ticks(k, 1))
    spike = np.where(u < tk.SPIKE_RATE, lo + (u / tk.SPIKE_RATE) * (hi - lo), base)
    x = np.where(m == SPIKE, spike, x)
    out: np.ndarray = np.minimum(np.maximum(x, lo), hi)
    return out


def _enum(p: Plan, k: int, rnd: _Draws, lay: _Layout) -> np.ndarray:
    size, default = p.sizes[k], p.defaults[k]
    if default >= 0:  # a command: mostly the default, sometimes another value
        rate = tk.COMMAND_RATES[tk.below(rnd.trace(k, 0), 4)]
        other = tk.below(rnd.segment(k, 1), size)
        value = np.where(tk.unit(rnd.segment(k, 0)) < rate, other, default)
        commands: np.ndarray = value.reshape(-1)[lay.flat].astype(np.int16)
        return commands
    # A task's progression: on to the next value, stay, or jump (confusion, out of order).
    move = np.searchsorted(tk.MOVE_CDF, tk.unit(rnd.segment(k, 0)), side="right")
    start = np.where(tk.unit(rnd.trace(k, 0)) < 0.7, 0, tk.below(rnd.trace(k, 1), size))
    progress = (start + np.cumsum(move == 0, axis=1)) % size
    value = np.where(move == 2, tk.below(rnd.segment(k, 1), size), progress)
    out = value.reshape(-1)[lay.flat]
    # Single ticks misread: one uniform draw gives both whether and what.
    rate = tk.MISREAD_RATES[tk.below(rnd.trace(k, 2), 3)]
    u = tk.unit(rnd.ticks(k, 0))
    other = np.minimum((u / np.maximum(rate, 1e-9) * size).astype(np.int64), size - 1)
    actions: np.ndarray = np.where(u < rate, other, out).astype(np.int16)
    return actions


def _values(p: Plan, keys: np.ndarray, length: int) -> Values:
    """The traces with ``keys``, in numpy: the same draws as the compiled loop."""
    m = keys.size
    rnd = _Draws(keys, len(p.names), _n_seg(length), length)
    lay = _segments(p, rnd, m, length)
    arrays: dict[str, np.ndarray] = {}
    for k, name in enumerate(p.names):
        kind = p.kinds[k]
        if kind == "real":
            arrays[name] = _real(p=p, k=k, rnd=rnd, lay=lay)
        elif kind == "enum":
            arrays[name] = _enum(p=p, k=k, rnd=rnd, lay=lay)
        else:
            rate = tk.BOOL_RATES[tk.below(rnd.trace(k, 0), 3)]
            arrays[name] = (tk.unit(rnd.segment(k, 0)) < rate).reshape(-1)[lay.flat]
    c = rnd.common
    rate = tk.INVALID_RATES[tk.below(rnd.trace(c, 0), 5)]
    u = tk.unit(rnd.ticks(c, 0))
    kinds = len(INVALID_KINDS) - 1
    invalid = np.where(
        u < rate,
        1 + np.minimum((u / np.maximum(rate, 1e-9) * kinds).astype(np.int64), kinds - 1),
        0,
    ).astype(np.int8)
    jitter = tk.T_JITTER[tk.below(rnd.trace(c, 1), 3)] * (tk.unit(rnd.ticks(c, 1)) - 0.5)
    t = (np.arange(1, length + 1)[None, :] + jitter) * p.period
    return Values(arrays, invalid, t)


def samples(spec: Spec, p: Plan, batch: Batch, row: int, ticks: int | None = None) -> list[Any]:
    """Trace ``row`` of ``batch`` as samples (dicts, or :class:`~automaton.BadLine`)."""
    out: list[Any] = []
    length = batch.length if ticks is None else ticks
    got = batch.values([row])
    values = {n: got.arrays[n][0, :length].tolist() for n in p.names}
    enums = {
        n: spec.inputs[n].domain.values  # type: ignore[union-attr]
        for n, kind in zip(p.names, p.kinds, strict=True)
        if kind == "enum"
    }
    times = got.t[0, :length].tolist()
    kinds = got.invalid[0, :length].tolist()
    last_t: float | None = None
    for j in range(length):
        sample: Any = {"t": round(times[j], 9)}
        for name, kind in zip(p.names, p.kinds, strict=True):
            v = values[name][j]
            sample[name] = enums[name][v] if kind == "enum" else v
        if kinds[j]:
            sample = _spoil(p=p, sample=sample, kind=kinds[j], last_t=last_t, at=row + j)
        last_t = accepted_t(sample, last_t)
        out.append(sample)
    return out


def _spoil(p: Plan, sample: dict[str, Any], kind: int, last_t: float | None, at: int) -> Any:
    """``sample`` made invalid in the way ``kind`` names: the corruption at position ``at``
    (modulo their number) of those the spec admits, else the one fallback."""
    options = p.corruptions[kind]
    c = options[at % len(options)] if options else FALLBACK
    values = {k: v for k, v in sample.items() if k != "t"}
    return corrupt(c=c, values=values, t=sample["t"], last_t=last_t, period=p.period)
