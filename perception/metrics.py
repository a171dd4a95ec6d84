"""Segmentation and calibration metrics, computed exactly as MS-TCN's ``eval.py`` does.

Segmentation (Farha & Gall 2019, ``eval.py``, itself adapted from Lea et al.'s TCN code):

* a *segment* is a maximal run of equal labels; runs of a *background* class are dropped
  (``bg_classes``, explicit; the pick-and-place task has none, so the default is empty). As in
  ``eval.py``, a segment's end is the index where the next run starts, and the last segment's
  end is ``len``: the version of ``eval.py`` after its 2020 fix (before it, the last segment
  ended at ``len - 1``, so a perfect prediction ending in a one-frame segment lost a hit).
* **accuracy**: correct frames / all frames, pooled over videos (x100).
* **edit**: ``(1 - levenshtein(P, Y) / max(|P|, |Y|)) * 100`` on the segment label sequences, per
  video, then averaged over videos.
* **F1@k**: each predicted segment is matched to the ground-truth segment of the same label with
  the highest IoU; it is a true positive if that IoU >= k and the ground-truth segment is not
  already hit, else a false positive; unmatched ground-truth segments are false negatives.
  tp/fp/fn are summed over videos, then ``F1 = 2PR/(P+R) * 100`` (0 when undefined).

Calibration: ECE with 15 equal-width bins on the top probability (alpha), temperature scaling
fitted by minimising the negative log-likelihood, the AUROC of alpha for telling correct from
wrong frames, and percentile bootstrap intervals over users.

Tutorial
--------
>>> from perception.metrics import segment_scores
>>> y = [[0, 0, 1, 1, 2, 2]]
>>> p = [[0, 0, 1, 2, 2, 2]]
>>> s = segment_scores(p, y)
>>> round(s.accuracy, 2), s.edit, s.f1[0.5]
(83.33, 100.0, 100.0)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = [
    "OVERLAPS",
    "SegmentScores",
    "apply_temperature",
    "auroc",
    "bootstrap_interval",
    "confusion_matrix",
    "edit_score",
    "expected_calibration_error",
    "f_score",
    "fit_temperature",
    "levenshtein",
    "reliability_bins",
    "segment_scores",
    "segments",
]

#: The IoU thresholds of F1@{10, 25, 50}.
OVERLAPS: tuple[float, ...] = (0.10, 0.25, 0.50)

_F = npt.NDArray[np.float64]


def segments(
    labels: Sequence[int] | npt.NDArray[np.integer], bg_classes: Sequence[int] = ()
) -> tuple[list[int], list[int], list[int]]:
    """Runs of equal labels as ``(labels, starts, ends)``, exactly as MS-TCN's fixed
    ``get_labels_start_end_time`` (background runs dropped; ends exclusive, the last is ``len``)."""
    seq = [int(v) for v in labels]
    labs: list[int] = []
    starts: list[int] = []
    ends: list[int] = []
    if not seq:
        return labs, starts, ends
    last = seq[0]
    if seq[0] not in bg_classes:
        labs.append(seq[0])
        starts.append(0)
    i = 0
    for i in range(len(seq)):
        if seq[i] != last:
            if seq[i] not in bg_classes:
                labs.append(seq[i])
                starts.append(i)
            if last not in bg_classes:
                ends.append(i)
            last = seq[i]
    if last not in bg_classes:
        ends.append(i + 1)
    return labs, starts, ends


def levenshtein(p: Sequence[int], y: Sequence[int], norm: bool = False) -> float:
    """Levenshtein distance of two label sequences; with ``norm``, the edit score in [0, 100]."""
    m, n = len(p), len(y)
    d = np.zeros((m + 1, n + 1))
    d[:, 0] = np.arange(m + 1)
    d[0, :] = np.arange(n + 1)
    for j in range(1, n + 1):
        for i in range(1, m + 1):
            if y[j - 1] == p[i - 1]:
                d[i, j] = d[i - 1, j - 1]
            else:
                d[i, j] = min(d[i - 1, j] + 1, d[i, j - 1] + 1, d[i - 1, j - 1] + 1)
    if norm:
        longest = max(m, n)
        return 100.0 if longest == 0 else float((1 - d[-1, -1] / longest) * 100)
    return float(d[-1, -1])


def edit_score(
    recognized: Sequence[int] | npt.NDArray[np.integer],
    ground_truth: Sequence[int] | npt.NDArray[np.integer],
    bg_classes: Sequence[int] = (),
) -> float:
    """Segmental edit score of one video, in [0, 100]."""
    p, _, _ = segments(recognized, bg_classes)
    y, _, _ = segments(ground_truth, bg_classes)
    return levenshtein(p, y, norm=True)


def f_score(
    recognized: Sequence[int] | npt.NDArray[np.integer],
    ground_truth: Sequence[int] | npt.NDArray[np.integer],
    overlap: float,
    bg_classes: Sequence[int] = (),
) -> tuple[float, float, float]:
    """``(tp, fp, fn)`` of one video at IoU threshold ``overlap`` (MS-TCN ``f_score``)."""
    p_label, p_start, p_end = segments(recognized, bg_classes)
    y_label, y_start, y_end = segments(ground_truth, bg_classes)
    tp = 0.0
    fp = 0.0
    hits = np.zeros(len(y_label))
    ys = np.asarray(y_start, dtype=np.float64)
    ye = np.asarray(y_end, dtype=np.float64)
    yl = np.asarray(y_label)
    for j in range(len(p_label)):
        if len(y_label) == 0:
            fp += 1
            continue
        inter = np.minimum(p_end[j], ye) - np.maximum(p_start[j], ys)
        union = np.maximum(p_end[j], ye) - np.minimum(p_start[j], ys)
        with np.errstate(divide="ignore", invalid="ignore"):
            iou = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
        iou = iou * (yl == p_label[j])
        idx = int(np.argmax(iou))
        if iou[idx] >= overlap and not hits[idx]:
            tp += 1
            hits[idx] = 1
        else:
            fp += 1
    fn = float(len(y_label) - hits.sum())
    return tp, fp, fn


@dataclass(frozen=True, slots=True)
class SegmentScores:
    """Accuracy, edit and F1@k (all in percent) over a set of videos."""

    accuracy: float
    edit: float
    f1: dict[float, float]
    n_videos: int
    n_frames: int

    def as_dict(self) -> dict[str, float]:
        """Flat JSON-friendly form: ``accuracy``, ``edit``, ``f1@10``, ``f1@25``, ``f1@50``."""
        out = {"accuracy": self.accuracy, "edit": self.edit}
        for k, v in self.f1.items():
            out[f"f1@{round(k * 100)}"] = v
        return out


def segment_scores(
    predictions: Sequence[Sequence[int] | npt.NDArray[np.integer]],
    ground_truths: Sequence[Sequence[int] | npt.NDArray[np.integer]],
    bg_classes: Sequence[int] = (),
    overlaps: Sequence[float] = OVERLAPS,
) -> SegmentScores:
    """Score videos as MS-TCN's ``eval.py``: accuracy pooled over frames, edit averaged over
    videos, F1 from tp/fp/fn pooled over videos."""
    if len(predictions) != len(ground_truths):
        raise ValueError(
            f"{len(predictions)} predictions for {len(ground_truths)} ground truths; "
            "pass one prediction per video"
        )
    correct = total = 0
    edit = 0.0
    tp = np.zeros(len(overlaps))
    fp = np.zeros(len(overlaps))
    fn = np.zeros(len(overlaps))
    for pred, gt in zip(predictions, ground_truths, strict=True):
        pa, ga = np.asarray(pred), np.asarray(gt)
        if pa.shape != ga.shape:
            raise ValueError(f"prediction of shape {pa.shape} for ground truth {ga.shape}")
        correct += int((pa == ga).sum())
        total += len(ga)
        edit += edit_score(pa, ga, bg_classes)
        for s, ov in enumerate(overlaps):
            a, b, c = f_score(pa, ga, ov, bg_classes)
            tp[s] += a
            fp[s] += b
            fn[s] += c
    f1: dict[float, float] = {}
    for s, ov in enumerate(overlaps):
        precision = tp[s] / (tp[s] + fp[s]) if tp[s] + fp[s] > 0 else 0.0
        recall = tp[s] / (tp[s] + fn[s]) if tp[s] + fn[s] > 0 else 0.0
        pr = precision + recall
        f1[ov] = float(2 * precision * recall / pr * 100) if pr > 0 else 0.0
    n = len(ground_truths)
    return SegmentScores(
        accuracy=100.0 * correct / total if total else 0.0,
        edit=edit / n if n else 0.0,
        f1=f1,
        n_videos=n,
        n_frames=total,
    )


def _softmax(logits: npt.ArrayLike) -> _F:
    z = np.asarray(logits, dtype=np.float64)
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    out: _F = e / e.sum(axis=-1, keepdims=True)
    return out


def apply_temperature(logits: npt.ArrayLike, temperature: float) -> _F:
    """Softmax of ``logits / temperature`` along the last axis."""
    return _softmax(np.asarray(logits, dtype=np.float64) / temperature)


def fit_temperature(logits: npt.ArrayLike, labels: npt.ArrayLike) -> float:
    """Temperature ``T > 0`` minimising the NLL of ``softmax(logits / T)`` (Guo et al. 2017).

    Golden-section search on ``log T`` in ``[log 0.05, log 20]``; deterministic.
    """
    z = np.asarray(logits, dtype=np.float64)
    y = np.asarray(labels, dtype=np.int64)

    def nll(log_t: float) -> float:
        p = apply_temperature(z, float(np.exp(log_t)))
        return float(-np.mean(np.log(np.clip(p[np.arange(len(y)), y], 1e-12, 1.0))))

    lo, hi = np.log(0.05), np.log(20.0)
    g = (np.sqrt(5) - 1) / 2
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = nll(a), nll(b)
    for _ in range(80):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = nll(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = nll(b)
    return float(np.exp((lo + hi) / 2))


def reliability_bins(
    confidence: npt.ArrayLike, correct: npt.ArrayLike, n_bins: int = 15
) -> tuple[_F, _F, npt.NDArray[np.int64]]:
    """Per-bin ``(mean confidence, accuracy, count)`` over ``n_bins`` equal-width bins on [0, 1].

    Bin ``b`` holds confidences in ``(b/n, (b+1)/n]`` (the first bin also holds 0). Empty bins
    have mean confidence and accuracy 0.
    """
    c = np.asarray(confidence, dtype=np.float64)
    k = np.asarray(correct, dtype=np.float64)
    idx = np.clip(np.ceil(c * n_bins).astype(np.int64) - 1, 0, n_bins - 1)
    count = np.bincount(idx, minlength=n_bins)
    conf_sum = np.bincount(idx, weights=c, minlength=n_bins)
    acc_sum = np.bincount(idx, weights=k, minlength=n_bins)
    safe = np.maximum(count, 1)
    return conf_sum / safe, acc_sum / safe, count.astype(np.int64)


def expected_calibration_error(
    confidence: npt.ArrayLike, correct: npt.ArrayLike, n_bins: int = 15
) -> float:
    """ECE = sum over bins of ``|bin| / N * |accuracy - confidence|`` (a fraction, not %)."""
    conf, acc, count = reliability_bins(confidence, correct, n_bins)
    n = count.sum()
    return float(np.sum(count / max(n, 1) * np.abs(acc - conf)))


def auroc(scores: npt.ArrayLike, positive: npt.ArrayLike) -> float:
    """Area under the ROC curve of ``scores`` for telling ``positive`` from the rest.

    The Mann-Whitney statistic with ties counted one half; ``nan`` if a class is empty.
    """
    s = np.asarray(scores, dtype=np.float64)
    pos = np.asarray(positive, dtype=bool)
    n_pos, n_neg = int(pos.sum()), int((~pos).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(s, kind="mergesort")
    ranks = np.empty(len(s))
    sorted_s = s[order]
    i = 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and sorted_s[j + 1] == sorted_s[i]:
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2 + 1
        i = j + 1
    return float((ranks[pos].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def bootstrap_interval(
    groups: Sequence[object],
    statistic: Callable[[Sequence[object]], float],
    n_boot: int = 1000,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic`` resampling ``groups`` (e.g. users)."""
    rng = np.random.default_rng(seed)
    n = len(groups)
    vals = []
    for _ in range(n_boot):
        pick = rng.integers(0, n, size=n)
        v = statistic([groups[i] for i in pick])
        if np.isfinite(v):
            vals.append(v)
    if not vals:
        return float("nan"), float("nan")
    lo, hi = np.percentile(vals, [(1 - level) / 2 * 100, (1 + level) / 2 * 100])
    return float(lo), float(hi)


def confusion_matrix(
    predicted: npt.ArrayLike, truth: npt.ArrayLike, n_classes: int
) -> npt.NDArray[np.int64]:
    """Counts ``m[i, j]`` of frames of true class ``i`` predicted as ``j``."""
    p = np.asarray(predicted, dtype=np.int64).reshape(-1)
    y = np.asarray(truth, dtype=np.int64).reshape(-1)
    m = np.bincount(y * n_classes + p, minlength=n_classes * n_classes)
    out: npt.NDArray[np.int64] = m.reshape(n_classes, n_classes).astype(np.int64)
    return out
