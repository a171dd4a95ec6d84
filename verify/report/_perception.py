"""Section 7: a perception model's figures on held-out synthetic trials, streamed frame by frame.

The model is the one the supervisor would run (``perception.load_segmenter``, the causal online
form with its calibrated temperature); the trials come from the synthetic benchmark with a seed
the shipped model was not trained on, so every user in them is new to the model.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

#: Benchmark of the evaluation: seed offset (the shipped model trains on seed 0), size.
EVAL_SEED_OFFSET = 1000
EVAL_USERS = 3
EVAL_TRIALS = 2


def evaluate(
    model: Path, *, seed: int, progress: Callable[[str, float, float], None]
) -> dict[str, Any]:
    """Metrics, reliability diagram, confusion matrix and alpha on correct vs wrong frames."""
    from perception import ACTIONS, MissingExtraError, PerceptionError, load_segmenter
    from perception.metrics import (
        auroc,
        confusion_matrix,
        expected_calibration_error,
        reliability_bins,
        segment_scores,
    )
    from perception.synthetic import generate_benchmark

    base: dict[str, Any] = {"model": str(model)}
    if not model.exists():
        return {"status": "not run", "reason": f"no model file at {model}", **base}
    base["sha256"] = hashlib.sha256(model.read_bytes()).hexdigest()
    try:
        seg = load_segmenter(str(model))
    except (MissingExtraError, PerceptionError) as exc:
        return {"status": "not run", "reason": str(exc), **base}
    bench_seed = EVAL_SEED_OFFSET + seed
    trials = generate_benchmark(
        seed=bench_seed, n_users=EVAL_USERS, trials_per_user=EVAL_TRIALS, fps=seg.cfg.fps
    )
    preds, labels, alphas, invalid = [], [], [], 0
    index = {a: k for k, a in enumerate(ACTIONS)}
    for k, trial in enumerate(trials):
        progress("perception", k, len(trials))
        seg.reset()
        pred = np.zeros(len(trial.labels), dtype=np.int64)
        alpha = np.zeros(len(trial.labels))
        for i, (t, frame) in enumerate(zip(trial.times, trial.features, strict=True)):
            est = seg.update(frame, float(t))
            if est.valid and est.action is not None and est.alpha is not None:
                pred[i], alpha[i] = index[est.action], est.alpha
            else:  # an invalid estimate is wrong with confidence 0
                pred[i], alpha[i] = -1, 0.0
                invalid += 1
        preds.append(pred)
        labels.append(trial.labels)
        alphas.append(alpha)
    p, y, a = np.concatenate(preds), np.concatenate(labels), np.concatenate(alphas)
    ok = p == y
    scores = segment_scores(preds, labels).as_dict()
    conf, acc, count = reliability_bins(a, ok)
    n = len(ACTIONS)
    matrix = confusion_matrix(np.where(p < 0, 0, p), y, n)
    return {
        "status": "run",
        **base,
        "form": "online (causal, streamed frame by frame, calibrated temperature)",
        "temperature": float(seg.cfg.temperature),
        "benchmark": {
            "seed": bench_seed,
            "users": EVAL_USERS,
            "trials_per_user": EVAL_TRIALS,
            "frames": len(y),
            "fps": float(seg.cfg.fps),
        },
        "classes": list(ACTIONS),
        "metrics": {
            **{k: round(float(v), 4) for k, v in scores.items()},
            "ece": round(100 * expected_calibration_error(a, ok), 4),
            "auroc": round(float(auroc(a, ok)), 4),
            "invalid_frames": invalid,
        },
        "alpha": {
            "correct": round(float(a[ok].mean()), 4) if ok.any() else None,
            "wrong": round(float(a[~ok].mean()), 4) if (~ok).any() else None,
        },
        "reliability": {
            "confidence": [round(float(v), 6) for v in conf],
            "accuracy": [round(float(v), 6) for v in acc],
            "count": [int(v) for v in count],
        },
        "confusion": [[int(v) for v in row] for row in matrix],
    }
