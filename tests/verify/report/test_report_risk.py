"""ISO 14971 in the spec and the report: the risk matrix (every mistake at FILE:LINE:COL),
probabilities as an input ("not estimated" by default), residual risk, sign-off blocks."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from automaton import SpecError, load
from automaton.model import RiskMatrix
from tests.verify.report.test_report_cli import taskvet
from verify.report import build_report, validate

TINY = Path(__file__).with_name("tiny.yaml")
RISK = """
risk:
  probabilities: [remote, occasional, frequent]
  matrix:
    negligible: [low, low, low]
    minor: [low, low, medium]
    serious: [low, medium, high]
    critical: [medium, high, high]
    catastrophic: [high, high, high]
  acceptable: [low]
"""


def _spec(tmp_path: Path, extra: str, *, control: str = "") -> Path:
    text = TINY.read_text()
    if control:
        text = text.replace("hazards: [H1]}", f"hazards: [H1], control: {control}}}")
    spec = tmp_path / "tiny.yaml"
    spec.write_text(text + extra)
    return spec


def test_the_risk_matrix_loads(tmp_path: Path) -> None:
    spec = load(_spec(tmp_path, RISK, control="protective measure"))
    assert spec.risk == RiskMatrix(
        ("remote", "occasional", "frequent"),
        {"negligible": ("low", "low", "low"), "minor": ("low", "low", "medium"),
         "serious": ("low", "medium", "high"), "critical": ("medium", "high", "high"),
         "catastrophic": ("high", "high", "high")},
        ("low",),
    )
    assert spec.requirements["R1"].control == "protective measure"
    assert spec.risk.level("serious", "occasional") == "medium"
    assert spec.risk.per_task == () and spec.risk.level_of(0.5) is None
    banded = load(_spec(tmp_path, RISK + "  per_task: [1.0e-3, 0.1, 1]\n")).risk
    assert banded is not None and banded.per_task == (0.001, 0.1, 1.0)
    assert [banded.level_of(p) for p in (0.0, 0.001, 0.0011, 0.1, 0.5, 1.0)] == [
        "remote", "remote", "occasional", "occasional", "frequent", "frequent"]


@pytest.mark.parametrize(("old", "new", "at", "message"), [
    ("    serious: [low, medium, high]\n", "    serius: [low, medium, high]\n",
     "[low, medium, high]", "'serius' is not a severity (did you mean 'serious'?)"),
    ("    minor: [low, low, medium]\n", "    minor: [low, medium]\n", "[low, medium]",
     "risk matrix row minor has 2 levels, one per probability needs 3"),
    ("  acceptable: [low]\n", "  acceptable: [lo]\n", "lo]",
     "'lo' is not a level of the matrix (did you mean 'low'?)"),
    ("  probabilities: [remote, occasional, frequent]\n",
     "  probabilities: [remote, remote, frequent]\n", "remote, frequent]",
     "lists 'remote' twice"),
    ("  acceptable: [low]\n", "  acceptable: [low]\n  per_task: [0.01, 1]\n", "[0.01, 1]",
     "risk per_task has 2 bounds; one per probability needs 3"),
    ("  acceptable: [low]\n", "  acceptable: [low]\n  per_task: [0.01, 0.001, 1]\n", "0.001, 1]",
     "bound of occasional must be above the previous level's (0.01) and at most 1"),
    ("  acceptable: [low]\n", "  acceptable: [low]\n  per_task: [0.01, 0.1, 0.5]\n", "0.5]",
     "the last level (frequent) must reach 1, so every probability has a level"),
    ("  acceptable: [low]\n", "  acceptable: [low]\n  per_task: [often, 0.1, 1]\n",
     "often, 0.1, 1]", "bound of remote must be a number written as a decimal"),
])
def test_every_mistake_in_the_matrix_is_one_problem_at_its_place(
    tmp_path: Path, old: str, new: str, at: str, message: str
) -> None:
    assert old in RISK
    path = _spec(tmp_path, RISK.replace(old, new))
    with pytest.raises(SpecError) as err:
        load(path)
    (problem,) = err.value.problems
    lines = path.read_text().splitlines()
    assert lines[problem.line - 1] == new.rstrip("\n").split("\n")[-1], problem
    assert lines[problem.line - 1][problem.column - 1:] == at, problem
    assert message in problem.message


def test_a_missing_row_and_a_bad_control_are_named(tmp_path: Path) -> None:
    path = _spec(tmp_path, RISK.replace("    minor: [low, low, medium]\n", ""),
                 control="protection")
    with pytest.raises(SpecError) as err:
        load(path)
    text = str(err.value)
    assert "missing: minor" in text
    assert "control must be one of inherent safety by design, protective measure, " \
           "information for safety, got 'protection' (did you mean 'protective measure'?)" in text


def _report(spec: Path, tmp_path: Path, **kw: Any) -> dict[str, Any]:
    return build_report(load(spec), tmp_path / "r", fuzz_budget=0, mutants=False,
                        nominal=None, **kw)


def test_probability_is_not_estimated_without_an_error_model(tmp_path: Path) -> None:
    data = _report(_spec(tmp_path, RISK, control="protective measure"), tmp_path)
    assert validate(data) == []
    h1 = next(h for h in data["hazards"] if h["id"] == "H1")
    assert h1["probability"] == "not estimated"
    assert h1["risk_level"] is None and h1["acceptable"] is None
    assert h1["controls"] == [{"requirement": "R1", "type": "protective measure",
                               "properties": ["moves_only_when_confident", "stops_when_unsure"],
                               "verified": True}]
    assert h1["residual_risk"] == ("not estimated: no risk was computed (the spec declares no "
                                   "risks (add 'risks:'))")
    h2 = next(h for h in data["hazards"] if h["id"] == "H2")
    assert h2["residual_risk"] == "not controlled: no requirement mitigates this hazard"
    rm = data["risk_management"]
    assert rm["summary"]["not_estimated"] == 2 and rm["matrix"]["acceptable"] == ["low"]
    assert "no overall residual risk is claimed" in rm["statement"]


def test_probabilities_from_outside_give_risk_levels(tmp_path: Path) -> None:
    data = _report(_spec(tmp_path, RISK, control="protective measure"), tmp_path,
                   probabilities={"H1": "occasional", "H2": "frequent"},
                   probability_source="taskvet risk (error model: confusion matrix)")
    assert validate(data) == []
    h1, h2 = data["hazards"]
    assert (h1["risk_level"], h1["acceptable"]) == ("medium", False)
    assert h1["residual_risk"] == "medium (not acceptable)"
    assert h1["probability_source"] == "taskvet risk (error model: confusion matrix)"
    assert (h2["risk_level"], h2["acceptable"]) == ("low", True)
    assert data["risk_management"]["summary"]["not_acceptable"] == 1


def test_a_failing_control_means_no_residual_risk_is_claimed(tmp_path: Path) -> None:
    spec = _spec(tmp_path, RISK).read_text().replace("alpha >= 0.3", "alpha >= 0.6")
    path = tmp_path / "bad.yaml"
    path.write_text(spec)
    data = _report(path, tmp_path, probabilities={"H1": "remote"})
    h1 = data["hazards"][0]
    assert h1["controls"][0]["verified"] is False and h1["controls"][0]["type"] is None
    assert h1["residual_risk"] == "cannot be claimed: control R1 not verified"


def test_wrong_probabilities_are_clear_errors(tmp_path: Path) -> None:
    from verify.report._risk import RiskInputError

    spec = _spec(tmp_path, RISK)
    with pytest.raises(RiskInputError, match="'often' is not a level"):
        _report(spec, tmp_path, probabilities={"H1": "often"})
    with pytest.raises(RiskInputError, match="unknown hazard"):
        _report(spec, tmp_path, probabilities={"H9": "remote"})
    with pytest.raises(RiskInputError, match="declares no risk matrix"):
        _report(TINY, tmp_path, probabilities={"H1": "remote"})


def test_sign_off_from_yaml_and_blank_blocks(tmp_path: Path) -> None:
    signoff = tmp_path / "signoff.yaml"
    signoff.write_text("prepared_by: {name: A. Author, role: safety engineer, date: 2026-12-01}\n"
                       "approved_by: {name: C. Chief}\n")
    out = tmp_path / "out"
    res = taskvet("report", str(_spec(tmp_path, RISK)), "--out", str(out), "--fuzz-budget", "0",
                  "--no-mutants", "--no-progress", "--sign-off", str(signoff),
                  "--document-id", "SRR-0042", "--revision", "B",
                  "--probability", "H1=remote")
    assert res.returncode == 0, res.stdout + res.stderr
    data = json.loads((out / "report.json").read_text())
    assert data["document"]["id"] == "SRR-0042" and data["document"]["revision"] == "B"
    assert data["document"]["sign_off"] == [
        {"block": "prepared by", "name": "A. Author", "role": "safety engineer",
         "date": "2026-12-01"},
        {"block": "reviewed by", "name": None, "role": None, "date": None},
        {"block": "approved by", "name": "C. Chief", "role": None, "date": None},
    ]
    assert data["reproducibility"]["mutants"] is False
    assert data["hazards"][0]["risk_level"] == "low"
    html = (out / "index.html").read_text()
    assert "SRR-0042 rev. B" in html and "A. Author" in html
    signoff.write_text("checked_by: {name: X}\n")
    res = taskvet("report", str(TINY), "--out", str(tmp_path / "o2"), "--fuzz-budget", "0",
                  "--no-mutants", "--no-progress", "--sign-off", str(signoff))
    assert res.returncode == 2 and "unknown block(s) checked_by" in res.stderr
    assert "Traceback" not in res.stderr
