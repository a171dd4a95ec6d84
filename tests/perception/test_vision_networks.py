"""The vision networks: each trains on a tiny rendered set, streams like its batch form,
fails safe on bad frames, saves and loads, and runs through the ablation and the CLI."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("pymunk")

from click.testing import CliRunner  # noqa: E402

from perception import Segmenter, load_segmenter  # noqa: E402
from perception._config import NetworkConfig  # noqa: E402
from perception._network import online_logits  # noqa: E402
from perception._vision_experiment import (  # noqa: E402
    VisionSettings,
    ablation_table,
    louo_vision,
    train_vision,
)
from perception._vision_net import (  # noqa: E402
    EdSkResNet,
    VisionSegmenter,
    build_vision_model,
    frame_features,
    frame_logits,
    load_vision_model,
    save_vision_model,
    train_frames,
)
from perception.commands import group  # noqa: E402
from perception.synthetic import generate_benchmark  # noqa: E402
from perception.vision import (  # noqa: E402
    NETWORKS,
    Observation,
    VisionConfig,
    VisionTrial,
    enhanced_frames,
    kinematic_windows,
    save_dataset,
)
from verify.proxy.camera import render_trial  # noqa: E402

torch.set_num_threads(1)
SIZE = 32
TINY = VisionSettings(epochs=1, tifc_epochs=2, widths=(4, 8), window=4, hidden=8, n_boot=5,
                      kernel=3)


@pytest.fixture(scope="module")
def trials() -> tuple[VisionTrial, ...]:
    raw = generate_benchmark(seed=2, n_users=3, trials_per_user=1)
    short = [replace(t, features=t.features[:40], labels=t.labels[:40]) for t in raw]
    return tuple(render_trial(t, camera_seed=1, size=SIZE, source="tiny") for t in short)


def _cfg(name: str) -> VisionConfig:
    return VisionConfig(name, image_size=SIZE, widths=(4, 8), window=4, hidden=8)


def _model(name: str) -> object:
    tifc = NetworkConfig(feature_dim=8, kernel=3) if name == "EdSkResNet" else None
    return build_vision_model(_cfg(name), tifc, seed=0)


@pytest.mark.parametrize("name", NETWORKS)
def test_each_network_trains_a_few_steps_and_the_loss_falls(
    name: str, trials: tuple[VisionTrial, ...]
) -> None:
    tr = trials[0]
    enh, win = enhanced_frames(tr.frames), kinematic_windows(tr.kinematics, 4)
    model = _model(name)
    losses = train_frames(model, enh, win, tr.labels, epochs=4, lr=1e-2, batch=8,  # type: ignore[arg-type]
                          seed=0)
    assert len(losses) == 4 and all(np.isfinite(losses))
    assert losses[-1] < losses[0]


@pytest.mark.parametrize("name", NETWORKS)
def test_streaming_equals_the_batch_form(name: str, trials: tuple[VisionTrial, ...]) -> None:
    tr = trials[1]
    model = _model(name)
    enh, win = enhanced_frames(tr.frames), kinematic_windows(tr.kinematics, 4)
    seg = VisionSegmenter(model)  # type: ignore[arg-type]
    assert isinstance(seg, Segmenter) and seg.feature_dim == 9
    online = np.array([seg.step_logits(tr.frames[i], tr.kinematics[i]) for i in range(20)])
    if isinstance(model, EdSkResNet):
        expect = online_logits(model.tifc, frame_features(model, enh[:20], win[:20]))
    else:
        expect = frame_logits(model, enh[:20], win[:20])  # type: ignore[arg-type]
    np.testing.assert_allclose(online, expect, atol=1e-4)


def test_bad_frames_give_invalid_estimates_and_leave_the_history(
    trials: tuple[VisionTrial, ...]
) -> None:
    tr = trials[0]
    seg = VisionSegmenter(_model("EdSkResNet"))  # type: ignore[arg-type]
    good = [seg.update(Observation(tr.frames[i], tr.kinematics[i]), 0.1 * i) for i in range(3)]
    assert all(e.valid for e in good)
    kin_nan = tr.kinematics[3].copy()
    kin_nan[0] = np.nan
    bad = [
        seg.update(Observation(tr.frames[3], kin_nan), 0.3),
        seg.update(Observation(tr.frames[3][:10], tr.kinematics[3]), 0.3),
        seg.update(Observation(np.full((SIZE, SIZE, 3), np.nan), tr.kinematics[3]), 0.3),
        seg.update(Observation(tr.frames[3], tr.kinematics[3]), 0.2),  # time goes back
        seg.update(tr.kinematics[3], 0.3),  # an image network needs the image
    ]
    assert not any(e.valid for e in bad)
    assert all(e.reason for e in bad)
    after = seg.update(Observation(tr.frames[3], tr.kinematics[3]), 0.3)
    ref = VisionSegmenter(seg.model)
    for i in range(3):
        ref.update(Observation(tr.frames[i], tr.kinematics[i]), 0.1 * i)
    assert after.probs == pytest.approx(ref.update(Observation(tr.frames[3], tr.kinematics[3]),
                                                   0.3).probs)
    kclass = VisionSegmenter(_model("kClass"))  # type: ignore[arg-type]
    assert kclass.update(tr.kinematics[0], 0.0).valid


@pytest.mark.parametrize("name", ["kClass", "EdSkResNet"])
def test_save_load_and_load_segmenter(name: str, tmp_path: Path,
                                      trials: tuple[VisionTrial, ...]) -> None:
    model = _model(name)
    path = tmp_path / f"{name}.pt"
    save_vision_model(model, path)  # type: ignore[arg-type]
    back = load_vision_model(path)
    assert back.cfg == model.cfg  # type: ignore[attr-defined]
    seg = load_segmenter(str(path))
    assert isinstance(seg, VisionSegmenter)
    tr = trials[0]
    a = VisionSegmenter(model).update(Observation(tr.frames[0], tr.kinematics[0]), 0.0)  # type: ignore[arg-type]
    assert seg.update(Observation(tr.frames[0], tr.kinematics[0]), 0.0).probs == \
        pytest.approx(a.probs)


def test_ablation_runs_every_network_with_lookahead(trials: tuple[VisionTrial, ...]) -> None:
    settings = replace(TINY, extra_lookaheads=(0.5,))
    report = louo_vision(trials, NETWORKS, settings)
    assert report["networks"] == [*NETWORKS, "EdSkResNet@0.5s"]
    for name in report["networks"]:
        for form in ("online", "offline"):
            pooled = report["results"][name][form]["pooled"]
            assert 0.0 <= pooled["accuracy"] <= 100.0
            assert set(report["results"][name][form]["per_user"]) == {"0", "1", "2"}
    # per-frame networks are causal: one computation for both forms
    same = report["results"]["sResNet"]
    assert json.dumps(same["online"], sort_keys=True) == json.dumps(same["offline"], sort_keys=True)
    assert report["sources"] == sorted({t.source for t in trials})
    table = ablation_table(report)
    assert "| EdSkResNet@0.5s | online |" in table and "93.37" in table and "87.29" in table
    json.dumps(report, allow_nan=True)


def test_train_vision_and_the_cli(tmp_path: Path, trials: tuple[VisionTrial, ...]) -> None:
    model = train_vision(trials, "EdSkResNet", TINY, calibration_user=2)
    assert isinstance(model, EdSkResNet) and model.cfg.temperature > 0
    data = tmp_path / "tiny.npz"
    save_dataset(trials, data)
    runner = CliRunner()
    out = tmp_path / "ev"
    res = runner.invoke(group, ["eval", "--network", "kClass,EdSkResNet", "--data", str(data),
                                "--frame-epochs", "1", "--epochs", "2", "--kernel", "3",
                                "--n-boot", "5", "--out-dir", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    report = json.loads((out / "results.json").read_text())
    assert report["networks"] == ["kClass", "EdSkResNet"]
    res = runner.invoke(group, ["train", "--network", "kClass", "--data", str(data), "--out",
                                str(tmp_path / "k.pt"), "--frame-epochs", "1", "--no-progress"])
    assert res.exit_code == 0, res.output
    assert isinstance(load_segmenter(str(tmp_path / "k.pt")), VisionSegmenter)
    res = runner.invoke(group, ["eval", "--network", "ResNet34", "--data", str(data)])
    assert res.exit_code != 0 and "ResNet34" in res.output
    res = runner.invoke(group, ["eval", "--network", "kClass"])
    assert res.exit_code != 0 and "--data" in res.output


def test_kinematic_eval_with_lookahead_labels(tmp_path: Path) -> None:
    runner = CliRunner()
    args = ["eval", "--users", "3", "--trials", "1", "--epochs", "2", "--forms", "online",
            "--n-boot", "5", "--no-progress"]
    res = runner.invoke(group, [*args, "--lookahead", "1.0", "--out-dir", str(tmp_path / "a")])
    assert res.exit_code == 0, res.output
    ahead = json.loads((tmp_path / "a" / "results.json").read_text())
    res = runner.invoke(group, [*args, "--out-dir", str(tmp_path / "b")])
    now = json.loads((tmp_path / "b" / "results.json").read_text())
    assert (ahead["lookahead_s"], now["lookahead_s"]) == (1.0, 0.0)
    assert ahead["online"]["pooled"] != now["online"]["pooled"]
    res = runner.invoke(group, [*args, "--lookahead", "0.5,1.0"])
    assert res.exit_code != 0 and "one look-ahead" in res.output


def test_a_vision_network_films_the_closed_loop() -> None:
    from automaton import load
    from verify.proxy.camera import CameraSegmenter
    from verify.proxy.episodes import EXPERIMENT, Surgeon, run_episode

    spec = load("specs/pick_and_place.yaml")
    seg = CameraSegmenter(VisionSegmenter(_model("EdSkResNet")))  # type: ignore[arg-type]
    surgeon = Surgeon.draw(user=0, population=EXPERIMENT)
    runs = [run_episode(spec, surgeon, segmenter=seg, max_time=3.0) for _ in range(2)]
    alphas = [[tk.alpha for tk in ep.ticks] for ep in runs]
    assert alphas[0] == alphas[1]  # reset between episodes: the same run twice
    assert len(alphas[0]) >= 20 and all(0.0 < a <= 1.0 for a in alphas[0])
    assert len(set(alphas[0])) > 1  # the readings follow the filmed scene
    assert not seg.update(np.zeros(9), 0.0).valid  # without the scene: no frame
