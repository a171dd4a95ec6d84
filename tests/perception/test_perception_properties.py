"""Property tests of the metrics, and the package's doctests (the module tutorials)."""

from __future__ import annotations

import doctest
import importlib
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from perception.metrics import (
    auroc,
    edit_score,
    expected_calibration_error,
    f_score,
    segment_scores,
    segments,
)

labels = st.lists(st.integers(0, 4), min_size=1, max_size=60)


@given(labels)
def test_perfect_prediction_scores_100(y: list[int]) -> None:
    s = segment_scores([y], [y])
    assert s.accuracy == 100.0 and s.edit == 100.0
    assert all(v == pytest.approx(100.0) for v in s.f1.values())


@given(labels)
def test_segments_are_maximal_runs(y: list[int]) -> None:
    labs, starts, ends = segments(y)
    assert starts[0] == 0 and ends[-1] == len(y)  # ends are exclusive (MS-TCN's fixed eval.py)
    assert all(a != b for a, b in itertools.pairwise(labs))
    assert all(y[s] == lab for s, lab in zip(starts, labs, strict=True))


@given(labels, labels)
def test_scores_are_bounded_and_counts_consistent(y: list[int], p: list[int]) -> None:
    n = min(len(y), len(p))
    y, p = y[:n], p[:n]
    assert 0.0 <= edit_score(p, y) <= 100.0
    for ov in (0.1, 0.25, 0.5):
        tp, fp, fn = f_score(p, y, ov)
        assert tp + fp == len(segments(p)[0])
        assert tp + fn == len(segments(y)[0])


@settings(max_examples=50)
@given(st.lists(st.floats(0, 1), min_size=2, max_size=50), st.integers(0, 2**31 - 1))
def test_ece_bounded_and_auroc_flips(conf: list[float], seed: int) -> None:
    ok = np.random.default_rng(seed).random(len(conf)) < 0.5
    assert 0.0 <= expected_calibration_error(conf, ok) <= 1.0
    a = auroc(conf, ok)
    if np.isfinite(a):
        assert auroc(conf, ~ok) == pytest.approx(1.0 - a)


def test_a_final_one_frame_segment_is_a_hit() -> None:
    # MS-TCN's eval.py before its 2020 fix ended the last segment one frame early, so a perfect
    # prediction [0, 0, 1] scored (tp 1, fp 1, fn 1); the fixed version, followed here, (2, 0, 0)
    assert f_score([0, 0, 1], [0, 0, 1], 0.1) == (2.0, 0.0, 0.0)


@pytest.mark.parametrize(
    "name", ["perception", "perception.metrics", "perception.motion", "perception.synthetic"]
)
def test_module_tutorials_run(name: str) -> None:
    result = doctest.testmod(importlib.import_module(name))
    assert result.attempted > 0 and result.failed == 0
