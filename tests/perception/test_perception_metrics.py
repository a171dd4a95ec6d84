"""Metrics on hand-made label sequences, checked against MS-TCN eval.py by hand."""

from __future__ import annotations

import numpy as np
import pytest

from perception.metrics import (
    auroc,
    bootstrap_interval,
    confusion_matrix,
    edit_score,
    expected_calibration_error,
    f_score,
    fit_temperature,
    levenshtein,
    reliability_bins,
    segment_scores,
    segments,
)


def test_segments_follow_fixed_ms_tcn_last_end_is_len() -> None:
    assert segments([0, 0, 1, 1, 1, 2]) == ([0, 1, 2], [0, 2, 5], [2, 5, 6])
    assert segments([5, 0, 0, 5], bg_classes=[5]) == ([0], [1], [3])
    assert segments([0, 0, 5], bg_classes=[5]) == ([0], [0], [2])
    assert segments([]) == ([], [], [])


@pytest.mark.parametrize("labels", [[0, 0, 1], [3], [0, 1, 2, 2], [4, 4, 4]])
def test_a_perfect_prediction_scores_f1_100(labels: list[int]) -> None:
    f1 = segment_scores([labels], [labels]).f1
    assert list(f1.values()) == [100.0] * len(f1)


def test_levenshtein() -> None:
    assert levenshtein([1, 2, 3], [1, 2, 3]) == 0
    assert levenshtein([1, 3], [1, 2, 3]) == 1
    assert levenshtein([3, 2, 1], [1, 2, 3]) == 2
    assert levenshtein([1, 3], [1, 2, 3], norm=True) == pytest.approx(100 * (1 - 1 / 3))


def test_edit_score_ignores_boundaries_but_not_oversegmentation() -> None:
    gt = [0, 0, 0, 1, 1, 1, 2, 2]
    assert edit_score([0, 1, 1, 1, 1, 2, 2, 2], gt) == 100.0
    # one spurious flicker inserts two segments: P = 0 1 0 1 2 (5) vs Y = 0 1 2 -> distance 2
    assert edit_score([0, 1, 0, 1, 1, 1, 2, 2], gt) == pytest.approx(100 * (1 - 2 / 5))


def test_background_classes_are_dropped_explicitly() -> None:
    gt = [9, 9, 0, 0, 9, 1, 1]
    pred = [0, 9, 0, 0, 9, 1, 1]
    assert edit_score(pred, gt, bg_classes=[9]) == pytest.approx(100 * (1 - 1 / 3))
    assert edit_score(pred, gt) == pytest.approx(100 * (1 - 1 / 5))


def test_f_score_counts_by_hand() -> None:
    gt = [0] * 10 + [1] * 10
    pred = [0] * 4 + [1] * 16
    # pred segs: 0:[0,4) 1:[4,19]; gt segs 0:[0,10) 1:[10,19]
    # IoU(0) = 4/10 = .4; IoU(1) = (19-10)/(19-4) = .6
    assert f_score(pred, gt, 0.5) == (1.0, 1.0, 1.0)
    assert f_score(pred, gt, 0.25) == (2.0, 0.0, 0.0)
    assert f_score(pred, gt, 0.7) == (0.0, 2.0, 2.0)
    # a second predicted segment on an already-hit ground truth is a false positive
    assert f_score([0, 0, 1, 0, 0], [0, 0, 0, 0, 0], 0.1) == (1.0, 2.0, 0.0)
    # label must match
    assert f_score([1, 1, 1], [0, 0, 0], 0.1) == (0.0, 1.0, 1.0)


def test_segment_scores_pool_f1_over_videos_and_average_edit() -> None:
    v1_gt, v1_pr = [0, 0, 1, 1], [0, 0, 1, 1]  # perfect: tp 2
    v2_gt, v2_pr = [0, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0]  # tp 1 fp 2, edit 1-2/3
    s = segment_scores([v1_pr, v2_pr], [v1_gt, v2_gt])
    assert s.accuracy == pytest.approx(100 * 9 / 10)
    assert s.edit == pytest.approx((100 + 100 * (1 - 2 / 3)) / 2)
    # pooled: tp = 3, fp = 2, fn = 0 -> P = 3/5, R = 1 -> F1 = 0.75
    assert s.f1[0.1] == pytest.approx(75.0)
    assert s.as_dict()["f1@10"] == pytest.approx(75.0)
    with pytest.raises(ValueError, match="shape"):
        segment_scores([[0, 1]], [[0, 1, 1]])


def test_ece_by_hand() -> None:
    conf = [0.95, 0.95, 0.55, 0.55]
    ok = [1, 1, 1, 0]
    # bins: 0.95 -> acc 1 gap .05 (w .5); 0.55 -> acc .5 gap .05 (w .5)
    assert expected_calibration_error(conf, ok) == pytest.approx(0.05)
    _, _, n = reliability_bins(conf, ok)
    assert n.sum() == 4 and len(n) == 15
    assert expected_calibration_error([1.0, 1.0], [1, 1]) == pytest.approx(0.0)
    assert expected_calibration_error([0.0, 0.0], [0, 0]) == pytest.approx(0.0)


def test_temperature_recovers_a_known_temperature() -> None:
    rng = np.random.default_rng(0)
    z = rng.normal(0, 3, size=(20000, 8))
    true_t = 2.5
    p = np.exp(z / true_t)
    p /= p.sum(axis=1, keepdims=True)
    y = np.array([rng.choice(8, p=row) for row in p])
    assert fit_temperature(z, y) == pytest.approx(true_t, rel=0.05)


def test_auroc() -> None:
    assert auroc([0.1, 0.2, 0.8, 0.9], [0, 0, 1, 1]) == 1.0
    assert auroc([0.9, 0.8, 0.2, 0.1], [0, 0, 1, 1]) == 0.0
    assert auroc([0.5, 0.5, 0.5, 0.5], [0, 1, 0, 1]) == 0.5
    assert auroc([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]) == 0.75
    assert np.isnan(auroc([0.1, 0.2], [1, 1]))


def test_bootstrap_is_deterministic_and_brackets_the_mean() -> None:
    groups: list[object] = [1.0, 2.0, 3.0, 4.0, 5.0]

    def mean(g: object) -> float:
        return float(np.mean(g))  # type: ignore[call-overload]

    a = bootstrap_interval(groups, mean, n_boot=500, seed=3)
    assert a == bootstrap_interval(groups, mean, n_boot=500, seed=3)
    assert a[0] < 3.0 < a[1]


def test_confusion_matrix() -> None:
    m = confusion_matrix([0, 1, 1, 2], [0, 1, 2, 2], 3)
    assert m.tolist() == [[1, 0, 0], [0, 1, 0], [0, 1, 1]]
