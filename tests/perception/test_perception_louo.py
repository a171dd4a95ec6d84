"""A 6-fold short leave-one-user-out run (fits in CI) and the commands."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

import itertools

import torch
from click.testing import CliRunner

from perception import generate_benchmark
from perception._experiment import Settings, louo, write_report
from perception.commands import group

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def short_run() -> dict[str, object]:
    data = generate_benchmark(seed=0, n_users=6, trials_per_user=4)
    report, _ = louo(data, Settings(epochs=60, forms=("online", "offline"), n_boot=100))
    return report


def test_six_folds_each_user_tests_once(short_run: dict[str, object]) -> None:
    folds = short_run["folds"]
    assert isinstance(folds, list) and len(folds) == 6
    assert sorted(f["test_user"] for f in folds) == list(range(6))
    for f in folds:
        assert f["calibration_user"] != f["test_user"]
        assert f["online"]["temperature"] > 0


def test_short_run_learns_and_reports_calibration(short_run: dict[str, object]) -> None:
    for form in ("online", "offline"):
        rep = short_run[form]
        assert isinstance(rep, dict)
        p = rep["pooled"]
        assert p["accuracy"] > 60.0  # chance is 12.5
        assert p["edit"] > 50.0 and p["f1@25"] > 50.0
        assert 0.0 <= p["ece"] <= 100.0
        assert p["alpha_correct"] > p["alpha_wrong"]
        assert p["auroc"] > 0.6
        lo, hi = rep["interval95"]["accuracy"]
        assert lo <= p["accuracy"] <= hi
        assert np.asarray(rep["confusion"]).sum() == sum(
            len(t.labels) for t in generate_benchmark(seed=0, n_users=6, trials_per_user=4)
        )


def test_report_files(short_run: dict[str, object], tmp_path: Path) -> None:
    files = write_report(short_run, tmp_path)
    back = json.loads((tmp_path / "results.json").read_text())
    assert back["online"]["pooled"]["accuracy"] == pytest.approx(
        short_run["online"]["pooled"]["accuracy"]  # type: ignore[index]
    )
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return
    names = {f.name for f in files}
    assert {"reliability_online.png", "confusion_online.png"} <= names
    assert all(f.stat().st_size > 1000 for f in files)


def test_train_and_stream_commands(tmp_path: Path) -> None:
    runner = CliRunner()
    model = tmp_path / "tifc.pt"
    res = runner.invoke(
        group,
        ["train", "--users", "3", "--trials", "2", "--epochs", "5", "--no-progress",
         "--out", str(model)],
    )
    assert res.exit_code == 0, res.output
    assert model.is_file()
    again = tmp_path / "again" / "tifc.pt"
    res = runner.invoke(
        group,
        ["train", "--users", "3", "--trials", "2", "--epochs", "5", "--no-progress",
         "--out", str(again)],
    )
    assert again.read_bytes() == model.read_bytes()  # same command, same bytes
    res = runner.invoke(group, ["synth", str(tmp_path / "data"), "--users", "1", "--trials", "1"])
    assert res.exit_code == 0, res.output
    feats = tmp_path / "data" / "user0_trial0.features.jsonl"
    lines = feats.read_text().splitlines()
    # corrupt the stream: a NaN frame, a short frame and a non-JSON line
    bad = json.loads(lines[3])
    bad["features"][0] = float("nan")
    lines[3] = json.dumps(bad)
    short = json.loads(lines[6])
    short["features"] = short["features"][:2]
    lines[6] = json.dumps(short)
    lines.insert(9, "{not json")
    feats.write_text("\n".join(lines) + "\n")
    out = tmp_path / "trace.jsonl"
    res = runner.invoke(group, ["stream", str(model), str(feats), "--out", str(out)])
    assert res.exit_code == 0, res.output
    trace = [json.loads(x) for x in out.read_text().splitlines()]
    assert len(trace) == len(lines)  # nothing dropped
    assert [s["alpha"] is None for s in trace].count(True) == 3
    assert trace[3]["alpha"] is None and "NaN" in trace[3]["_reason"]
    valid = [s for s in trace if s["alpha"] is not None]
    ts = [s["t"] for s in valid]
    assert all(b > a for a, b in itertools.pairwise(ts))
    assert all(s["action"] in {f"A0{i}" for i in range(1, 9)} for s in valid)
    assert all(0.0 <= s["alpha"] <= 1.0 for s in valid)
    # same command, same bytes
    out2 = tmp_path / "trace2.jsonl"
    runner.invoke(group, ["stream", str(model), str(feats), "-o", str(out2)])
    assert out.read_bytes() == out2.read_bytes()


def test_stream_missing_model_is_a_usage_error(tmp_path: Path) -> None:
    feats = tmp_path / "f.jsonl"
    feats.write_text('{"t": 0.0, "features": [0]}\n')
    res = CliRunner().invoke(group, ["stream", str(tmp_path / "nope.pt"), str(feats)])
    assert res.exit_code == 2
