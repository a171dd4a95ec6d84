"""Closed-loop episodes: labels from the script, determinism, snapshots, the trace that
replays them, the training data file."""

from __future__ import annotations

import json
from itertools import groupby
from pathlib import Path

import pytest

pytest.importorskip("pymunk")
pytest.importorskip("casadi")

from automaton import load
from perception import PerceptionError
from perception.synthetic import FEATURES, read_trials
from tests.paths import SPEC
from verify.proxy.episodes import EXPERIMENT, Episode, Surgeon, run_episode, write_dataset
from verify.proxy.replay import replay

ORDER = ("A01", "A02", "A03", "A04", "A05", "A06", "A07", "A08")


@pytest.fixture(scope="module")
def episode() -> Episode:
    return run_episode(load(SPEC), Surgeon.draw(user=1))  # missed grasp and a dropped ring


def test_the_script_labels_every_phase_and_the_ring_is_delivered(episode: Episode) -> None:
    assert episode.surgeon.events == ("dropped_ring", "missed_grasp")
    assert episode.delivered and episode.outcome.safe
    assert episode.outcome.states_visited == ("I", "GTR", "G", "GTT", "R", "End")
    runs = [k for k, _ in groupby(tk.label for tk in episode.ticks)]
    # the drop sends the surgeon back to the ring: A01-A03 twice, then the exchange
    assert runs == ["A01", "A02", "A03", "A01", "A02", "A03", *ORDER[3:]]
    # with the script as perception, every input is the label with alpha 1
    assert all(tk.action == tk.label and tk.alpha == 1.0 for tk in episode.ticks)
    assert episode.misread_transitions == 0 and episode.ui_entries == 0


def test_snapshots_and_features_agree(episode: Episode) -> None:
    for tk in episode.ticks:
        assert len(tk.features) == len(FEATURES)
        sc = tk.scene
        ms_x = sc.surgeon.tip[0] / 0.12 + 0.5
        assert tk.features[0] == pytest.approx(ms_x)
        assert tk.features[2] == sc.surgeon.jaw
        assert tk.features[8] == (1.0 if sc.ring_visible else 0.0)
        if sc.ring_holder == "assistant":
            assert sc.assistant.closed
    grasped = [tk for tk in episode.ticks if tk.label == "A05"]
    assert any(tk.scene.ring_holder == "assistant" for tk in grasped)
    # the jaw ramps: values strictly between open and closed occur
    assert any(0.0 < tk.scene.surgeon.jaw < 1.0 for tk in episode.ticks)


def test_tracker_loss_freezes_the_ring() -> None:
    s = next(Surgeon.draw(user=u) for u in range(20) if Surgeon.draw(user=u).tracker_lost)
    ep = run_episode(load(SPEC), s)
    lost = [tk for tk in ep.ticks if not tk.scene.ring_visible]
    assert lost and all(tk.features[8] == 0.0 for tk in lost)
    assert len({tk.features[6:8] for tk in lost}) == 1


def test_same_surgeon_same_episode_and_the_trace_replays_it(episode: Episode) -> None:
    again = run_episode(load(SPEC), Surgeon.draw(user=1))
    assert again.ticks == episode.ticks and again.samples == episode.samples
    r = replay(load(SPEC), [dict(s) for s in episode.samples], seed=episode.surgeon.user)
    assert r.records == episode.replay.records
    assert r.outcome.ring_delivered and r.outcome.states_visited == episode.outcome.states_visited
    other = Surgeon.draw(user=1, population=EXPERIMENT)
    assert other.style != episode.surgeon.style


def test_dataset_file(episode: Episode, tmp_path: Path) -> None:
    path = tmp_path / "d.jsonl"
    assert write_dataset([episode], path, source="test") == 1
    row = json.loads(path.read_text().splitlines()[0])
    assert row["source"] == "test" and row["user"] == 1 and row["fps"] == 10.0
    assert len(row["labels"]) == len(row["features"]) == len(episode.ticks)
    (trial,) = read_trials(path)
    assert trial.user == 1 and trial.events == episode.surgeon.events
    assert [ORDER[k] for k in trial.labels] == [tk.label for tk in episode.ticks]
    assert trial.features.shape == (len(episode.ticks), len(FEATURES))
    assert float(trial.features[0, 0]) == pytest.approx(episode.ticks[0].features[0], abs=1e-6)


@pytest.mark.parametrize(("line", "why"), [
    ("{", r"bad.jsonl:1: not JSON"),
    ('{"user": 0, "trial": 0, "fps": 10, "labels": ["A09"], "features": [[0]]}', "'labels'"),
    ('{"user": 0, "trial": 0, "fps": 10, "labels": ["A01"], "features": [[0]]}', "'features'"),
    ('{"user": "a", "trial": 0}', "'user'"),
])
def test_bad_dataset_lines_say_where(tmp_path: Path, line: str, why: str) -> None:
    path = tmp_path / "bad.jsonl"
    path.write_text(line + "\n")
    with pytest.raises(PerceptionError, match=why):
        read_trials(path)


def test_perception_trains_on_a_recorded_file(episode: Episode, tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from click.testing import CliRunner

    from perception.commands import group

    other = run_episode(load(SPEC), Surgeon.draw(user=2))
    data = tmp_path / "d.jsonl"
    write_dataset([episode, other], data, source="test")
    model = tmp_path / "m.pt"
    res = CliRunner().invoke(group, ["train", "--epochs", "1", "--data", str(data),
                                     "--out", str(model), "--no-progress"])
    assert res.exit_code == 0, res.output
    assert model.is_file() and "saved tifc" in res.output
    one = tmp_path / "one.jsonl"
    write_dataset([episode], one, source="test")
    res = CliRunner().invoke(group, ["train", "--epochs", "1", "--data", str(one),
                                     "--out", str(model), "--no-progress"])
    assert res.exit_code != 0 and "need at least 2" in str(res.exception or res.output)
