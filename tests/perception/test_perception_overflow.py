"""Frames too large for float32: invalid with a reason, never in the history, never a NaN."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")

from perception import Segmenter, load_segmenter  # noqa: E402
from tests.paths import ROOT  # noqa: E402

torch.set_num_threads(1)
F32_MAX = float(np.finfo(np.float32).max)
#: finite float64 values at and around float32's limits (and tiny ones)
EXTREME = st.sampled_from([1e39, -1e39, 3e38, -3e38, F32_MAX, -F32_MAX, 1e300, 1e-45, 0.0])


@pytest.fixture(scope="module")
def shipped() -> Segmenter:
    return load_segmenter(ROOT / "models" / "tifc.pt")


def _clean(seg: Segmenter, n: int, start: float) -> list[object]:
    rng = np.random.default_rng(3)
    return [seg.update(rng.normal(size=seg.feature_dim), start + 0.1 * i) for i in range(n)]


@pytest.mark.parametrize("value", [1e39, 3e38])
def test_a_frame_too_large_is_invalid_and_does_not_poison_the_next_frames(
    shipped: Segmenter, value: float
) -> None:
    shipped.reset()
    _clean(shipped, 5, 0.0)
    e = shipped.update([value] * shipped.feature_dim, 0.55)
    assert not e.valid and "float32" in e.reason
    after = _clean(shipped, 64, 0.6)
    shipped.reset()
    _clean(shipped, 5, 0.0)
    reference = _clean(shipped, 64, 0.6)
    for got, ref in zip(after, reference, strict=True):
        assert got.valid and got.probs is not None
        assert all(math.isfinite(p) for p in got.probs)
        assert got.action == ref.action  # the bad frame left no trace in the history


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.lists(st.one_of(EXTREME, st.floats(-10, 10)), min_size=9, max_size=9))
def test_no_valid_estimate_carries_a_nan(values: list[float]) -> None:
    seg = load_segmenter(ROOT / "models" / "tifc.pt")
    for k in range(3):
        e = seg.update(values, 0.1 * k)
        assert not e.valid or (
            e.alpha is not None and math.isfinite(e.alpha)
            and e.probs is not None and all(math.isfinite(p) for p in e.probs)
        ), e
    for e in _clean(seg, 10, 1.0):
        assert e.valid and e.probs is not None and all(math.isfinite(p) for p in e.probs)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.one_of(EXTREME, st.floats(-F32_MAX, F32_MAX, width=32), st.floats(-10, 10)),
                min_size=9, max_size=9))
def test_the_quick_bound_never_hides_a_normalised_overflow(values: list[float]) -> None:
    from perception._network import StreamingSegmenter, load_model

    seg = StreamingSegmenter(load_model(ROOT / "models" / "tifc.pt"))
    frame = np.asarray(values, dtype=np.float64)
    if not np.all(np.abs(frame) <= F32_MAX):
        return  # check_frame refuses these before normalisation
    frame32 = frame.astype(np.float32)
    mean = seg.model.norm.get_buffer("mean").view(-1).numpy()
    std = seg.model.norm.get_buffer("std").view(-1).numpy()
    with np.errstate(over="ignore", invalid="ignore"):
        exact = bool(np.all(np.isfinite((frame32 - mean) / std)))
    assert (seg._overflow(frame32) == "") == exact
    assert seg._safe > 1e30  # the shipped network's bound is far above any real feature
