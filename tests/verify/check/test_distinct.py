"""Distinct rows of integer columns: the dense table and the sort give the same answer."""

from __future__ import annotations

import numpy as np
import pytest

from verify.check.evaluator import distinct


@pytest.mark.parametrize("high", [2, 3, 40, 5000, 1 << 40])  # few keys, small spans, wide
def test_distinct_rows_as_numpy_unique_orders_them(high: int) -> None:
    rng = np.random.default_rng(high)
    for _ in range(50):
        n = int(rng.integers(1, 2000))
        columns = [rng.integers(0, high, n) for _ in range(int(rng.integers(1, 4)))]
        first, inverse = distinct(columns)
        rows = np.stack(columns, axis=1)
        _, want_first, want_inverse = np.unique(
            rows, axis=0, return_index=True, return_inverse=True
        )
        assert first.tolist() == want_first.tolist()
        assert inverse.tolist() == want_inverse.reshape(-1).tolist()
