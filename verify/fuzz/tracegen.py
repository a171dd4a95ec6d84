"""Synthetic traces for fuzz campaigns: many at once, with numpy, deterministic by seed.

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

:func:`generate` draws a batch; :func:`samples` renders one trace as the samples ``step`` and
trace files take.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from automaton import Spec
from automaton.model import BoolDomain, EnumDomain, RealDomain
from verify.check.abstraction import Abstraction
from verify.fuzz.invalid import FALLBACK, Corruption, accepted_t, corrupt, corruptions
from verify.fuzz.invalid import INVALID_KINDS as _FUZZ_KINDS

# Real-input models, per segment.
HIGH, BAND, LOW, EXACT, NEAR, DRIFT, OSCILLATE, SPIKE, UNIFORM = range(9)
REAL_MODELS = ("high", "band", "low", "exact", "near", "drift", "oscillate", "spike", "uniform")
_REAL_WEIGHTS = np.array([0.30, 0.16, 0.07, 0.07, 0.08, 0.09, 0.07, 0.07, 0.09])

# Invalid-sample kinds (0: a valid sample).
INVALID_KINDS = ("valid", *_FUZZ_KINDS)
"""The kinds of :data:`verify.fuzz.invalid.INVALID_KINDS`, after ``valid`` (index 0)."""


class Batch:
    """Traces as arrays ``(n, T)``: enum value indices, bools, floats; ``invalid`` holds the
    kind (index into :data:`INVALID_KINDS`) of each invalid sample, 0 elsewhere. The times
    ``t`` (which no table reads) are drawn when first asked for, from the generator's state
    where the other draws ended."""

    __slots__ = ("_t", "_tail", "arrays", "invalid")

    def __init__(
        self, arrays: dict[str, np.ndarray], invalid: np.ndarray, tail: tuple[Any, float]
    ) -> None:
        self.arrays = arrays
        self.invalid = invalid
        self._tail = tail  # (the bit generator's state, the period)
        self._t: np.ndarray | None = None

    @property
    def t(self) -> np.ndarray:
        """Each sample's time ``(n, T)``: the tick's nominal time, jittered in some traces."""
        if self._t is None:
            state, period = self._tail
            rng = np.random.default_rng()
            rng.bit_generator.state = state
            n, length = self.invalid.shape
            jitter = rng.choice([0.0, 0.0, 0.2], size=(n, 1)) * (
                rng.random((n, length), dtype=np.float32) - 0.5
            )
            self._t = (np.arange(1, length + 1)[None, :] + jitter) * period
        return self._t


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
    return Plan(
        names=tuple(names),
        kinds=tuple(kinds),
        cuts=tuple(cuts),
        bounds=tuple(bounds),
        sizes=tuple(sizes),
        defaults=tuple(defaults),
        durations=np.array(durations, dtype=np.int64),
        period=float(spec.period),
        corruptions=((), *(corruptions(spec, kind) for kind in INVALID_KINDS[1:])),
    )


class _Layout(NamedTuple):
    """Where each tick lies: its segment, as a flat index into ``(n, n_seg)`` arrays; and
    each segment's first tick and length."""

    flat: np.ndarray
    starts: np.ndarray
    lengths: np.ndarray
    n_seg: int


def _pick(rng: np.random.Generator, weights: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Indices drawn with ``weights`` (faster than ``Generator.choice`` with ``p``)."""
    cdf = np.cumsum(weights / weights.sum())[:-1].astype(np.float32)
    return np.searchsorted(cdf, rng.random(shape, dtype=np.float32), side="right")


def _segments(p: Plan, rng: np.random.Generator, n: int, length: int) -> _Layout:
    n_seg = length // 5 + 8  # enough for the mean length of 8; the last one is open-ended
    lengths = rng.geometric(1 / 8, size=(n, n_seg))
    if p.durations.size:
        hover = rng.random((n, n_seg)) < 0.2
        around = rng.choice(p.durations, size=(n, n_seg)) + rng.integers(-1, 2, size=(n, n_seg))
        lengths = np.where(hover, np.maximum(around, 1), lengths)
    ends = np.cumsum(lengths, axis=1)
    starts = (ends - lengths).reshape(-1)
    flat_ends = ends + (np.arange(n) * (length + 1))[:, None]
    marks = (
        np.bincount(flat_ends[ends < length], minlength=n * (length + 1))
        .astype(np.int32)
        .reshape(n, length + 1)[:, :length]
    )
    flat = np.cumsum(marks, axis=1, dtype=np.int32)
    np.minimum(flat, n_seg - 1, out=flat)
    flat += (np.arange(n, dtype=np.int32) * n_seg)[:, None]
    return _Layout(flat, starts, lengths.reshape(-1), n_seg)


def _real(p: Plan, k: int, rng: np.random.Generator, lay: _Layout, n: int) -> np.ndarray:
    lo, hi = p.bounds[k]
    cuts = p.cuts[k]
    edges = np.concatenate([[lo], cuts, [hi]])  # region r spans edges[r] .. edges[r + 1]
    n_reg = edges.size - 1
    shape = (n, lay.n_seg)
    # Per trace, how often a segment leaves the nominal (confident) model.
    events = rng.choice([0.0, 0.03, 0.1, 0.3, 0.7], size=(n, 1))
    model = _pick(rng, _REAL_WEIGHTS, shape)
    model = np.where(rng.random(shape) < events, model, HIGH)
    top = n_reg - 1
    region = rng.integers(0, n_reg, size=shape)
    region = np.where(model == HIGH, top, region)
    region = np.where(model == LOW, 0, region)
    band = rng.integers(1, max(n_reg - 1, 2), size=shape)
    region = np.where(model == BAND, np.minimum(band, top), region)
    level = edges[region] + rng.random(shape) * (edges[region + 1] - edges[region])
    if cuts.size:
        cut = cuts[rng.integers(0, cuts.size, size=shape)]
        level = np.where(model == EXACT, cut, level)
        side = np.where(rng.random(shape) < 0.5, -np.inf, np.inf)
        level = np.where(model == NEAR, np.nextafter(cut, side), level)
    level = np.where(model == UNIFORM, lo + rng.random(shape) * (hi - lo), level)
    # Jitter per segment (none on exact or near-threshold levels), then per tick below.
    sigma = rng.choice([0.0, 0.0, 0.01, 0.03, 0.06], size=(n, 1)) * (hi - lo)
    seg_sigma = np.where((model == EXACT) | (model == NEAR), 0.0, sigma * np.ones(shape))
    flat = lay.flat
    x = level.reshape(-1)[flat]
    noise = rng.standard_normal(x.shape, dtype=np.float32)
    x += noise * seg_sigma.reshape(-1)[flat]
    # Drifts, oscillations and spikes: the few ticks in such segments.
    moving = (model == DRIFT) | (model == OSCILLATE) | (model == SPIKE)
    ticks = np.flatnonzero(moving.reshape(-1)[flat])
    if ticks.size:
        seg = flat.reshape(-1)[ticks]
        m = model.reshape(-1)[seg]
        pos = ticks % flat.shape[1] - lay.starts[seg]
        base = level.reshape(-1)[seg]
        target = lo + rng.random(seg.size) * (hi - lo)
        ramp = base + (target - base) * (pos / np.maximum(lay.lengths[seg], 1))
        value = np.where(m == DRIFT, ramp, base)
        if cuts.size:
            across = cuts[rng.integers(0, cuts.size, size=shape)].reshape(-1)[seg]
            half = 0.01 * (hi - lo)
            value = np.where(m == OSCILLATE, across + np.where(pos % 2 == 0, -half, half), value)
        spiking = (m == SPIKE) & (rng.random(seg.size) < 0.15)
        value = np.where(spiking, lo + rng.random(seg.size) * (hi - lo), value)
        x.reshape(-1)[ticks] = value
    np.clip(x, lo, hi, out=x)
    result: np.ndarray = x
    return result


def _enum(p: Plan, k: int, rng: np.random.Generator, lay: _Layout, n: int) -> np.ndarray:
    size, default = p.sizes[k], p.defaults[k]
    shape = (n, lay.n_seg)
    if default >= 0:  # a command: mostly the default, sometimes another value
        rate = rng.choice([0.0, 0.05, 0.2, 0.5], size=(n, 1))
        value = np.where(rng.random(shape) < rate, rng.integers(0, size, size=shape), default)
        commands: np.ndarray = value.reshape(-1)[lay.flat].astype(np.int16)
        return commands
    # A task's progression: on to the next value, stay, or jump (confusion, out of order).
    move = _pick(rng, np.array([0.55, 0.35, 0.1]), shape)
    start = np.where(rng.random((n, 1)) < 0.7, 0, rng.integers(0, size, size=(n, 1)))
    progress = (start + np.cumsum(move == 0, axis=1)) % size
    value = np.where(move == 2, rng.integers(0, size, size=shape), progress)
    out = value.reshape(-1)[lay.flat]
    # Single ticks misread: one uniform draw gives both whether and what.
    rate = rng.choice([0.0, 0.02, 0.08], size=(n, 1)).astype(np.float32)
    u = rng.random(out.shape, dtype=np.float32)
    flipped = u < rate
    if flipped.any():
        other = np.minimum((u / np.maximum(rate, 1e-9) * size).astype(np.int64), size - 1)
        out = np.where(flipped, other, out)
    actions: np.ndarray = out.astype(np.int16)
    return actions


def generate(spec: Spec, p: Plan, n: int, length: int, seed: Any) -> Batch:
    """``n`` traces of ``length`` ticks, from ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    lay = _segments(p, rng, n, length)
    arrays: dict[str, np.ndarray] = {}
    for k, name in enumerate(p.names):
        kind = p.kinds[k]
        if kind == "real":
            arrays[name] = _real(p=p, k=k, rng=rng, lay=lay, n=n)
        elif kind == "enum":
            arrays[name] = _enum(p=p, k=k, rng=rng, lay=lay, n=n)
        else:
            rate = rng.choice([0.1, 0.3, 0.6], size=(n, 1))
            arrays[name] = (rng.random((n, lay.n_seg)) < rate).reshape(-1)[lay.flat]
    rate = rng.choice([0.0, 0.0, 0.0, 0.002, 0.02], size=(n, 1)).astype(np.float32)
    u = rng.random((n, length), dtype=np.float32)
    kinds = len(INVALID_KINDS) - 1
    invalid = np.where(
        u < rate,
        1 + np.minimum((u / np.maximum(rate, 1e-9) * kinds).astype(np.int64), kinds - 1),
        0,
    ).astype(np.int8)
    return Batch(arrays, invalid, (rng.bit_generator.state, p.period))


def samples(spec: Spec, p: Plan, batch: Batch, row: int, ticks: int | None = None) -> list[Any]:
    """Trace ``row`` of ``batch`` as samples (dicts, or :class:`~automaton.BadLine`)."""
    out: list[Any] = []
    length = batch.invalid.shape[1] if ticks is None else ticks
    values = {n: batch.arrays[n][row, :length].tolist() for n in p.names}
    enums = {
        n: spec.inputs[n].domain.values  # type: ignore[union-attr]
        for n, kind in zip(p.names, p.kinds, strict=True)
        if kind == "enum"
    }
    times = batch.t[row, :length].tolist()
    kinds = batch.invalid[row, :length].tolist()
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
