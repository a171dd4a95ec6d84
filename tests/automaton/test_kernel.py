"""The compiled table walks give the numpy walks' arrays, on random tables and classes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from automaton import _kernel as kernel

needs_numba = pytest.mark.skipif(
    not kernel.COMPILED, reason="numba is not installed (pip install 'taskvet[fast]')"
)


@st.composite
def walks(draw: st.DrawFn) -> tuple[np.ndarray, ...]:
    """A random table over ``nodes`` x ``width`` and classes for ``n`` traces of ``t`` ticks."""
    seed = draw(st.integers(0, 2**32 - 1))
    nodes, width = draw(st.integers(1, 40)), draw(st.integers(1, 12))
    n, t = draw(st.integers(0, 70)), draw(st.integers(0, 150))
    rng = np.random.default_rng(seed)
    table = (rng.integers(0, nodes, nodes * width) * width).astype(np.int32)
    after = rng.integers(0, 9, nodes * width).astype(np.int16)
    bits = rng.integers(0, 2**63, nodes * width, dtype=np.uint64) & (
        np.uint64(1) << rng.integers(0, 64, nodes * width).astype(np.uint64)
    )
    fired = rng.integers(0, 5, nodes * width).astype(np.intp)
    cls = rng.integers(0, width, (n, t)).astype(np.int32)
    return cls, table, after, bits, fired, np.array([nodes, width])


@needs_numba
@settings(max_examples=60, deadline=None)
@given(walks())
def test_product_walk_compiled_equals_numpy(w: tuple[np.ndarray, ...]) -> None:
    cls, table, after, bits, fired, _shape = w
    want = kernel.walk_product(cls, table, after, bits, fired, 5, compiled=False)
    got = kernel.walk_product(cls, table, after, bits, fired, 5, compiled=True)
    for a, b in zip(want, got, strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)


@needs_numba
@settings(max_examples=60, deadline=None)
@given(walks(), st.integers(0, 39))
def test_state_walk_compiled_equals_numpy(w: tuple[np.ndarray, ...], start: int) -> None:
    cls, table, after, _bits, _fired, (nodes, width) = w
    start = (start % int(nodes)) * int(width)
    want = kernel.walk_states(cls, table, after, start, compiled=False)
    got = kernel.walk_states(cls, table, after, start, compiled=True)
    assert want.dtype == got.dtype == np.int16 and np.array_equal(want, got)


@needs_numba
@settings(max_examples=60, deadline=None)
@given(walks(), st.sampled_from([0, 1, 7, (1 << 16) - 1]), st.sampled_from([0, (1 << 15) - 1]))
def test_product_packed_compiled_equals_numpy(
    w: tuple[np.ndarray, ...], top_fired: int, top_state: int
) -> None:
    _cls, table, after, bits, fired, _shape = w
    fired = fired.copy()
    after = after.copy()
    fired[0], after[-1] = top_fired, top_state  # the widest values that still fit
    want = kernel.pack_product(table, after, bits, fired, compiled=False)
    got = kernel.pack_product(table, after, bits, fired, compiled=True)
    assert want is not None and got is not None
    assert want.dtype == got.dtype == np.int64 and np.array_equal(want, got)
    states = kernel.pack_states(table, after, compiled=True)
    assert states is not None and np.array_equal(
        states, kernel.pack_states(table, after, compiled=False)
    )
    fired[0] = 1 << 16  # one too wide: neither packs
    assert kernel.pack_product(table, after, bits, fired, compiled=True) is None
    assert kernel.pack_product(table, after, bits, fired, compiled=False) is None


edges = st.floats(allow_nan=False, allow_infinity=False, width=64)


@needs_numba
@settings(max_examples=80, deadline=None)
@given(
    st.lists(edges, max_size=6, unique=True).map(sorted),
    st.lists(st.one_of(edges, st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -0.0])), max_size=40),
)
def test_regions_compiled_equal_searchsorted(cuts: list[float], values: list[float]) -> None:
    # values on the cuts themselves and one double either side are the boundary cases
    with np.errstate(over="ignore"):  # one double past the largest is inf
        near = [float(np.nextafter(c, s)) for c in cuts for s in (-np.inf, np.inf)] + cuts
    x = np.array(values + near, dtype=float).reshape(1, -1)
    c = np.array(cuts, dtype=float)
    want = kernel.regions(x, c, compiled=False)
    got = kernel.regions(x, c, compiled=True)
    assert np.array_equal(want, got)
    assert np.array_equal(want, np.searchsorted(c, x, side="right"))
