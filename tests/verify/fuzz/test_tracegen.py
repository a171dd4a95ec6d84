"""The trace generator: the compiled loop's classes are those of the values numpy makes, a
trace's values do not depend on which other traces are made with it, and a campaign gives the
same result with compiled loops or with numpy alone."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from automaton import UnsupportedSpecError, load
from automaton import _kernel as kernel
from tests.paths import SPEC
from tests.specgen import specs
from verify.fuzz import tracegen as tg
from verify.fuzz import tracekernel as tk
from verify.fuzz.campaign import fuzz
from verify.fuzz.product import Product

needs_numba = pytest.mark.skipif(
    not kernel.COMPILED, reason="numba is not installed (pip install 'taskvet[fast]')"
)


def numpy_classes(product: Product, batch: tg.Batch) -> np.ndarray:
    return product.classes(batch.arrays, batch.invalid != 0)


@needs_numba
@pytest.mark.parametrize(
    ("seed", "n", "length"), [((0, 0), 400, 200), ((7, 3), 50, 1), ((5, 9), 300, 37)]
)
def test_compiled_classes_are_those_of_the_values_on_the_bundled_spec(
    seed: tuple[int, int], n: int, length: int
) -> None:
    spec = load(SPEC)
    product = Product(spec)
    plan = tg.plan(spec, product.a)
    batch = tg.generate(spec, plan, n, length, list(seed))
    got = batch.classes()
    want = numpy_classes(product, batch)
    assert got.shape == want.shape == (n, length)
    assert np.array_equal(got, want)
    # the traces are varied: many classes, some invalid samples, in a large batch
    if n * length >= 10_000:
        assert np.unique(got).size > 20 and (got == plan.width - 1).any()


@needs_numba
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_compiled_classes_are_those_of_the_values_on_random_specs(data: st.DataObject) -> None:
    spec = data.draw(specs(abstractable=True))
    try:
        product = Product(spec)
    except UnsupportedSpecError:
        return
    plan = tg.plan(spec, product.a)
    seed = data.draw(st.lists(st.integers(0, 2**32), min_size=1, max_size=2))
    length = data.draw(st.integers(1, 90))
    batch = tg.generate(spec, plan, 60, length, seed)
    assert np.array_equal(batch.classes(), numpy_classes(product, batch))


def test_a_traces_values_do_not_depend_on_the_others_drawn() -> None:
    spec = load(SPEC)
    product = Product(spec)
    plan = tg.plan(spec, product.a)
    batch = tg.generate(spec, plan, 120, 80, [4, 2])
    rows = [119, 3, 64]
    alone = batch.values(rows)  # made for these rows only
    every = tg.generate(spec, plan, 120, 80, [4, 2])
    for name, arr in every.arrays.items():  # made for every row, then indexed
        assert np.array_equal(alone.arrays[name], arr[rows]), name
    assert np.array_equal(alone.invalid, every.invalid[rows])
    assert np.array_equal(alone.t, every.t[rows])
    assert not np.array_equal(every.arrays["alpha"][3], every.arrays["alpha"][64])
    other = tg.generate(spec, plan, 120, 80, [4, 3])
    assert not np.array_equal(other.arrays["alpha"], every.arrays["alpha"])


@needs_numba
def test_a_campaign_is_the_same_with_numpy_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    spec = load(SPEC)
    compiled = fuzz(spec, budget=2500, seed=6).to_json()
    monkeypatch.setattr(kernel, "COMPILED", False)
    plain = fuzz(spec, budget=2500, seed=6).to_json()
    compiled.pop("seconds")
    plain.pop("seconds")
    assert compiled == plain


def test_the_loop_without_numba_gives_the_same_classes() -> None:
    # the compiled loop's plain Python form (what runs where numba is not installed)
    spec = load(SPEC)
    product = Product(spec)
    plan = tg.plan(spec, product.a)
    batch = tg.generate(spec, plan, 6, 40, [3, 1])
    shape = np.array([40, tg._n_seg(40), plan.width - 1], dtype=np.int64)
    n_in = len(plan.names)
    state = (np.zeros((6, n_in)), np.zeros((3, n_in), dtype=np.int64), np.zeros(n_in, np.int64))
    out = np.zeros((6, 40), dtype=np.int32)
    with np.errstate(over="ignore"):  # SplitMix64 wraps around, as the compiled loop does
        tk._classes_loop(batch.keys, shape, plan.loop, state, out)
    assert np.array_equal(out, numpy_classes(product, batch))
