"""The trace generator's random stream and its compiled loop (the classes of a whole batch).

Every random number of a trace is a function of the trace's key and of what it is for: draw
``j`` of the trace with key ``k`` is SplitMix64's output for the state ``k + (j + 1)·γ``, and
``j`` names the draw (:data:`TRACE`, :data:`SEGMENT` or :data:`TICK`, which input, which
field). So a trace's values can be recomputed for one row, in any order, by numpy or by a
compiled loop, and both give the same numbers; only arithmetic that IEEE rounds the same way
everywhere (``+ - * /``, comparisons, tables) turns them into values, no ``log`` or ``cos``.

:func:`classes` draws a batch's traces in one compiled pass, trace by trace and segment by
segment, straight to the class codes the fuzzer's tables read; the values themselves (floats,
enum indices) are only made in numpy, by :mod:`verify.fuzz.tracegen`, for the traces whose
samples are wanted. The tests check both ways give the same classes.
"""

from __future__ import annotations

from statistics import NormalDist
from typing import Any

import numpy as np

from automaton.analysis import jit

GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S11, _S27, _S30, _S31, _S32, _S48 = (np.uint64(k) for k in (11, 27, 30, 31, 32, 48))
_LOW32 = np.uint64(0xFFFFFFFF)
_UNIT = 2.0**-53

TRACE, SEGMENT, TICK = 1, 2, 3
"""The three kinds of draws: per trace, per segment, per tick."""
TRACE_FIELDS, SEGMENT_FIELDS, TICK_FIELDS = 8, 16, 2
"""Draws per input (and for the common slot after the inputs) of each kind."""

# What the per-trace choices choose from (uniformly).
EVENT_RATES = np.array([0.0, 0.03, 0.1, 0.3, 0.7])  # a real's segments off the nominal model
SIGMAS = np.array([0.0, 0.0, 0.01, 0.03, 0.06])  # a real's jitter, times its range
COMMAND_RATES = np.array([0.0, 0.05, 0.2, 0.5])  # an input with a default: another value
MISREAD_RATES = np.array([0.0, 0.02, 0.08])  # a task's action: a tick misread
BOOL_RATES = np.array([0.1, 0.3, 0.6])
INVALID_RATES = np.array([0.0, 0.0, 0.0, 0.002, 0.02])
T_JITTER = np.array([0.0, 0.0, 0.2])  # periods
SPIKE_RATE = 0.15
OSCILLATION = 0.01  # half the swing across a threshold, times the range

REAL_WEIGHTS = np.array([0.30, 0.16, 0.07, 0.07, 0.08, 0.09, 0.07, 0.07, 0.09])
MOVE_WEIGHTS = np.array([0.55, 0.35, 0.1])  # a task's action: the next one, stay, jump
HIGH, BAND, LOW, EXACT, NEAR, DRIFT, OSCILLATE, SPIKE, UNIFORM = range(9)
REAL, COMMAND, TASK, BOOL = range(4)  # how an input is drawn (kind codes of the loop)


def cdf(weights: np.ndarray) -> np.ndarray:
    """Cut points for drawing index ``k`` with ``weights``: the count of them at or below a
    uniform draw."""
    out: np.ndarray = np.cumsum(weights / weights.sum())[:-1]
    return out


REAL_CDF = cdf(REAL_WEIGHTS)
MOVE_CDF = cdf(MOVE_WEIGHTS)
GEOMETRIC_CDF = 1.0 - (7.0 / 8.0) ** np.arange(1, 4096)
"""Segment lengths, geometric with mean 8 (at most 4,096 ticks): 1 + the cuts at or below."""
_PREFIX = 24  # the cuts a segment's length is first counted over (P(length > 24) = 4 %)
_Q = 1024
NORMAL = np.array([NormalDist().inv_cdf((i + 0.5) / (_Q + 1)) for i in range(_Q + 1)])
"""Standard normal quantiles; a draw interpolates between two neighbours (|z| < 3.4)."""


def mix(x: Any) -> Any:
    """SplitMix64's output function (numpy uint64 arrays)."""
    x = (x ^ (x >> _S30)) * _M1
    x = (x ^ (x >> _S27)) * _M2
    return x ^ (x >> _S31)


def draw_index(kind: int, index: Any) -> Any:
    """The stream position of draw ``index`` of a kind."""
    return (np.uint64(kind) << _S48) | np.asarray(index, dtype=np.uint64)


def unit(x: Any) -> Any:
    """A uniform double in [0, 1) from the draw's top 53 bits."""
    return (x >> _S11).astype(np.float64) * _UNIT


def below(x: Any, k: Any) -> Any:
    """A uniform integer in [0, k) from the draw's top 32 bits."""
    return ((x >> _S32) * np.asarray(k, dtype=np.uint64) >> _S32).astype(np.int64)


def normal(x: Any) -> Any:
    """A standard normal value from the draw's top 32 bits: 10 pick two quantiles, 22
    interpolate."""
    i = (x >> np.uint64(54)).astype(np.int64)
    f = ((x >> _S32) & np.uint64(0x3FFFFF)).astype(np.float64) * 2.0**-22
    lo = NORMAL[i]
    return lo + (NORMAL[i + 1] - lo) * f


# ---------------------------------------------------------------------------- compiled


# The loop and its helpers are plain functions that numba compiles together (see
# automaton.analysis.jit): trace by trace, segment by segment, the same draws as tracegen's
# numpy code, each value turned into its region at once.
# icfg per input: kind, size, default, n_reg, n_cuts, n_pcuts, part size, stride.
# fcfg per input: lo, hi, then edges (n_reg + 1), cuts (n_cuts), the double below each
# cut, the double above, the partition's cuts (n_pcuts), from column 2 on.
# Per input, the float state fs: rate, sigma, level, segment sigma, target, across; the int
# state ns: progress, model, value.
_RATE, _SIGMA, _LEVEL, _SEG_SIGMA, _TARGET, _ACROSS = range(6)
_PROGRESS, _MODEL, _VALUE = range(3)


def _rnd(key: Any, j: Any) -> Any:
    x = key + GAMMA * (j + np.uint64(1))
    x = (x ^ (x >> _S30)) * _M1
    x = (x ^ (x >> _S27)) * _M2
    return x ^ (x >> _S31)


def _u53(x: Any) -> float:
    return float(x >> _S11) * _UNIT


def _below(x: Any, k: Any) -> Any:
    return np.int64(((x >> _S32) * np.uint64(k)) >> _S32)


def _count_at_or_below(cuts: Any, u: float) -> int:
    n = 0
    for c in range(cuts.size):
        n += cuts[c] <= u
    return n


def _region(icfg: Any, fcfg: Any, i: int, x: float) -> int:
    # The partition's region of a real (the cuts at or below it), after the clip.
    x = min(max(x, fcfg[i, 0]), fcfg[i, 1])
    p_at = 2 + icfg[i, 3] + 1 + 3 * icfg[i, 4]
    region = 0
    for c in range(icfg[i, 5]):
        region += fcfg[i, p_at + c] <= x
    return region


def _clip(icfg: Any, i: int, v: Any) -> Any:
    return min(max(v, 0), icfg[i, 6] - 1)


def _trace_choices(key: Any, icfg: Any, fcfg: Any, fs: Any, ns: Any) -> float:
    # Per input, the trace's rates; the trace's rate of invalid samples.
    n_in = icfg.shape[0]
    one = np.uint64(1)
    for i in range(n_in):
        kind = icfg[i, 0]
        t0 = (np.uint64(TRACE) << _S48) | np.uint64(i * TRACE_FIELDS)
        if kind == REAL:
            fs[_RATE, i] = EVENT_RATES[_below(_rnd(key, t0), 5)]
            spread = fcfg[i, 1] - fcfg[i, 0]
            fs[_SIGMA, i] = SIGMAS[_below(_rnd(key, t0 + one), 5)] * spread
        elif kind == COMMAND:
            fs[_RATE, i] = COMMAND_RATES[_below(_rnd(key, t0), 4)]
        elif kind == TASK:
            first = _u53(_rnd(key, t0)) < 0.7
            ns[_PROGRESS, i] = 0 if first else _below(_rnd(key, t0 + one), icfg[i, 1])
            fs[_RATE, i] = MISREAD_RATES[_below(_rnd(key, t0 + np.uint64(2)), 3)]
        else:
            fs[_RATE, i] = BOOL_RATES[_below(_rnd(key, t0), 3)]
    tc = (np.uint64(TRACE) << _S48) | np.uint64(n_in * TRACE_FIELDS)
    rate: float = INVALID_RATES[_below(_rnd(key, tc), 5)]
    return rate


def _segment_length(key: Any, c0: Any, durations: Any, geometric: Any) -> int:
    # Geometric, or (a fifth of segments) around a timer's threshold.
    u = _u53(_rnd(key, c0))
    # 1 + the cuts at or below u (they ascend). Most segments are short: the first cuts are
    # counted without a branch (the loop vectorises; 96 % of lengths end there), the rest,
    # if any, by a scan that stops at the first cut above u.
    k = 0
    for c in range(_PREFIX):
        k += geometric[c] <= u
    if k == _PREFIX:
        while k < geometric.size and geometric[k] <= u:
            k += 1
    seg_len = 1 + k
    if durations.size and _u53(_rnd(key, c0 + np.uint64(1))) < 0.2:
        at = durations[_below(_rnd(key, c0 + np.uint64(2)), durations.size)]
        seg_len = max(at + _below(_rnd(key, c0 + np.uint64(3)), 3) - 1, 1)
    return seg_len


def _real_model(key: Any, f0: Any, rate: float, real_cdf: Any) -> int:
    if _u53(_rnd(key, f0)) < rate:
        return _count_at_or_below(real_cdf, _u53(_rnd(key, f0 + np.uint64(1))))
    return HIGH


def _real_level(key: Any, f0: Any, icfg: Any, fcfg: Any, i: int, m: int) -> float:
    # The segment's level: in a region chosen by the model, on or next to a cut, or anywhere.
    lo, hi = fcfg[i, 0], fcfg[i, 1]
    n_reg, n_cuts = icfg[i, 3], icfg[i, 4]
    top = n_reg - 1
    if m == HIGH:
        region = top
    elif m == LOW:
        region = 0
    elif m == BAND:
        region = min(1 + _below(_rnd(key, f0 + np.uint64(4)), max(n_reg - 2, 1)), top)
    else:
        region = _below(_rnd(key, f0 + np.uint64(2)), n_reg)
    e0, e1 = fcfg[i, 2 + region], fcfg[i, 3 + region]
    level: float = e0 + _u53(_rnd(key, f0 + np.uint64(3))) * (e1 - e0)
    cut_at = 2 + n_reg + 1
    if n_cuts and m in (EXACT, NEAR):
        c = _below(_rnd(key, f0 + np.uint64(5)), n_cuts)
        if m == EXACT:
            level = fcfg[i, cut_at + c]
        elif _u53(_rnd(key, f0 + np.uint64(6))) < 0.5:
            level = fcfg[i, cut_at + n_cuts + c]
        else:
            level = fcfg[i, cut_at + 2 * n_cuts + c]
    if m == UNIFORM:
        level = lo + _u53(_rnd(key, f0 + np.uint64(7))) * (hi - lo)
    return level


def _real_segment(key: Any, f0: Any, icfg: Any, fcfg: Any, i: int, fs: Any, ns: Any) -> int:
    # A real's model for the segment: its region's class, or -1 where it changes per tick.
    real_cdf = REAL_CDF
    m = _real_model(key, f0, fs[_RATE, i], real_cdf)
    lo, hi = fcfg[i, 0], fcfg[i, 1]
    n_reg, n_cuts = icfg[i, 3], icfg[i, 4]
    level = _real_level(key, f0, icfg, fcfg, i, m)
    fs[_LEVEL, i] = level
    fs[_SEG_SIGMA, i] = 0.0 if m in (EXACT, NEAR) else fs[_SIGMA, i]
    ns[_MODEL, i] = m
    if m == DRIFT:
        fs[_TARGET, i] = lo + _u53(_rnd(key, f0 + np.uint64(8))) * (hi - lo)
    if m == OSCILLATE and n_cuts:
        at = 2 + n_reg + 1 + _below(_rnd(key, f0 + np.uint64(9)), n_cuts)
        fs[_ACROSS, i] = fcfg[i, at]
    moving = m in (DRIFT, SPIKE) or (m == OSCILLATE and n_cuts > 0)
    if moving or fs[_SEG_SIGMA, i] != 0.0:
        return -1
    part: int = _region(icfg, fcfg, i, level) * icfg[i, 7]
    return part


def _discrete_segment(key: Any, f0: Any, icfg: Any, fs: Any, ns: Any, i: int) -> None:
    # An enum's or a bool's value for the segment (ns[_VALUE, i]).
    one = np.uint64(1)
    kind, size = icfg[i, 0], icfg[i, 1]
    rate = fs[_RATE, i]
    if kind == COMMAND:
        hit = _u53(_rnd(key, f0)) < rate
        ns[_VALUE, i] = _below(_rnd(key, f0 + one), size) if hit else icfg[i, 2]
    elif kind == TASK:
        move = _count_at_or_below(MOVE_CDF, _u53(_rnd(key, f0)))
        if move == 0:
            ns[_PROGRESS, i] = (ns[_PROGRESS, i] + 1) % size
        ns[_VALUE, i] = _below(_rnd(key, f0 + one), size) if move == 2 else ns[_PROGRESS, i]
    else:
        ns[_VALUE, i] = 1 if _u53(_rnd(key, f0)) < rate else 0


def _segment_inputs(key: Any, sb: Any, icfg: Any, fcfg: Any, fs: Any, ns: Any, live: Any) -> Any:
    # The class of the inputs that hold their region through the segment; the others are
    # listed in live (their count is returned too).
    seg_cls = 0
    n_live = 0
    for i in range(icfg.shape[0]):
        kind = icfg[i, 0]
        f0 = sb + np.uint64(i * SEGMENT_FIELDS)
        if kind == REAL:
            part = _real_segment(key, f0, icfg, fcfg, i, fs, ns)
            if part < 0:
                live[n_live] = i
                n_live += 1
            else:
                seg_cls += part
            continue
        _discrete_segment(key, f0, icfg, fs, ns, i)
        if kind == TASK and fs[_RATE, i] > 0.0:
            live[n_live] = i
            n_live += 1
        v = ns[_VALUE, i]
        seg_cls += (v if kind == BOOL else _clip(icfg, i, v)) * icfg[i, 7]
    return seg_cls, n_live


def _live_real(key: Any, f0: Any, m: int, pos: int, seg: Any) -> float:
    # A moving or jittered real's value at tick pos of its segment. Scalars only: arrays
    # passed per tick cost reference counts.
    level, target, across, seg_sigma, lo, hi, n_cuts, seg_len = seg
    x: float = level
    if m == DRIFT:
        x = x + (target - x) * (pos / max(seg_len, 1))
    elif m == OSCILLATE:
        if n_cuts:  # across a cut (without one: the level)
            half = OSCILLATION * (hi - lo)
            x = across + (-half if pos % 2 == 0 else half)
    elif m == SPIKE:
        u = _u53(_rnd(key, f0 + np.uint64(1)))
        if u < SPIKE_RATE:
            x = lo + (u / SPIKE_RATE) * (hi - lo)
    else:
        z = _rnd(key, f0)
        q = np.int64(z >> np.uint64(54))
        f = float((z >> _S32) & np.uint64(0x3FFFFF)) * 2.0**-22
        x = x + (NORMAL[q] + (NORMAL[q + 1] - NORMAL[q]) * f) * seg_sigma
    return x


def _segment_ticks(  # the loop's state, passed along once per segment
    key: Any, ticks: Any, cfg: Any, fs: Any, ns: Any, live: Any, out: Any
) -> None:
    # The classes of one segment's ticks: the segment's class, what each live input adds
    # on the tick, and the invalid class where a sample is invalid (out is -1 there).
    start, end, seg_len, seg_cls, n_live, invalid_class = ticks
    icfg, fcfg = cfg
    n_in = icfg.shape[0]
    tick_stride = np.uint64(TICK_FIELDS * (n_in + 1))
    for t in range(start, end):
        tb = (np.uint64(TICK) << _S48) | (np.uint64(t) * tick_stride)
        cls = seg_cls
        for j in range(n_live):
            i = live[j]
            f0 = tb + np.uint64(i * TICK_FIELDS)
            if icfg[i, 0] == TASK:  # a misread tick
                u = _u53(_rnd(key, f0))
                rate, size = fs[_RATE, i], icfg[i, 1]
                if u < rate:
                    other = min(np.int64(u / max(rate, 1e-9) * size), size - 1)
                    top = icfg[i, 6] - 1
                    was = min(max(ns[_VALUE, i], 0), top)
                    cls += (min(max(other, 0), top) - was) * icfg[i, 7]
                continue
            seg = (fs[_LEVEL, i], fs[_TARGET, i], fs[_ACROSS, i], fs[_SEG_SIGMA, i],
                   fcfg[i, 0], fcfg[i, 1], icfg[i, 4], seg_len)  # fmt: skip
            x = min(max(_live_real(key, f0, ns[_MODEL, i], t - start, seg), seg[4]), seg[5])
            p_at = 2 + icfg[i, 3] + 1 + 3 * icfg[i, 4]  # the partition's cuts
            region = 0
            for c in range(icfg[i, 5]):
                region += fcfg[i, p_at + c] <= x
            cls += region * icfg[i, 7]
        out[t] = invalid_class if out[t] < 0 else cls


def _invalid_ticks(key: Any, length: int, n_in: int, rate: float, out: Any) -> None:
    # -1 on the ticks whose sample is invalid, 0 on the others: one pass over the trace's
    # ticks (it vectorises), before the segments write the classes.
    stride = np.uint64(TICK_FIELDS * (n_in + 1))
    at = (np.uint64(TICK) << _S48) | np.uint64(n_in * TICK_FIELDS)
    if rate == 0.0:  # most traces: no draws
        for t in range(length):
            out[t] = 0
        return
    for t in range(length):
        out[t] = -1 if _u53(_rnd(key, at + np.uint64(t) * stride)) < rate else 0


def _trace(key: Any, shape: Any, cfg: Any, state: Any, out: Any) -> None:
    # One trace's classes into out (length,): segment by segment, then tick by tick.
    length, n_seg, invalid_class = shape[0], shape[1], shape[2]
    icfg, fcfg, durations = cfg
    fs, ns, live = state
    n_in = icfg.shape[0]
    _invalid_ticks(key, length, n_in, _trace_choices(key, icfg, fcfg, fs, ns), out)
    seg_stride = np.uint64(SEGMENT_FIELDS * (n_in + 1))
    start_tick = 0
    for s in range(n_seg):
        sb = (np.uint64(SEGMENT) << _S48) | (np.uint64(s) * seg_stride)
        c0 = sb + np.uint64(n_in * SEGMENT_FIELDS)
        seg_len = _segment_length(key, c0, durations, GEOMETRIC_CDF)
        end_tick = length if s == n_seg - 1 else min(start_tick + seg_len, length)
        seg_cls, n_live = _segment_inputs(key, sb, icfg, fcfg, fs, ns, live)
        ticks = (start_tick, end_tick, seg_len, seg_cls, n_live, invalid_class)
        _segment_ticks(key, ticks, (icfg, fcfg), fs, ns, live, out)
        start_tick = end_tick
        if start_tick >= length:
            break


def _classes_loop(keys: Any, shape: Any, cfg: Any, state: Any, out: Any) -> None:
    icfg, fcfg, durations = cfg
    for r in range(keys.size):
        _trace(keys[r], shape, (icfg, fcfg, durations), state, out[r])


_HELPERS = (
    _rnd,
    _u53,
    _below,
    _count_at_or_below,
    _region,
    _clip,
    _trace_choices,
    _segment_length,
    _real_model,
    _real_level,
    _real_segment,
    _discrete_segment,
    _segment_inputs,
    _live_real,
    _segment_ticks,
    _invalid_ticks,
    _trace,
)
_classes_jit = jit(_classes_loop, helpers=_HELPERS)


def classes(keys: np.ndarray, shape: np.ndarray, config: tuple[Any, ...]) -> np.ndarray:
    """The class of every sample of the traces with ``keys``: ``(len(keys), length)`` int32.
    ``shape`` and ``config`` are what :class:`verify.fuzz.tracegen.Plan` prepares."""
    n_in = config[0].shape[0]
    # per input: the trace's and the segment's values (floats, ints), the live inputs
    state = (np.zeros((6, n_in)), np.zeros((3, n_in), dtype=np.int64), np.zeros(n_in, np.int64))
    out = np.zeros((keys.size, int(shape[0])), dtype=np.int32)
    _classes_jit(keys=keys, shape=shape, cfg=config, state=state, out=out)
    return out
