"""The perception section: the deployed network measured on trials of its own world, with
where every trial came from; the synthetic benchmark only when no recorded trials are given."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import pytest

from tests.paths import ROOT
from tests.verify.report.conftest import HELD_OUT
from verify.report._perception import evaluate

pytest.importorskip("torch")

MODEL = ROOT / "models" / "tifc.pt"
ERROR_MODEL = ROOT / "models" / "tifc_error_model.json"


def _quiet(phase: str, done: float, total: float) -> None:
    pass


def test_the_shipped_network_is_measured_on_its_held_out_episodes(
    bundled: tuple[Path, dict[str, Any]],
) -> None:
    _, data = bundled
    p = data["perception"]
    assert p["status"] == "run" and "benchmark" not in p
    d = p["data"]
    assert d["kind"] == "recorded" and d["file"] == str(HELD_OUT)
    assert d["sha256"] == hashlib.sha256(HELD_OUT.read_bytes()).hexdigest()
    assert d["populations"] == [1] and d["users"] == [0, 1, 2, 3, 4, 5]
    assert d["sources"] == ["closed loop, perception models/tifc.pt, population 1, trials 0..3"]
    # the error model that taskvet risk uses names its own held-out trials, by file and digest
    provenance = json.loads(ERROR_MODEL.read_text())["source"]["data"]
    fitted_on = ROOT / provenance["file"]
    assert hashlib.sha256(fitted_on.read_bytes()).hexdigest() == provenance["sha256"]
    assert provenance["frames"] == sum(
        len(json.loads(line)["labels"]) for line in fitted_on.read_text().splitlines())
    assert sum(map(sum, p["confusion"])) == d["frames"]
    # in its own world the network reads most frames right, and is surer when it is right
    assert p["metrics"]["accuracy"] > 90 and p["metrics"]["invalid_frames"] == 0
    assert p["alpha"]["correct"] - p["alpha"]["wrong"] > 0.1


def test_the_page_says_where_the_trials_came_from(bundled: tuple[Path, dict[str, Any]]) -> None:
    out, _ = bundled
    html = (out / "index.html").read_text()
    section = html[html.index('<section id="s7">'):html.index('<section id="s8">')]
    assert str(HELD_OUT) in section and "population 1" in section
    assert "measured fairly only on held-out trials" not in section


def test_without_recorded_trials_the_synthetic_benchmark_says_so() -> None:
    p = evaluate(MODEL, seed=0, progress=_quiet)
    assert p["status"] == "run" and p["data"]["kind"] == "synthetic benchmark"
    assert p["data"]["file"] is None and p["benchmark"]["seed"] == 1000
    assert p["data"]["frames"] == p["benchmark"]["frames"] == sum(map(sum, p["confusion"]))
    assert "generate_benchmark(seed=1000" in p["data"]["sources"][0]


def test_recorded_trials_at_another_frame_rate_are_not_measured(tmp_path: Path) -> None:
    line = json.loads(HELD_OUT.read_text().splitlines()[0])
    line["fps"] = 25.0
    other = tmp_path / "fast.jsonl"
    other.write_text(json.dumps(line) + "\n")
    p = evaluate(MODEL, seed=0, progress=_quiet, data=other)
    assert p["status"] == "not run" and "25 fps" in p["reason"] and "10 fps" in p["reason"]


def test_unreadable_trials_are_a_reason_not_a_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.jsonl"
    bad.write_text("not json\n")
    p = evaluate(MODEL, seed=0, progress=_quiet, data=bad)
    assert p["status"] == "not run" and f"{bad}:1" in p["reason"]
