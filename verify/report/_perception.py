"""Section 7: a perception model's figures on held-out trials, streamed frame by frame.

The model is the one the supervisor would run (``perception.load_segmenter``, the causal online
form with its calibrated temperature). The trials are either recorded ones (``data``: JSON Lines
as ``taskvet episodes`` writes them, e.g. the proxy's closed-loop episodes of held-out surgeons
that ``models/tifc.pt`` was never trained on, ``models/tifc_eval/heldout_episodes.jsonl``), or
else the synthetic benchmark with a seed no shipped model was trained on. Either way the section
records where its trials came from (file and sha256, or generator and seed): a network is only
measured fairly on trials of the world it was trained in.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Benchmark of the evaluation: seed offset (the shipped model trains on seed 0), size.
EVAL_SEED_OFFSET = 1000
EVAL_USERS = 3
EVAL_TRIALS = 2


def _recorded(data: Path, trials: Sequence[Any]) -> dict[str, Any]:
    """Where recorded trials came from: the file, its digest and each line's ``source``."""
    sources: list[str] = []
    populations: set[int] = set()
    for line in data.read_text(encoding="utf-8").splitlines():
        if line.strip():
            raw = json.loads(line)
            if isinstance(raw.get("source"), str) and raw["source"] not in sources:
                sources.append(raw["source"])
            if isinstance(raw.get("population"), int):
                populations.add(raw["population"])
    return {
        "kind": "recorded",
        "file": str(data),
        "sha256": hashlib.sha256(data.read_bytes()).hexdigest(),
        "trials": len(trials),
        "users": sorted({int(t.user) for t in trials}),
        "populations": sorted(populations),
        "sources": sources,
    }


def _synthetic(seed: int, trials: Sequence[Any]) -> dict[str, Any]:
    return {
        "kind": "synthetic benchmark",
        "file": None,
        "sha256": None,
        "trials": len(trials),
        "users": sorted({int(t.user) for t in trials}),
        "populations": [],
        "sources": [f"perception.synthetic.generate_benchmark(seed={seed}, "
                    f"n_users={EVAL_USERS}, trials_per_user={EVAL_TRIALS})"],
    }


def evaluate(
    model: Path,
    *,
    seed: int,
    progress: Callable[[str, float, float], None],
    data: Path | None = None,
) -> dict[str, Any]:
    """Metrics, reliability diagram, confusion matrix and alpha on correct vs wrong frames,
    on the recorded trials in ``data`` or, without it, on the held-out synthetic benchmark."""
    from perception import MissingExtraError, PerceptionError, load_segmenter
    from perception.synthetic import generate_benchmark, read_trials

    base: dict[str, Any] = {"model": str(model)}
    if not model.exists():
        return {"status": "not run", "reason": f"no model file at {model}", **base}
    base["sha256"] = hashlib.sha256(model.read_bytes()).hexdigest()
    try:
        seg = load_segmenter(str(model))
        recorded = read_trials(data) if data is not None else None
    except (MissingExtraError, PerceptionError) as exc:
        return {"status": "not run", "reason": str(exc), **base}
    fps = float(seg.cfg.fps)
    bench_seed = EVAL_SEED_OFFSET + seed
    if data is not None and recorded is not None:
        trials: Sequence[Any] = recorded
        other = sorted({float(t.fps) for t in trials if float(t.fps) != fps})
        if other:
            return {"status": "not run", **base, "reason": (
                f"{data}: trials at {', '.join(f'{f:g}' for f in other)} fps, the model reads "
                f"{fps:g} fps")}
        source = _recorded(data, trials)
    else:
        trials = generate_benchmark(
            seed=bench_seed, n_users=EVAL_USERS, trials_per_user=EVAL_TRIALS, fps=fps
        )
        source = _synthetic(bench_seed, trials)
    streamed = _stream(seg, trials, progress)
    out: dict[str, Any] = {
        "status": "run",
        **base,
        "form": "online (causal, streamed frame by frame, calibrated temperature)",
        "temperature": float(seg.cfg.temperature),
        "data": {**source, "frames": len(streamed.labels), "fps": fps},
    }
    if recorded is None:
        out["benchmark"] = {"seed": bench_seed, "users": EVAL_USERS,
                            "trials_per_user": EVAL_TRIALS, "frames": len(streamed.labels),
                            "fps": fps}
    return {**out, **_figures(streamed)}


class _Streamed:
    """The network's reading of every frame: predicted class (-1 invalid), alpha, truth."""

    def __init__(self) -> None:
        self.preds: list[Any] = []
        self.alphas: list[Any] = []
        self.truths: list[Any] = []
        self.invalid = 0

    @property
    def labels(self) -> Any:
        return np.concatenate(self.truths)


def _stream(
    seg: Any, trials: Sequence[Any], progress: Callable[[str, float, float], None]
) -> _Streamed:
    from perception import ACTIONS

    index = {a: k for k, a in enumerate(ACTIONS)}
    out = _Streamed()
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
                out.invalid += 1
        out.preds.append(pred)
        out.truths.append(np.asarray(trial.labels))
        out.alphas.append(alpha)
    return out


def _figures(s: _Streamed) -> dict[str, Any]:
    from perception import ACTIONS
    from perception.metrics import (
        auroc,
        confusion_matrix,
        expected_calibration_error,
        reliability_bins,
        segment_scores,
    )

    p, y, a = np.concatenate(s.preds), s.labels, np.concatenate(s.alphas)
    ok = p == y
    scores = segment_scores(s.preds, s.truths).as_dict()
    conf, acc, count = reliability_bins(a, ok)
    matrix = confusion_matrix(np.where(p < 0, 0, p), y, len(ACTIONS))
    return {
        "classes": list(ACTIONS),
        "metrics": {
            **{k: round(float(v), 4) for k, v in scores.items()},
            "ece": round(100 * expected_calibration_error(a, ok), 4),
            "auroc": round(float(auroc(a, ok)), 4),
            "invalid_frames": s.invalid,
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
