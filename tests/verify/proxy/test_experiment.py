"""The whole loop with the shipped network: delivery on fixed seeds, the experiment's JSON
across worker counts, a failed run saved and replayed to the same outcome, the command."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("pymunk")
pytest.importorskip("casadi")
pytest.importorskip("torch")

import perception
from automaton import load, read_trace
from tests.paths import ROOT, SPEC
from verify.cli import entry
from verify.proxy.episodes import EXPERIMENT, Surgeon, run_episode
from verify.proxy.experiment import run_experiment, wilson
from verify.proxy.replay import replay

MODEL = ROOT / "models" / "tifc.pt"
#: The thresholds chosen for the shipped network (models/tifc_eval/louo_tifc_loop.json).
CHOSEN = {"T_h": "0.93", "M_tol": "2.3"}


def _spec() -> Any:
    return load(SPEC, CHOSEN)


@pytest.fixture(scope="module")
def segmenter() -> perception.StreamingSegmenter:
    perception.set_threads(1)
    return perception.load_segmenter(str(MODEL))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_shipped_network_delivers_the_ring(
    seed: int, segmenter: perception.StreamingSegmenter
) -> None:
    ep = run_episode(_spec(), Surgeon.draw(user=seed, population=EXPERIMENT),
                     segmenter=segmenter, max_time=60.0)
    assert ep.delivered and ep.outcome.safe
    visited = ep.outcome.states_visited
    assert visited[0] == "I" and {"GTR", "G", "GTT", "R", "End"} <= set(visited)
    assert ep.misread_transitions == 0
    # the network reads the scene: it agrees with the script on most ticks, not all
    agree = sum(tk.action == tk.label for tk in ep.ticks) / len(ep.ticks)
    assert 0.6 < agree < 1.0


def test_the_json_is_the_same_for_any_number_of_workers(tmp_path: Path) -> None:
    spec = _spec()
    kw = {"runs": 2, "seed": 5, "max_time": 20.0}
    one = run_experiment(spec, str(MODEL), workers=1, out_dir=tmp_path / "a", **kw).to_json()
    two = run_experiment(spec, str(MODEL), workers=2, out_dir=tmp_path / "a", **kw).to_json()
    assert one.pop("seconds") >= 0 and two.pop("seconds") >= 0
    assert json.dumps(one, sort_keys=True) == json.dumps(two, sort_keys=True)
    s = one["summary"]
    assert set(s) >= {"runs", "success_rate", "success_interval", "unsafe_runs",
                      "misread_transitions_per_run", "ui_per_run", "err_per_run", "task_time",
                      "confidence", "baseline"}
    assert set(s["baseline"]) == set(s) - {"baseline"}
    assert s["baseline"]["success_rate"] == 1.0  # the script's own actions finish in 20 s
    assert [r["seed"] for r in one["runs"]] == [5, 6]
    assert one["sha256"] == spec.sha256
    chosen = json.loads((ROOT / "models" / "tifc_eval" / "louo_tifc_loop.json").read_text())
    assert {k: str(v) for k, v in chosen["thresholds"].items() if k in CHOSEN} == CHOSEN


def test_a_failed_run_is_saved_and_replays_to_the_same_outcome(
    tmp_path: Path, segmenter: perception.StreamingSegmenter
) -> None:
    # 6 s is too short for anyone to finish: the run fails and is saved
    res = run_experiment(_spec(), str(MODEL), runs=1, seed=3, max_time=6.0,
                         out_dir=tmp_path, baseline=False)
    run = res.runs[0]
    assert not run.delivered and run.trace == str(tmp_path / "run-3.jsonl")
    segmenter.reset()
    again = replay(_spec(), list(read_trace(run.trace)), segmenter=segmenter)
    o = again.outcome
    assert (o.ring_delivered, o.safe, o.states_visited, o.task_time) == (
        run.delivered, run.safe, run.states_visited, run.task_time)
    assert (o.min_clearance, o.min_clearance_between) == (
        run.min_clearance, run.min_clearance_between)


def test_wilson_interval() -> None:
    lo, hi = wilson(190, 200)
    assert 0.90 < lo < 0.95 < hi < 0.98
    assert wilson(0, 0) == (0.0, 1.0) and wilson(10, 10)[1] == 1.0


def test_the_command_writes_the_contract(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "e.json"
    code = entry([
        "experiment", str(SPEC), "--set", "T_h=0.93", "--model", str(MODEL), "--runs", "1",
        "--seed", "4",
        "--max-time", "5", "--out", str(tmp_path / "runs"), "--json", str(out),
        "--no-baseline",
    ])
    text = capsys.readouterr().out
    assert code == 0, text
    data = json.loads(out.read_text())
    assert list(data) == ["spec", "sha256", "model", "model_sha256", "seed", "seconds",
                          "summary", "runs"]
    assert data["summary"]["baseline"] is None and data["runs"][0]["trace"] is not None
    assert "taskvet replay" in text
    assert entry(["experiment", str(SPEC), "--model", str(tmp_path / "nope.pt")]) == 2
    assert "nope.pt" in capsys.readouterr().err


def test_episodes_start_at_the_first_user_and_trial_given(tmp_path: Path) -> None:
    """``--first-user`` keeps a data set's surgeons apart from another's (an error model's
    held-out users from the experiment's)."""
    out = tmp_path / "d.jsonl"
    code = entry(["episodes", str(SPEC), "--users", "1", "--trials", "1", "--first-user", "3",
                  "--first-trial", "2", "--population", "experiment", "--out", str(out)])
    assert code == 0
    (row,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert (row["user"], row["trial"], row["population"]) == (3, 2, EXPERIMENT)
    assert "users 3..3" in row["source"] and "trials 2..2" in row["source"]
    alone = run_episode(load(SPEC), Surgeon.draw(user=3, trial=2, population=EXPERIMENT))
    assert row["labels"][: len(alone.ticks)] == [t.label for t in alone.ticks][: len(row["labels"])]
