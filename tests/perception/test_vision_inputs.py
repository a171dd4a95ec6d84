"""The vision inputs without torch: motion history, kinematic windows, look-ahead labels,
the data set file and the network config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from perception import PerceptionError
from perception.vision import (
    MotionHistory,
    VisionConfig,
    VisionTrial,
    enhanced_frame,
    enhanced_frames,
    kinematic_windows,
    load_dataset,
    motion_history,
    save_dataset,
    shift_labels,
)


def _frames(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, size=(n, 12, 12, 3), dtype=np.uint8)


def test_motion_history_fades_linearly_over_the_window_and_ignores_noise() -> None:
    mh = MotionHistory(window_s=1.0, fps=10.0)
    still = np.full((6, 6, 3), 100, np.uint8)
    moved = still.copy()
    moved[1, 1] = 250
    assert mh.update(still).max() == 0.0
    h = mh.update(moved)
    assert h[1, 1] == 1.0 and h[0, 0] == 0.0
    values = [float(mh.update(moved)[1, 1]) for _ in range(12)]
    assert values[:10] == pytest.approx([1 - k / 10 for k in range(1, 11)], abs=1e-6)
    assert values[-1] == 0.0
    noisy = still.copy()
    noisy[2, 2] += 3  # a few grey levels of sensor noise leave no history
    assert mh.update(noisy)[2, 2] == 0.0


def test_motion_history_is_causal_and_batch_equals_incremental() -> None:
    f = _frames(15)
    batch = motion_history(f, window_s=0.5, fps=10.0)
    mh = MotionHistory(window_s=0.5, fps=10.0)
    for i in range(15):
        assert np.array_equal(mh.update(f[i]), batch[i])
    changed = f.copy()
    changed[10:] = 0
    assert np.array_equal(motion_history(changed, 0.5, 10.0)[:10], batch[:10])
    mh.reset()
    assert mh.update(f[3]).max() == 0.0


def test_enhanced_frame_appends_the_quantised_history() -> None:
    img = _frames(1)[0]
    out = enhanced_frame(img, np.full((12, 12), 0.5, np.float32))
    assert out.shape == (12, 12, 4) and out.dtype == np.uint8
    assert np.array_equal(out[..., :3], img) and (out[..., 3] == 128).all()
    assert enhanced_frames(_frames(3)).shape == (3, 12, 12, 4)


def test_kinematic_windows_look_back_only_with_the_first_frame_repeated() -> None:
    x = np.arange(10, dtype=np.float32).reshape(5, 2)
    w = kinematic_windows(x, 3)
    assert w.shape == (5, 3, 2)
    assert w[0].tolist() == [[0, 1], [0, 1], [0, 1]]
    assert w[4].tolist() == [[4, 5], [6, 7], [8, 9]]


def test_shift_labels_looks_ahead_and_repeats_the_last() -> None:
    y = np.array([0, 0, 1, 1, 2], np.int64)
    assert shift_labels(y, 2).tolist() == [1, 1, 2, 2, 2]
    assert shift_labels(y, 0).tolist() == y.tolist()
    with pytest.raises(PerceptionError):
        shift_labels(y, -1)


def test_dataset_round_trip_and_bad_files(tmp_path: Path) -> None:
    trials = [
        VisionTrial(user=u, index=0, frames=_frames(4, u), labels=np.arange(4, dtype=np.int64),
                    kinematics=np.ones((4, 9), np.float32) * u, source=f"unit test {u}")
        for u in range(2)
    ]
    path = tmp_path / "d.npz"
    save_dataset(trials, path)
    back = load_dataset(path)
    assert [t.source for t in back] == ["unit test 0", "unit test 1"]
    assert all(np.array_equal(a.frames, b.frames) for a, b in zip(trials, back, strict=True))
    save_dataset(trials, tmp_path / "e.npz")
    assert (tmp_path / "e.npz").read_bytes() == path.read_bytes()
    with pytest.raises(PerceptionError, match="does not exist"):
        load_dataset(tmp_path / "missing.npz")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(PerceptionError, match="cannot read"):
        load_dataset(tmp_path / "bad.npz")
    with pytest.raises(PerceptionError, match="frames of shape"):
        VisionTrial(user=0, index=0, frames=_frames(3), labels=np.zeros(4, np.int64),
                    kinematics=np.zeros((4, 9), np.float32))


def test_vision_config_round_trip_and_errors() -> None:
    cfg = VisionConfig("skResNet", kinematic_mean=(0.0,) * 9, kinematic_std=(1.0,) * 9)
    assert VisionConfig.from_json(cfg.to_json()) == cfg
    assert (cfg.channels, VisionConfig("ResNet").channels, VisionConfig("kClass").channels) == (
        4, 3, 0)
    assert VisionConfig("kClass").uses_kinematics and not VisionConfig("sResNet").uses_kinematics
    with pytest.raises(PerceptionError, match="unknown"):
        VisionConfig("ResNet50")
    with pytest.raises(PerceptionError, match="unknown keys"):
        VisionConfig.from_json('{"network": "kClass", "depth": 3}')
    with pytest.raises(PerceptionError, match="kinematic_mean"):
        VisionConfig("kClass", kinematic_mean=(0.0,))
