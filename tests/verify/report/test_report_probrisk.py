"""The report's probabilistic risk section: the spec's risks with the shipped error model,
their verdicts in every output, and their validation against a recorded closed-loop
experiment (tiny recorded JSON fixtures, made for the spec as it is now)."""

from __future__ import annotations

import copy
import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from automaton import load
from tests.paths import ROOT, SPEC
from tests.verify.report.conftest import frozen_git
from verify.report import validate
from verify.report._probrisk import error_model_next_to, poisson_interval, risk_section
from verify.risk.analysis import clopper_pearson

xmlschema = pytest.importorskip("xmlschema")

ERROR_MODEL = ROOT / "models" / "tifc_error_model.json"
SCHEMAS = Path(__file__).with_name("schemas")
NETWORK_SHA = json.loads(ERROR_MODEL.read_text())["source"]["model_sha256"]


def experiment(runs: list[tuple[int, int]], *, sha256: str | None = None) -> dict[str, Any]:
    """A recorded experiment as ``taskvet experiment --json`` writes it (the fields the report
    reads), with per run (misread transitions, UI entries); its bootstrap intervals collapsed
    to the mean, so the test sees the interval the report adds."""
    n = len(runs)
    misread = sum(m for m, _ in runs) / n
    ui = sum(u for _, u in runs) / n
    return {
        "spec": "pick_and_place", "sha256": sha256 or load(SPEC).sha256,
        "model": "models/tifc.pt", "model_sha256": NETWORK_SHA, "seed": 0, "seconds": 1.0,
        "summary": {"runs": n, "misread_transitions_per_run": misread,
                    "misread_interval": [misread, misread], "ui_per_run": ui,
                    "ui_interval": [ui, ui],
                    "task_time": {"mean": 16.0, "mean_interval": [15.0, 17.0]}},
        "runs": [{"seed": k, "misread_transitions": m, "ui_entries": u}
                 for k, (m, u) in enumerate(runs)],
    }


def write(tmp: Path, name: str, data: Any) -> Path:
    path = tmp / name
    path.write_text(json.dumps(data))
    return path


def test_the_error_model_shipped_next_to_the_network() -> None:
    assert error_model_next_to("models/tifc.pt") == Path("models/tifc_error_model.json")


def test_poisson_interval_is_the_exact_one() -> None:
    # 0 events: the upper end is -ln(0.025) / runs, in closed form
    lo, hi = poisson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(-math.log(0.025) / 10, rel=1e-12)


@pytest.fixture(scope="module")
def model_values() -> dict[str, float]:
    """The shipped model's value of each risk of the bundled spec as it is now."""
    from verify.risk import load_error_model, risk_analysis

    analysis = risk_analysis(load(SPEC), load_error_model(str(ERROR_MODEL)))
    return {r.name: r.value for r in analysis.risks}


def disagreeing(values: dict[str, float]) -> tuple[int, int]:
    """(runs, runs with one misread move): the most misread runs whose Clopper-Pearson
    interval still lies below the model's P(misread motion), with no UI request in any run
    and enough runs that the Poisson interval of 0 UI requests lies below the model's."""
    runs = max(200, math.ceil(4 / values["ui_requests_per_task"]),
               math.ceil(4 / values["misread_motion"]))
    k = 0
    while clopper_pearson(k + 1, runs)[1] < values["misread_motion"]:
        k += 1
    return runs, k


@pytest.fixture(scope="module")
def bundled_with_risks(tmp_path_factory: pytest.TempPathFactory,
                       model_values: dict[str, float]) -> tuple[Path, dict[str, Any]]:
    """The bundled spec's report with the shipped error model and an experiment that
    contradicts it (today: 3 of 200 runs with one misread move, 0.015 per run, Clopper-Pearson
    0.003-0.043, against the model's 0.046; no UI request against 0.027 per task)."""
    from verify.report import build_report, write_report

    folder = tmp_path_factory.mktemp("risk")
    runs, k = disagreeing(model_values)
    exp = write(folder, "experiment.json", experiment([(1, 0)] * k + [(0, 0)] * (runs - k)))
    out = folder / "report"
    with frozen_git():
        data = build_report(load(SPEC), out, fuzz_budget=50, mutants=False,
                            error_model=str(ERROR_MODEL), experiment=str(exp), risk_smc=2000,
                            command=["taskvet", "report", str(SPEC)])
        write_report(data, out)
    return out, data


def test_every_risk_of_the_bundled_spec_with_verdict_interval_and_trace(
    bundled_with_risks: tuple[Path, dict[str, Any]],
) -> None:
    from verify.risk import load_error_model, risk_analysis

    out, data = bundled_with_risks
    assert validate(data) == []
    section = data["risks"]
    spec = load(SPEC)
    assert section["status"] == "run"
    exact = risk_analysis(spec, load_error_model(str(ERROR_MODEL)))
    names = [r["name"] for r in section["results"]]
    assert names == [r.name for r in exact.risks] == [r["name"] for r in spec.risks]
    for got, want in zip(section["results"], exact.risks, strict=True):
        assert got["value"] == want.value and got["holds"] == want.holds
        assert got["bound"] == want.bound
        assert got["smc"]["runs"] == 2000
        lo, hi = got["smc"]["interval"]
        assert lo <= got["smc"]["estimate"] <= hi
        req = got["requirement"]
        assert got["hazards"] == list(spec.requirements[req].hazards)
        assert SPEC.read_text().splitlines()[got["line"] - 1].strip() == (
            f"- name: {got['name']}")
    em = section["error_model"]
    assert em["data"]["file"] == "models/tifc_eval/heldout_risk.jsonl"
    assert em["data"]["sha256"] in " ".join(a["provenance"] for a in section["assumptions"])
    assert any("surgeon's script" in a["assumption"] for a in section["assumptions"])
    html = (out / "index.html").read_text()
    assert "9.1 Probabilistic risk" in html and "misread_motion" in html


def test_a_disagreeing_experiment_is_an_open_anomaly_not_hidden(
    bundled_with_risks: tuple[Path, dict[str, Any]], model_values: dict[str, float],
) -> None:
    out, data = bundled_with_risks
    runs, k = disagreeing(model_values)
    section = data["risks"]
    motion = next(r for r in section["results"] if r["name"] == "misread_motion")
    v = motion["validation"]
    # k of the runs with a misread move: Clopper-Pearson, which excludes the model's value
    assert v["status"] == "disagrees" and v["measured"] == k / runs
    assert v["interval"] == list(clopper_pearson(k, runs))
    assert motion["value"] > v["interval"][1]
    ui = next(r for r in section["results"] if r["name"] == "ui_requests_per_task")
    # no UI request in any run: the Poisson interval [0, 3.69 / runs] excludes the model's
    assert ui["validation"]["status"] == "disagrees"
    assert ui["validation"]["interval"][1] == pytest.approx(poisson_interval(0, runs)[1])
    anomalies = [a for a in data["anomalies"] if a["kind"] == "validation"]
    assert {a["name"] for a in anomalies} == {"misread_motion", "ui_requests_per_task"}
    assert "over-predicts" in anomalies[0]["message"]
    ticks = next(r for r in section["results"] if r["name"] == "task_ticks")
    assert ticks["validation"]["status"] == "not validated"
    # an open item for review, not a finding: the verdict stays with the proofs
    assert all(a["kind"] != "risk" for a in data["anomalies"])
    junit = ET.parse(out / "junit.xml").getroot()
    skipped = [c.get("name") for c in junit.iter("testcase") if c.find("skipped") is not None]
    assert "validation: misread_motion" in skipped
    sarif = json.loads((out / "results.sarif").read_text())
    assert any(r["ruleId"] == "taskvet/validation" for r in sarif["runs"][0]["results"])
    assert "disagrees" in (out / "index.html").read_text()


def test_an_agreeing_experiment_raises_no_anomaly(
    tmp_path: Path, model_values: dict[str, float]
) -> None:
    spec = load(SPEC)
    # as many misread runs and UI requests as the model predicts (today 9 and 5 of 200)
    k = round(model_values["misread_motion"] * 200)
    u = round(model_values["ui_requests_per_task"] * 200)
    assert k + u <= 200
    runs = [(1, 0)] * k + [(0, 1)] * u + [(0, 0)] * (200 - k - u)
    exp = write(tmp_path, "agree.json", experiment(runs))
    section = risk_section(spec, error_model=ERROR_MODEL, origin="given", experiment=exp,
                           smc_runs=0, seed=0)
    from verify.report._probrisk import risk_anomalies

    statuses = {r["name"]: r["validation"]["status"] for r in section["results"]}
    assert statuses["misread_motion"] == "agrees"
    assert statuses["ui_requests_per_task"] == "agrees"
    assert [a for a in risk_anomalies(section) if a["kind"] == "validation"] == []
    assert section["validated"] is True and section["experiment"]["runs"] == 200


def test_without_an_experiment_the_section_says_not_validated() -> None:
    section = risk_section(load(SPEC), error_model=ERROR_MODEL, origin="given",
                           experiment=None, smc_runs=0, seed=0)
    assert section["validated"] is False and section["experiment"] is None
    assert {r["validation"]["status"] for r in section["results"]} == {"not validated"}


def test_same_inputs_same_section() -> None:
    kw: dict[str, Any] = {"error_model": ERROR_MODEL, "origin": "given", "experiment": None,
                          "smc_runs": 500, "seed": 3}
    a = risk_section(load(SPEC), **kw)
    b = risk_section(load(SPEC), **kw)
    assert json.dumps(a) == json.dumps(b)


def _tightened(folder: Path) -> Path:
    text = SPEC.read_text()
    pattern = re.compile(r"(- name: misread_motion\n(?:    .*\n)*?    bound: )\"<= [^\"]+\"")
    assert pattern.search(text), "the bundled spec's misread_motion risk has a bound"
    spec = folder / "tight.yaml"
    spec.write_text(pattern.sub(r'\1"<= 0.001"', text))
    return spec


def test_an_exceeded_bound_is_a_finding_in_every_output(tmp_path: Path) -> None:
    from tests.verify.report.test_report_cli import taskvet

    spec = _tightened(tmp_path)
    out = tmp_path / "out"
    res = taskvet("report", str(spec), "--out", str(out), "--fuzz-budget", "0",
                  "--no-mutants", "--error-model", str(ERROR_MODEL), "--risk-smc", "0",
                  "--no-progress")
    assert res.returncode == 1, res.stdout + res.stderr
    assert "exceeded: misread_motion" in res.stdout
    data = json.loads((out / "report.json").read_text())
    assert validate(data) == []
    assert data["summary"]["verdict"] == "findings"
    motion = next(r for r in data["risks"]["results"] if r["name"] == "misread_motion")
    assert not motion["holds"] and motion["bound"] == "<= 0.001"
    assert {"kind": "risk", "name": "misread_motion",
            "message": f"bound exceeded: {motion['value']:.6g}, bound <= 0.001"} in data[
        "anomalies"]
    broken = copy.deepcopy(data)
    broken["anomalies"] = [a for a in broken["anomalies"] if a["kind"] != "risk"]
    broken["summary"]["anomalies"] = len(broken["anomalies"])
    assert any("risk 'misread_motion' exceeds its bound" in p for p in validate(broken))
    for xsd in ("junit-ant.xsd", "junit-10.xsd"):
        schema = xmlschema.XMLSchema(str(SCHEMAS / xsd))
        assert [str(e) for e in schema.iter_errors(str(out / "junit.xml"))] == []
    junit = ET.parse(out / "junit.xml").getroot()
    suite = next(s for s in junit.iter("testsuite") if s.get("name", "").endswith(".risks"))
    failed = [c.get("name") for c in suite.iter("testcase") if c.find("failure") is not None]
    assert failed == ["misread_motion"]
    # each risk's case takes the time its computation took (report.json's timings)
    took = data["timings"]["risks"]
    assert set(took) == {r["name"] for r in data["risks"]["results"]}
    for case in suite.iter("testcase"):
        assert abs(float(case.get("time", "")) - took[case.get("name")]) <= 0.00051
    assert sum(took.values()) > 0
    sarif = json.loads((out / "results.sarif").read_text())
    oasis = json.loads((SCHEMAS / "sarif-schema-2.1.0.json").read_text())
    assert list(jsonschema.Draft4Validator(oasis).iter_errors(sarif)) == []
    (hit,) = [r for r in sarif["runs"][0]["results"] if r["ruleId"] == "risk/misread_motion"]
    assert hit["level"] == "error"
    line = hit["locations"][0]["physicalLocation"]["region"]["startLine"]
    assert spec.read_text().splitlines()[line - 1].strip() == "- name: misread_motion"
    assert "EXCEEDED" in (out / "index.html").read_text()
    # the most likely run to a misread move, as a trace the supervisor replays
    from automaton import compile as build
    from automaton import read_trace

    trace = motion["trace"]
    assert trace is not None and hit["properties"]["trace"] == trace["path"]
    samples = list(read_trace(str(out / trace["path"])))
    assert len(samples) == trace["ticks"] > 0
    ticks = build(load(spec)).run(samples)
    assert ticks[-1].transition is not None  # it ends on the misread transition
    assert samples[-1]["action"] != samples[-1]["_truth"]


@pytest.mark.parametrize(("edit", "field"), [
    (lambda d: d["summary"].pop("runs"), "$.summary.runs: missing"),
    (lambda d: d["summary"].__setitem__("ui_interval", [1, 0]), "$.summary.ui_interval"),
    (lambda d: d["runs"][3].__setitem__("misread_transitions", -1),
     "$.runs[3].misread_transitions"),
    (lambda d: d.__setitem__("sha256", "0" * 64), "$.sha256: the experiment ran a spec"),
    (lambda d: d.__setitem__("model_sha256", "f" * 64), "$.model_sha256"),
])
def test_a_bad_experiment_exits_2_naming_file_and_field(
    tmp_path: Path, edit: Any, field: str
) -> None:
    from tests.verify.report.test_report_cli import taskvet

    data = experiment([(0, 0)] * 5)
    edit(data)
    exp = write(tmp_path, "bad.json", data)
    res = taskvet("report", str(SPEC), "--out", str(tmp_path / "out"), "--error-model",
                  str(ERROR_MODEL), "--experiment", str(exp), "--no-progress")
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(exp) in lines[0] and field in lines[0], res.stderr
    assert not (tmp_path / "out" / "report.json").exists()


def test_a_missing_or_non_json_experiment_exits_2(tmp_path: Path) -> None:
    from tests.verify.report.test_report_cli import taskvet

    for path, what in ((tmp_path / "none.json", "cannot read it"),
                       (write(tmp_path, "x.json", 1), "$: expected a JSON object")):
        res = taskvet("report", str(SPEC), "--out", str(tmp_path / "out"), "--error-model",
                      str(ERROR_MODEL), "--experiment", str(path), "--no-progress")
        assert res.returncode == 2 and str(path) in res.stderr and what in res.stderr
    (tmp_path / "text.json").write_text("{not json")
    res = taskvet("report", str(SPEC), "--out", str(tmp_path / "out"), "--perception",
                  "models/tifc.pt", "--experiment", str(tmp_path / "text.json"),
                  "--no-progress")
    assert res.returncode == 2 and f"{tmp_path / 'text.json'}:1:2: not JSON" in res.stderr


def test_a_recorded_two_run_experiment_is_read(tmp_path: Path) -> None:
    """The real format, from a 2-run experiment of the network in the loop."""
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("taskvet")
    exp = tmp_path / "exp.json"
    res = subprocess.run([str(exe), "experiment", str(SPEC), "--model", "models/tifc.pt",
                          "--runs", "2", "--seed", "0", "--no-baseline", "--json", str(exp),
                          "--out", str(tmp_path / "runs")], cwd=ROOT, capture_output=True,
                         text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    section = risk_section(load(SPEC), error_model=ERROR_MODEL, origin="given",
                           experiment=exp, smc_runs=0, seed=0)
    motion = next(r for r in section["results"] if r["name"] == "misread_motion")
    recorded = json.loads(exp.read_text())
    k = sum(1 for r in recorded["runs"] if r["misread_transitions"] > 0)
    assert motion["validation"]["measured"] == k / 2
    assert motion["validation"]["interval"] == list(clopper_pearson(k, 2))


def test_without_per_task_bounds_the_computed_risks_give_no_level(
    bundled_with_risks: tuple[Path, dict[str, Any]],
) -> None:
    _, data = bundled_with_risks
    assert data["risks"]["status"] == "run"
    assert data["risk_management"]["matrix"]["per_task"] is None
    for h in data["hazards"]:
        assert h["probability"] == "not estimated" and h["probability_source"] is None
        if h["controls"] and all(c["verified"] for c in h["controls"]):
            assert h["residual_risk"] == ("not estimated: the risk matrix declares no "
                                          "per_task bounds for its levels")


def test_the_computed_risks_place_each_hazard_in_a_probability_level(tmp_path: Path) -> None:
    """With the matrix's per_task bounds, a hazard's probability is the largest computed
    probability of a risk bounded from above that traces to it; a level given from outside
    takes precedence; a hazard no such risk traces to stays not estimated."""
    from verify.report import build_report

    text = SPEC.read_text()
    anchor = "  acceptable: [low]\n"
    spec = tmp_path / "banded.yaml"
    spec.write_text(text.replace(anchor, anchor + "  per_task: [1.0e-4, 1.0e-3, 0.01, 0.1, 1]\n"))
    loaded = load(spec)
    matrix = loaded.risk
    assert matrix is not None and matrix.per_task == (1e-4, 1e-3, 0.01, 0.1, 1.0)
    data = build_report(loaded, tmp_path / "r", fuzz_budget=0, mutants=False, nominal=None,
                        error_model=str(ERROR_MODEL), risk_smc=0,
                        probabilities={"H1": "remote"}, probability_source="a review")
    assert validate(data) == []
    upper = [r for r in data["risks"]["results"]
             if r["kind"] == "probability" and r["bound"].startswith("<")]
    assert upper and all(r["value"] is not None for r in upper)
    estimated = 0
    for h in data["hazards"]:
        if h["id"] == "H1":
            assert (h["probability"], h["probability_source"]) == ("remote", "a review")
            continue
        tracing = [r for r in upper if h["id"] in r["hazards"]]
        if not tracing:
            assert h["probability"] == "not estimated" and h["risk_level"] is None
            continue
        worst = max(tracing, key=lambda r: r["value"])
        level = matrix.level_of(worst["value"])
        assert level is not None and h["probability"] == level
        assert h["probability_source"].startswith(f"taskvet risk: P({worst['name']}) = ")
        assert str(ERROR_MODEL.relative_to(ROOT)) in h["probability_source"]
        assert h["risk_level"] == matrix.level(h["severity"], level)
        assert h["acceptable"] is matrix.is_acceptable(h["risk_level"])
        estimated += 1
    assert estimated >= 2
    assert data["risk_management"]["matrix"]["per_task"] == [1e-4, 1e-3, 0.01, 0.1, 1.0]
    assert data["risk_management"]["summary"]["estimated"] == estimated + 1
    # a risk that is not acceptable is an open anomaly (ISO 14971: it needs further control)
    unacceptable = [h["id"] for h in data["hazards"] if h["acceptable"] is False]
    assert unacceptable
    assert [a["name"] for a in data["anomalies"] if a["kind"] == "risk level"] == unacceptable
    assert data["summary"]["verdict"] == "pass"  # open items to review, not a finding
    hidden = copy.deepcopy(data)
    hidden["anomalies"] = [a for a in hidden["anomalies"] if a["kind"] != "risk level"]
    hidden["summary"]["anomalies"] = len(hidden["anomalies"])
    assert any(f"hazard {unacceptable[0]!r} carries a risk that is not acceptable" in p
               for p in validate(hidden))
