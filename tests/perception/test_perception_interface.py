"""The typed interface: Estimate, Segmenter, invalid frames, import without torch."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from perception import (
    ACTIONS,
    Estimate,
    MissingExtraError,
    NetworkConfig,
    PerceptionError,
    ReplaySegmenter,
    Segmenter,
)

ROOT = Path(__file__).resolve().parents[2]


def test_estimate_is_frozen_and_slotted() -> None:
    est = Estimate.from_probs(0.5, [0.1, 0.6, 0.3, 0, 0, 0, 0, 0])
    assert est.action == "A02"
    assert est.alpha == pytest.approx(0.6)
    assert est.valid and est.reason == ""
    with pytest.raises(dataclasses.FrozenInstanceError):
        est.alpha = 0.1  # type: ignore[misc]
    assert not hasattr(est, "__dict__")


def test_trace_sample_matches_supervisor_format() -> None:
    est = Estimate.from_probs(0.3, [0, 0, 0, 0.91, 0.09, 0, 0, 0])
    assert est.to_trace() == {"t": 0.3, "action": "A04", "alpha": pytest.approx(0.91)}
    bad = Estimate.invalid(0.4, "features contain NaN")
    line = json.loads(json.dumps(bad.to_trace()))
    assert line["alpha"] is None and line["action"] is None and "NaN" in line["_reason"]


def test_replay_segmenter_is_a_segmenter() -> None:
    seg = ReplaySegmenter([("A01", 0.9), ("A03", 0.6)], feature_dim=3)
    assert isinstance(seg, Segmenter)
    assert seg.update([0, 0, 0], 0.0).action == "A01"
    assert seg.update([0, 0, 0], 0.1).action == "A03"
    assert seg.update([0, 0, 0], 0.2).action == "A03"  # repeats the last one
    seg.reset()
    assert seg.update([0, 0, 0], 0.0).action == "A01"


@pytest.mark.parametrize(
    ("features", "t", "needle"),
    [
        ([0.0, 1.0], 1.0, "shape"),
        ([[0.0, 1.0, 2.0]], 1.0, "shape"),
        ([0.0, float("nan"), 2.0], 1.0, "NaN or inf at indices [1]"),
        ([0.0, 1.0, float("inf")], 1.0, "NaN or inf at indices [2]"),
        (["a", "b", "c"], 1.0, "not numeric"),
        ([0.0, 1.0, 2.0], float("nan"), "not finite"),
        ([0.0, 1.0, 2.0], 0.0, "does not increase"),
        ([0.0, 1.0, 2.0], "soon", "not a number"),
    ],
)
def test_bad_frames_give_invalid_estimates(features: object, t: object, needle: str) -> None:
    seg = ReplaySegmenter([("A01", 0.9), ("A02", 0.8)], feature_dim=3)
    assert seg.update([0.0, 0.0, 0.0], 0.0).valid
    est = seg.update(features, t)  # type: ignore[arg-type]
    assert not est.valid
    assert est.action is None and est.alpha is None and est.probs == ()
    assert needle in est.reason
    # the bad frame did not consume the script: the next good frame gets the next estimate
    assert seg.update([0.0, 0.0, 0.0], 5.0).action == "A02"


def test_replay_rejects_bad_script() -> None:
    with pytest.raises(PerceptionError, match="A09"):
        ReplaySegmenter([("A09", 0.5)], feature_dim=3)
    with pytest.raises(PerceptionError, match=r"1\.5"):
        ReplaySegmenter([("A01", 1.5)], feature_dim=3)


def test_config_errors_echo_the_value() -> None:
    with pytest.raises(PerceptionError, match="feature_dim=0"):
        NetworkConfig(feature_dim=0)
    with pytest.raises(PerceptionError, match="'lstm'"):
        NetworkConfig(feature_dim=3, kind="lstm")
    cfg = NetworkConfig(feature_dim=4, feature_mean=(0, 1, 2, 3), feature_std=(1, 1, 1, 1))
    assert NetworkConfig.from_json(cfg.to_json()) == cfg
    with pytest.raises(PerceptionError, match="unknown keys"):
        NetworkConfig.from_json('{"feature_dim": 3, "depth": 9}')


def test_receptive_field_is_thesis_eq_3_8() -> None:
    assert NetworkConfig(feature_dim=3, kernel=10).receptive_field == 64  # 2(2(10-1)+10-1)+10
    assert NetworkConfig(feature_dim=3, kernel=20).receptive_field == 7 * 20 - 6


def test_actions_are_table_5_1() -> None:
    assert tuple(f"A0{i}" for i in range(1, 9)) == ACTIONS


def test_import_without_torch_gives_interface_and_install_hint() -> None:
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import perception, perception.metrics, perception.synthetic, perception.commands\n"
        "assert perception.Estimate and perception.Segmenter\n"
        "perception.generate_benchmark(seed=0, n_users=2, trials_per_user=1)\n"
        "try:\n"
        "    perception.load_segmenter('models/tifc.pt')\n"
        "except perception.MissingExtraError as e:\n"
        "    print(e)\n"
        "try:\n"
        "    perception.TiFC\n"
        "except perception.MissingExtraError as e:\n"
        "    print('lazy', e)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout
    assert "pip install 'taskvet[perception]'" in out
    assert "lazy" in out
    assert issubclass(MissingExtraError, ImportError)


def test_command_group_has_train_eval_stream() -> None:
    from perception.commands import group

    assert group.name == "perception"
    assert {"train", "eval", "stream"} <= set(group.commands)
