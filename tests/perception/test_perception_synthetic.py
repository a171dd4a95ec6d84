"""The synthetic benchmark and the motion model."""

from __future__ import annotations

import hashlib
import itertools
from pathlib import Path

import numpy as np

from perception import ACTIONS, FEATURES, generate_benchmark
from perception.motion import UserStyle, reach, sample_styles
from perception.synthetic import write_features_jsonl


def _digest(seed: int) -> str:
    h = hashlib.sha256()
    for t in generate_benchmark(seed=seed, n_users=3, trials_per_user=2):
        h.update(t.features.tobytes())
        h.update(t.labels.tobytes())
    return h.hexdigest()


def test_deterministic_by_seed() -> None:
    assert _digest(1) == _digest(1)
    assert _digest(1) != _digest(2)


def test_same_command_same_bytes(tmp_path: Path) -> None:
    t = generate_benchmark(seed=0, n_users=2, trials_per_user=1)[0]
    write_features_jsonl(t, tmp_path / "a.jsonl")
    write_features_jsonl(generate_benchmark(0, 2, 1)[0], tmp_path / "b.jsonl")
    assert (tmp_path / "a.jsonl").read_bytes() == (tmp_path / "b.jsonl").read_bytes()


def test_shapes_and_all_eight_actions() -> None:
    trials = generate_benchmark(seed=0)
    assert len(trials) == 6 * 8
    for t in trials:
        assert t.features.shape == (len(t.labels), len(FEATURES))
        assert t.features.dtype == np.float32
        assert np.all(np.isfinite(t.features))
        assert 80 < len(t.labels) < 600  # about 20 s at 10 fps
        assert t.labels[0] == 0 and t.labels[-1] == len(ACTIONS) - 1
    counts = np.bincount(np.concatenate([t.labels for t in trials]), minlength=8)
    assert np.all(counts > 0)


def test_hard_cases_occur() -> None:
    trials = generate_benchmark(seed=0)
    events = {e for t in trials for e in t.events}
    assert {"missed_grasp", "drop_ms", "drop_as", "tracker_lost", "idle"} <= events
    # a dropped ring repeats actions out of the usual order (A03 -> A01, A06 -> A04)
    for t in trials:
        order = [int(t.labels[0])] + [
            int(b) for a, b in zip(t.labels[:-1], t.labels[1:], strict=True) if a != b
        ]
        if "drop_ms" in t.events:
            assert any(b < a for a, b in itertools.pairwise(order))
    lost = next(t for t in trials if "tracker_lost" in t.events)
    assert (lost.features[:, FEATURES.index("ring_visible")] == 0).any()


def test_users_differ() -> None:
    styles = sample_styles(6, seed=0)
    assert len({round(s.speed, 4) for s in styles}) == 6
    trials = generate_benchmark(seed=0)
    mean_len = [np.mean([len(t.labels) for t in trials if t.user == u]) for u in range(6)]
    assert max(mean_len) > 1.3 * min(mean_len)  # speed differs visibly


def test_reach_ends_near_goal_and_is_deterministic() -> None:
    style = UserStyle(speed=0.3, curvature=0.2, tremor=0.001, hesitation=1.0, grip_time=0.5)
    a = reach((0, 0), (0.5, 0.5), style, np.random.default_rng(4))
    b = reach((0, 0), (0.5, 0.5), style, np.random.default_rng(4))
    assert np.array_equal(a, b)
    assert np.linalg.norm(a[-1] - (0.5, 0.5)) < 0.02
    assert np.linalg.norm(a[0]) < 0.02
    # a curved path leaves the straight line
    offset = np.abs(a[:, 0] - a[:, 1]).max()
    assert offset > 0.05
