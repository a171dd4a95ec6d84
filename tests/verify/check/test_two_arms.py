"""The two-arm spec: checked (the coordinator keeps the arms from grasping at once, and a
coordinator that frees the zone too early is caught), fuzzed and reported end to end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from automaton import load, loads
from tests.paths import ROOT, TWO_ARMS
from verify.check.checker import check
from verify.report import validate


def _taskvet(*args: str) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("taskvet")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=600)


def test_every_property_of_the_two_arms_holds() -> None:
    spec = load(TWO_ARMS)
    assert [c.name for c in spec.components] == ["coordinator", "left", "right"]
    assert not any(c.environment for c in spec.components)
    statuses = {r.name: r.status for r in check(spec).results}
    assert set(statuses.values()) == {"holds"}, statuses


def test_a_coordinator_that_frees_the_zone_under_a_grasp_is_caught() -> None:
    text = TWO_ARMS.read_text().replace(
        'when: "not (prev(left.state) in [GTR, G])"}', 'when: "not (prev(left.state) in [GTR])"}'
    )
    results = {r.name: r for r in check(loads(text, "early_free.yaml")).results}
    caught = results["one_arm_grasps_at_a_time"]
    assert caught.status == "fails" and caught.counterexample is not None
    last = caught.counterexample.steps[-1]
    assert last["outputs"]["left.state"] == last["outputs"]["right.state"] == "G"


def test_the_two_arms_are_fuzzed_and_reported(tmp_path: Path) -> None:
    fuzz = _taskvet("fuzz", str(TWO_ARMS), "--budget", "300", "--seed", "2", "--json",
                    str(tmp_path / "fuzz.json"), "--out", str(tmp_path / "fuzz"))
    assert fuzz.returncode == 0, fuzz.stdout + fuzz.stderr
    campaign = json.loads((tmp_path / "fuzz.json").read_text())
    assert campaign["traces"] == 300 and not campaign["violations"]
    coverage = campaign["coverage"]
    ticks = sum(coverage["states"].values())
    for component in ("coordinator", "left", "right"):  # each is somewhere on every tick
        assert sum(n for s, n in coverage["components"]["states"].items()
                   if s.startswith(f"{component}.")) == ticks
    assert coverage["components"]["transitions"]["left.grasp"] > 0
    assert "coordinator.give_left" in coverage["components"]["transitions"]
    out = tmp_path / "report"
    report = _taskvet("report", str(TWO_ARMS), "--out", str(out), "--no-mutants",
                      "--fuzz-budget", "100")
    assert report.returncode == 0, report.stdout + report.stderr
    data = json.loads((out / "report.json").read_text())
    validate(data)
    assert data["identification"]["spec"]["name"] == "two_arms"
    statuses = {p["name"]: p["status"] for p in data["properties"]}
    assert statuses["one_arm_grasps_at_a_time"] == "holds"
    assert set(statuses.values()) == {"holds"}, statuses
