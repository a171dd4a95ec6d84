"""Table walks: the one loop that batch runs and fuzz campaigns spend their time in.

A walk starts every trace at one key offset, and per tick adds the sample's class to the
offset to get a key into flat tables: ``next_scaled[key]`` is the next offset (the next
configuration times the table's width), ``state_after[key]`` the state entered. The product
walk of a fuzz campaign also ORs ``bits[key]`` into a per-trace word, marks ``key`` as taken
and counts ``fired[key]``.

Two implementations give the same arrays: compiled loops (numba, the ``taskvet[fast]`` extra;
this is the only module that imports it), the inputs' encoding in compiled loops too
(tick-major: the lookups of many traces overlap in memory), and numpy, a tile of
traces at a time, one vectorised gather per tick (the fallback
when numba is not installed, and the reference the compiled loops are tested against). The
compiled product walk reads one packed word per step (:func:`pack_product`).
"""

from __future__ import annotations

import importlib.util
import types
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

_LANES = 1024  # traces stepped together by the numpy walk: a (lanes, ticks) tile in cache
_TICKS = 64

# numba is imported at the first compiled call, not here: importing it costs most of a second,
# which every command that loads a spec but never walks a table would pay.
COMPILED = importlib.util.find_spec("numba") is not None
"""Whether the compiled loops are in use: numba is installed (a benchmark may set it False to
time the numpy walks; ``compiled=`` chooses per call)."""


# ---------------------------------------------------------------------------- numpy


def tile_numpy(
    keys: np.ndarray, table: np.ndarray, node: np.ndarray, acc: tuple[Any, Any] | None = None
) -> None:
    """Walk one tile in place, a vectorised gather per tick: column ``j`` of ``keys`` (the
    classes) becomes the keys of tick ``j``, ``node`` the offsets after the tile; with
    ``acc`` = (bits, per-trace words), each word ORs the bits of its trace's keys."""
    for j in range(keys.shape[1]):
        column = keys[:, j]
        np.add(column, node, out=column)
        if acc is not None:
            acc[1][...] |= acc[0][column]
        np.take(table, column, out=node)


def _states_numpy(cls: np.ndarray, table: np.ndarray, after: np.ndarray, start: int) -> np.ndarray:
    n, length = cls.shape
    out = np.empty((n, length), dtype=np.int16)
    for r0 in range(0, n, _LANES):
        r1 = min(r0 + _LANES, n)
        node = np.full(r1 - r0, start, dtype=np.int32)
        for t0 in range(0, length, _TICKS):
            t1 = min(t0 + _TICKS, length)
            keys = np.array(cls[r0:r1, t0:t1], dtype=np.int32)
            tile_numpy(keys, table, node)
            out[r0:r1, t0:t1] = after[keys]
    return out


def _product_numpy(
    cls: np.ndarray,
    table: np.ndarray,
    after: np.ndarray,
    bits: np.ndarray,
    fired_of: np.ndarray,
    n_fired: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n, length = cls.shape
    bad = np.zeros(n, dtype=np.uint64)
    states = np.empty((n, length), dtype=np.int16)
    taken = np.zeros(table.size, dtype=bool)
    fired = np.zeros(n_fired, dtype=np.int64)
    for r0 in range(0, n, _LANES):
        r1 = min(r0 + _LANES, n)
        node = np.zeros(r1 - r0, dtype=np.int32)
        acc = np.zeros(r1 - r0, dtype=np.uint64)
        for t0 in range(0, length, _TICKS):
            t1 = min(t0 + _TICKS, length)
            keys = np.array(cls[r0:r1, t0:t1], dtype=np.int32)
            tile_numpy(keys, table, node, acc=(bits, acc))
            states[r0:r1, t0:t1] = after[keys]
            taken[keys.reshape(-1)] = True
            fired += np.bincount(fired_of[keys.reshape(-1)], minlength=n_fired)
        bad[r0:r1] = acc
    return bad, states, taken, fired


def _regions_numpy(x: np.ndarray, cuts: np.ndarray) -> np.ndarray:
    region: np.ndarray = np.searchsorted(cuts, x, side="right").astype(np.int32)
    return region


# ---------------------------------------------------------------------------- compiled


def _product_loop(
    cls: Any, table: Any, after: Any, bits: Any, fired_of: Any, out: tuple[Any, ...]
) -> None:
    # Tick-major, like the tile walk: the traces' lookups are independent, so the memory
    # accesses of many traces overlap.
    bad, states, taken, fired = out
    n, length = cls.shape
    node = np.zeros(n, dtype=np.int32)
    for t in range(length):
        for r in range(n):
            key = node[r] + cls[r, t]
            bad[r] |= bits[key]
            states[r, t] = after[key]
            taken[key] = True
            fired[fired_of[key]] += 1
            node[r] = table[key]


def _packed_loop(cls: Any, packed: Any, bits: Any, out: tuple[Any, ...]) -> None:
    # The product walk on packed entries: one 8-byte read per step (see pack_product).
    bad, states, taken, fired = out
    n, length = cls.shape
    node = np.zeros(n, dtype=np.int64)
    mask = np.int64(0xFFFFFFFF)
    for t in range(length):
        for r in range(n):
            key = node[r] + cls[r, t]
            e = packed[key]
            if e < 0:
                bad[r] |= bits[key]
            states[r, t] = (e >> 32) & 0x7FFF
            taken[key] = True
            fired[(e >> 47) & 0xFFFF] += 1
            node[r] = e & mask


def _regions_loop(x: Any, cuts: Any, out: Any) -> None:
    # side="right" of searchsorted: the number of cuts <= x (NaN is above every cut).
    n, length = x.shape
    k = cuts.size
    for r in range(n):
        for t in range(length):
            v = x[r, t]
            lo, hi = 0, k
            while lo < hi:
                mid = (lo + hi) // 2
                if cuts[mid] <= v or v != v:
                    lo = mid + 1
                else:
                    hi = mid
            out[r, t] = lo


def _tile_loop(cls: Any, table: Any, after: Any, node: Any, out: Any) -> None:
    # One tile: node (per trace) carries over from the tile before. Tick-major: one trace's
    # lookups depend on each other, different traces' do not, so many are in flight at once
    # (four times the rate of walking one trace to its end, then the next).
    n, length = cls.shape
    for t in range(length):
        for r in range(n):
            key = node[r] + cls[r, t]
            out[r, t] = after[key]
            node[r] = table[key]


def _tile_packed_loop(cls: Any, packed: Any, node: Any, out: Any) -> None:
    # The tile walk on packed entries (see pack_states): one 8-byte read per step, ``node``
    # int64. Eight traces at a time, each along its own row, their offsets in locals: eight
    # chains of dependent reads overlap and nothing goes through memory between ticks (twice
    # the rate of offsets kept in an array, tick-major). Wider groups spill registers.
    n, length = cls.shape
    mask = np.int64(0xFFFFFFFF)
    r = 0
    while r + 8 <= n:
        c0, c1, c2, c3 = cls[r], cls[r + 1], cls[r + 2], cls[r + 3]
        c4, c5, c6, c7 = cls[r + 4], cls[r + 5], cls[r + 6], cls[r + 7]
        o0, o1, o2, o3 = out[r], out[r + 1], out[r + 2], out[r + 3]
        o4, o5, o6, o7 = out[r + 4], out[r + 5], out[r + 6], out[r + 7]
        k0, k1, k2, k3 = node[r], node[r + 1], node[r + 2], node[r + 3]
        k4, k5, k6, k7 = node[r + 4], node[r + 5], node[r + 6], node[r + 7]
        for t in range(length):
            e0, e1 = packed[k0 + c0[t]], packed[k1 + c1[t]]
            e2, e3 = packed[k2 + c2[t]], packed[k3 + c3[t]]
            e4, e5 = packed[k4 + c4[t]], packed[k5 + c5[t]]
            e6, e7 = packed[k6 + c6[t]], packed[k7 + c7[t]]
            o0[t], o1[t], o2[t], o3[t] = e0 >> 32, e1 >> 32, e2 >> 32, e3 >> 32
            o4[t], o5[t], o6[t], o7[t] = e4 >> 32, e5 >> 32, e6 >> 32, e7 >> 32
            k0, k1, k2, k3 = e0 & mask, e1 & mask, e2 & mask, e3 & mask
            k4, k5, k6, k7 = e4 & mask, e5 & mask, e6 & mask, e7 & mask
        node[r], node[r + 1], node[r + 2], node[r + 3] = k0, k1, k2, k3
        node[r + 4], node[r + 5], node[r + 6], node[r + 7] = k4, k5, k6, k7
        r += 8
    for q in range(r, n):  # the last rows, fewer than eight
        k = node[q]
        for t in range(length):
            e = packed[k + cls[q, t]]
            out[q, t] = e >> 32
            k = e & mask
        node[q] = k


def _add_real_loop(
    x: Any, lo: float, hi: float, cuts: tuple[float, ...], stride: int, cls: Any
) -> None:
    # The extended region of a real: 0 below lo (and NaN), 1 + cuts at or below, +1 above hi.
    # The cuts come as a tuple: its length is part of the compiled loop's type, so the loop
    # over them unrolls and the pass over the row vectorises (twice the rate of a pass per
    # cut; a loop over an array of cuts inside the row's loop does not vectorise at all).
    n, length = x.shape
    for r in range(n):
        row = x[r]
        out = cls[r]
        for t in range(length):
            v = row[t]
            region = np.int32(v >= lo) + np.int32(v > hi)
            for cut in cuts:
                region += np.int32(v >= cut)
            out[t] += region * stride


def _add_index_loop(x: Any, size: int, stride: int, cls: Any) -> None:
    # An enum index or a bool: anything outside [0, size) becomes size (a negative index
    # wraps to a large unsigned one, so one min does both ends).
    n, length = x.shape
    top = np.uint64(size)
    for r in range(n):
        row = x[r]
        out = cls[r]
        for t in range(length):
            out[t] += np.int32(min(np.uint64(row[t]), top)) * stride


def _pack_states_loop(table: Any, after: Any, out: Any) -> None:
    # pack_states' word per key in one pass.
    for k in range(out.size):
        out[k] = np.int64(table[k]) | (np.int64(after[k]) << 32)


def _pack_product_loop(table: Any, after: Any, fired_of: Any, bits: Any, out: Any) -> None:
    # pack_product's word per key in one pass (numpy makes five arrays of the table's size).
    sign = np.int64(-(1 << 63))
    for k in range(out.size):
        e = np.int64(table[k]) | (np.int64(after[k]) << 32) | (np.int64(fired_of[k]) << 47)
        if bits[k] != 0:
            e |= sign
        out[k] = e


def _fill_invalid_loop(valid: Any, value: int, cls: Any) -> None:
    n, length = cls.shape
    for r in range(n):
        for t in range(length):
            if not valid[r, t]:
                cls[r, t] = value


def _jit(
    fn: Callable[..., None], helpers: Sequence[Callable[..., Any]] = ()
) -> Callable[..., None]:
    if not COMPILED:
        return fn
    compiled: list[Callable[..., None]] = []

    def call(*args: Any, **kwargs: Any) -> None:
        if not compiled:
            compiled.append(_compile(fn, helpers))
        compiled[0](*args, **kwargs)

    call.__name__ = call.__qualname__ = fn.__name__
    call.__doc__ = fn.__doc__
    return call


def _compile(fn: Callable[..., None], helpers: Sequence[Callable[..., Any]]) -> Any:
    import numba

    if not helpers:
        return numba.njit(cache=True, nogil=True)(fn)
    # The loop and its helpers see one another compiled, through a copy of their module's
    # names (the module itself keeps the plain functions, which run without numba). Without
    # numba's reference counting: such loops allocate nothing (numba refuses to compile one
    # that does), and counting the arrays passed at every helper call cost a third of the
    # time of the trace generator's loop.
    names = dict(fn.__globals__)
    unreferenced: dict[str, Any] = {"_nrt": False}  # an option numba's stubs leave out
    compile_one = numba.njit(cache=True, nogil=True, **unreferenced)
    inline_one = numba.njit(cache=True, nogil=True, inline="always", **unreferenced)
    for h in helpers:
        names[h.__name__] = inline_one(_rebound(h, names))
    return compile_one(_rebound(fn, names))


def _rebound(fn: Callable[..., Any], names: dict[str, Any]) -> Any:
    return types.FunctionType(fn.__code__, names, fn.__name__, fn.__defaults__, fn.__closure__)


def jit(
    fn: Callable[..., None], helpers: Sequence[Callable[..., Any]] = ()
) -> Callable[..., None]:
    """``fn`` (a loop over numpy arrays that returns nothing) compiled by numba at its first
    call, cached on disk; ``fn`` itself where numba is not installed. ``helpers`` are the
    functions of ``fn``'s module that it calls (and they call), compiled with it; such a loop
    and its helpers must not allocate (they run without reference counting). Other
    packages' loops go through here, so that this stays the one module that imports numba."""
    return _jit(fn, helpers)


def use_compiled(compiled: bool | None = None) -> bool:
    """Whether a call with ``compiled=`` runs compiled loops: ``None`` means :data:`COMPILED`
    as it is now (a benchmark may have turned it off)."""
    return COMPILED if compiled is None else compiled


_product_jit = _jit(_product_loop)
_packed_jit = _jit(_packed_loop)
_regions_jit = _jit(_regions_loop)
tile_jit = _jit(_tile_loop)
tile_packed_jit = _jit(_tile_packed_loop)
add_real_jit = _jit(_add_real_loop)
add_index_jit = _jit(_add_index_loop)
fill_invalid_jit = _jit(_fill_invalid_loop)
pack_product_jit = _jit(_pack_product_loop)
pack_states_jit = _jit(_pack_states_loop)


# ---------------------------------------------------------------------------- public


def walk_states(
    cls: np.ndarray,
    table: np.ndarray,
    after: np.ndarray,
    start: int,
    *,
    compiled: bool | None = None,
) -> np.ndarray:
    """States entered, ``(n, T)`` int16, walking classes ``cls`` ``(n, T)`` from ``start``."""
    if not (COMPILED if compiled is None else compiled):
        return _states_numpy(cls, table, after, start)
    out = np.empty(cls.shape, dtype=np.int16)
    node = np.full(cls.shape[0], start, dtype=np.int32)
    tile_jit(
        cls=np.ascontiguousarray(cls, dtype=np.int32), table=table, after=after, node=node, out=out
    )
    return out


def pack_states(
    table: np.ndarray, after: np.ndarray, *, compiled: bool | None = None
) -> np.ndarray | None:
    """The tables of :func:`walk_states` as one int64 per key, for the compiled tile walk:
    the next offset in bits 0-31 and the state entered in 32-46. None where a value does
    not fit."""
    if not _packable(table, after):
        return None
    if COMPILED if compiled is None else compiled:
        out = np.empty(table.size, dtype=np.int64)
        pack_states_jit(table=table, after=after, out=out)
        return out
    return _states_words(table, after)


def _states_words(table: np.ndarray, after: np.ndarray) -> np.ndarray:
    """:func:`pack_states`'s words, by numpy (the values known to fit)."""
    packed: np.ndarray = table.astype(np.int64) | (after.astype(np.int64) << 32)
    return packed


def _packable(table: np.ndarray, after: np.ndarray) -> bool:
    """Whether every next offset fits 31 bits and every state 15 (none negative)."""
    return not table.size or (
        int(table.max()) < 1 << 31
        and int(after.max()) < 1 << 15
        and int(min(table.min(), after.min())) >= 0
    )


def pack_product(
    table: np.ndarray,
    after: np.ndarray,
    bits: np.ndarray,
    fired_of: np.ndarray,
    *,
    compiled: bool | None = None,
) -> np.ndarray | None:
    """The product tables as one int64 per key, for :func:`walk_product`'s compiled walk:
    :func:`pack_states` of the next offset and the state entered, the ``fired_of`` value in
    bits 47-62, and the sign bit where ``bits`` is not 0 (one read per step instead of four).
    None where a value does not fit."""
    if not _packable(table, after) or (
        fired_of.size and (int(fired_of.max()) >= 1 << 16 or int(fired_of.min()) < 0)
    ):
        return None
    if COMPILED if compiled is None else compiled:
        out = np.empty(table.size, dtype=np.int64)
        pack_product_jit(table=table, after=after, fired_of=fired_of, bits=bits, out=out)
        return out
    packed = _states_words(table, after)
    packed |= fired_of.astype(np.int64) << 47
    packed[bits != 0] |= np.int64(-(1 << 63))
    return packed


def walk_product(
    cls: np.ndarray,
    table: np.ndarray,
    after: np.ndarray,
    bits: np.ndarray,
    fired_of: np.ndarray,
    n_fired: int,
    *,
    compiled: bool | None = None,
    packed: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Walk classes ``cls`` ``(n, T)`` from offset 0: each trace's OR of ``bits``, the states
    entered ``(n, T)``, which keys were taken, and how often each ``fired_of`` value was.
    ``packed`` is :func:`pack_product` of the tables, made once by a caller that walks them
    often (else the compiled walk packs them, or reads the four tables where they do not
    pack)."""
    if not (COMPILED if compiled is None else compiled):
        return _product_numpy(
            cls=cls, table=table, after=after, bits=bits, fired_of=fired_of, n_fired=n_fired
        )
    n, length = cls.shape
    out = (
        np.zeros(n, dtype=np.uint64),
        np.empty((n, length), dtype=np.int16),
        np.zeros(table.size, dtype=np.bool_),
        np.zeros(n_fired, dtype=np.int64),
    )
    cls = np.ascontiguousarray(cls, dtype=np.int32)
    if packed is None:
        packed = pack_product(table, after, bits, fired_of)
    if packed is not None:
        _packed_jit(cls=cls, packed=packed, bits=bits, out=out)
        return out
    _product_jit(cls=cls, table=table, after=after, bits=bits, fired_of=fired_of, out=out)
    return out


def regions(x: np.ndarray, cuts: np.ndarray, *, compiled: bool | None = None) -> np.ndarray:
    """The region of each real value in ``x`` ``(n, T)``: how many ``cuts`` (sorted) are at
    or below it (NaN: all of them), as int32."""
    if not (COMPILED if compiled is None else compiled):
        return _regions_numpy(x, cuts)
    out = np.empty(x.shape, dtype=np.int32)
    _regions_jit(np.ascontiguousarray(x, dtype=np.float64), np.asarray(cuts, float), out)
    return out
