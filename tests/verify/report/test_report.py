"""report.json against its schema, determinism, JUnit and SARIF structure, the seeded bug."""

from __future__ import annotations

import copy
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from tests.verify.report.conftest import build, frozen_git, tree
from verify.report import SCHEMA_VERSION, load_schema, validate


def test_schema_is_valid_and_both_reports_match_it(
    buggy: tuple[Path, Path, dict[str, Any]], bundled: tuple[Path, dict[str, Any]]
) -> None:
    schema = load_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    for out in (buggy[1], bundled[0]):
        data = json.loads((out / "report.json").read_text())
        jsonschema.validate(data, schema, cls=jsonschema.Draft202012Validator)
        assert data["schema_version"] == SCHEMA_VERSION


def test_schema_rejects_a_broken_report(buggy: tuple[Path, Path, dict[str, Any]]) -> None:
    data = copy.deepcopy(buggy[2])
    data["properties"][0]["status"] = "maybe"
    del data["reproducibility"]["spec_sha256"]
    data["hazards"][0]["severity"] = "bad"
    data["fuzzing"] = {"status": "not run"}  # a section not run must say why
    problems = validate(data)
    joined = "\n".join(problems)
    assert "$.properties[0].status" in joined
    assert "'spec_sha256' is a required property" in joined
    assert "$.hazards[0].severity" in joined
    assert "'reason' is a required property" in joined


def test_bundled_report_traces_hazards_to_evidence(bundled: tuple[Path, dict[str, Any]]) -> None:
    _, data = bundled
    assert data["summary"]["verdict"] == "pass"
    trace = data["traceability"]
    assert trace["hazards_without_requirement"] == ["H10"]
    assert trace["requirements_without_property"] == ["SR10"]
    assert trace["properties_without_requirement"] == ["end_reachable"]
    rows = {(r["hazard"], r["requirement"], r["property"]): r for r in trace["rows"]}
    row = rows[("H4", "SR1", "low_confidence_stops")]
    methods = {m["method"]: m["status"] for m in row["methods"]}
    assert methods["proof"] == "holds" and methods["monitor"] == "no violation"
    assert methods["fuzzing"] == "no violation"
    assert row["verdict"] == "holds"
    assert rows[("H10", None, None)]["verdict"] == "untraced"
    # every sections ran for real on the bundled spec (mutants are off in this fixture)
    assert data["fuzzing"]["status"] == "run" and data["fuzzing"]["traces"] == 300
    assert 0 < data["fuzzing"]["violation_bound"]["probability"] < 0.02
    assert data["replay"]["status"] == "run"
    nominal = next(r for r in data["replay"]["runs"] if r["name"] == "nominal")
    assert nominal["outcome"]["ring_delivered"] and nominal["outcome"]["safe"]
    assert data["perception"]["status"] == "run"
    p = data["perception"]
    assert p["alpha"]["correct"] > p["alpha"]["wrong"]
    assert sum(map(sum, p["confusion"])) == p["data"]["frames"]
    assert data["mutation"] == {"status": "not run",
                                "reason": "mutation analysis was turned off by the caller"}
    assert {"section": "mutation", "reason": data["mutation"]["reason"]} in data["not_run"]


def test_each_witness_says_what_its_replay_shows(bundled: tuple[Path, dict[str, Any]]) -> None:
    """The bundled spec ships two End witnesses: one through the surgeon's UI, one
    autonomous. A witness whose inputs run ahead of the arm does not read as a plain "safe"."""
    out, data = bundled
    props = {p["name"]: p for p in data["properties"]}
    runs = {r["name"]: r for r in data["replay"]["runs"]}
    html = " ".join((out / "index.html").read_text().split())
    for name in ("end_reachable", "autonomous_end_reachable"):
        prop, outcome = props[name], runs[name]["outcome"]
        assert prop["verdict"] == "holds" and prop["counterexample"] is not None
        states = [s["state"] for s in prop["counterexample"]["steps"]]
        assert states[-1] == "End"
        assert ("UI" in states) is (name == "end_reachable")
        replay = prop["evidence"]["replay"]
        if outcome["realisable"]:
            assert replay["status"] == "safe"
        else:
            assert replay["status"] == "safe, not realisable as written"
            assert outcome["divergence"] in replay["detail"]
    assert "it passes through UI, where the surgeon commands the arm" in html
    assert "it never passes through UI, so every transition on it is the supervisor's own" in html


def test_fuzzing_claims_nothing_for_a_liveness_property(
    bundled: tuple[Path, dict[str, Any]]
) -> None:
    """A finite fuzz trace cannot refute "eventually": where the monitor has no verdict, the
    fuzz column says it cannot check the property rather than "no violation"; and no
    evidence repeats its status in its detail ("holds: holds on ...")."""
    out, data = bundled
    props = {p["name"]: p for p in data["properties"]}
    recovered = props["errors_are_recovered"]["evidence"]
    assert recovered["monitor"]["status"] == "not monitorable"
    assert recovered["fuzzing"]["status"] == "not checkable"
    assert "neither confirmed nor refuted" in recovered["fuzzing"]["detail"]
    for p in data["properties"]:
        ev = p["evidence"]
        if ev["monitor"]["status"] == "not monitorable":
            assert ev["fuzzing"]["status"] == "not checkable", p["name"]
        for method, e in ev.items():
            if e is not None:
                assert not e["detail"].lower().startswith(e["status"].lower()), (p["name"],
                                                                                 method)
    html = (out / "index.html").read_text()
    card = html[html.index('id="p-errors_are_recovered"'):]
    card = " ".join(re.sub(r"<[^>]+>", " ", card[: card.index("</article>")]).split())
    assert "fuzzing not checkable: a finite fuzz trace can only show a violation" in card
    assert "no violation" not in card


def test_a_nominal_run_the_proxy_cannot_follow_is_an_open_anomaly(
    bundled: tuple[Path, dict[str, Any]]
) -> None:
    """The bundled nominal trace claims at_goal ticks before the arm gets there: an anomaly
    with the tick it diverged at, in the page, SARIF (a warning) and JUnit (skipped)."""
    out, data = bundled
    (nominal,) = [r for r in data["replay"]["runs"] if r["name"] == "nominal"]
    outcome = nominal["outcome"]
    assert outcome["realisable"] is False and outcome["safe"] is True
    message = (f"the nominal run is not realisable in the proxy (diverged at tick "
               f"{outcome['diverged_at']})")
    assert {"kind": "replay", "name": "nominal", "message": message} in data["anomalies"]
    assert message in (out / "index.html").read_text()
    sarif = json.loads((out / "results.sarif").read_text())
    (result,) = [r for r in sarif["runs"][0]["results"] if r["ruleId"] == "taskvet/replay"]
    assert result["level"] == "warning" and message in result["message"]["text"]
    junit = ET.parse(out / "junit.xml").getroot()
    (case,) = [c for c in junit.iter("testcase") if c.get("name") == "replay: nominal"]
    skipped = case.find("skipped")
    assert skipped is not None and message in skipped.get("message", "")


def test_seeded_bug_shows_counterexample_replay_and_sarif_line(
    buggy: tuple[Path, Path, dict[str, Any]]
) -> None:
    spec, out, data = buggy
    assert data["summary"]["verdict"] == "findings"
    prop = next(p for p in data["properties"] if p["name"] == "low_confidence_stops")
    assert prop["status"] == "fails" and prop["verdict"] == "fails"
    cex = prop["counterexample"]
    last = cex["steps"][-1]
    assert last["inputs"]["alpha"] == 0.125 and last["state"] != "ERR"  # the boundary value
    assert (out / cex["trace"]).read_text().count("\n") == len(cex["steps"])
    run = next(r for r in data["replay"]["runs"] if r["name"] == "low_confidence_stops")
    assert run["status"] == "run" and run["samples"] == len(cex["steps"])
    assert (out / run["animation"]["path"]).read_bytes()[:6] == b"GIF89a"
    html = (out / "index.html").read_text()
    section = html[html.index('id="p-low_confidence_stops"'):]
    section = section[: section.index("</article>")]
    assert "Counterexample" in section and "alpha=0.125" in section
    assert "<svg" in section and "data:image/gif;base64," in section
    assert "Physical outcome" in section
    # SARIF: at the property's line in the YAML, with the counterexample as a code flow
    sarif = json.loads((out / "results.sarif").read_text())
    assert sarif["version"] == "2.1.0" and sarif["$schema"].endswith("sarif-2.1.0.json")
    results = {r["ruleId"]: r for r in sarif["runs"][0]["results"]
               if not r["ruleId"].startswith("taskvet/")}
    assert set(results) == {p["name"] for p in data["properties"] if p["verdict"] != "holds"}
    r = results["low_confidence_stops"]
    lines = spec.read_text().splitlines()
    want = lines.index("  - name: low_confidence_stops") + 1
    region = r["locations"][0]["physicalLocation"]["region"]
    width = len("low_confidence_stops")
    assert region == {"startLine": want, "startColumn": 5, "endLine": want,
                      "endColumn": 5 + width}
    assert lines[want - 1][region["startColumn"] - 1 :].startswith("name: low_confidence_stops")
    assert r["level"] == "error" and r["properties"]["requirement"] == "SR1"
    assert r["properties"]["hazards"] == ["H4", "H1"]
    flow = r["codeFlows"][0]["threadFlows"][0]["locations"]
    assert len(flow) == len(cex["steps"])
    for loc, step in zip(flow, cex["steps"], strict=True):
        line = loc["location"]["physicalLocation"]["region"]["startLine"]
        taken = step["transition"]
        if taken:
            assert lines[line - 1].lstrip("- {").startswith(f"name: {taken}"), (line, taken)
        assert loc["state"]["state"]["text"] == step["state"]
    rules = sarif["runs"][0]["tool"]["driver"]["rules"]
    assert rules[r["ruleIndex"]]["id"] == "low_confidence_stops"


def test_junit_has_one_testcase_per_property_in_its_requirements_suite(
    buggy: tuple[Path, Path, dict[str, Any]]
) -> None:
    _, out, data = buggy
    root = ET.parse(out / "junit.xml").getroot()
    assert root.tag == "testsuites" and root.attrib == {}
    suites = {s.get("name"): s for s in root.findall("testsuite")}
    checks = [s for n, s in suites.items() if not str(n).endswith(".anomalies")]
    cases = {c.get("name"): (s, c) for s in checks for c in s.findall("testcase")}
    names = [p["name"] for p in data["properties"]] + [b["name"] for b in data["builtin"]]
    assert sorted(cases) == sorted(names)
    for suite in checks:
        failing = [c for c in suite.findall("testcase") if c.find("failure") is not None]
        assert int(suite.get("failures", "-1")) == len(failing)
    suite, case = cases["low_confidence_stops"]
    assert suite.get("name") == f"{data['identification']['spec']['name']}.SR1"
    props = [(p.get("name"), p.get("value")) for p in suite.iter("property")]
    assert ("requirement", "SR1") in props and ("hazard", "H4") in props
    assert ("spec_sha256", data["identification"]["spec"]["sha256"]) in props
    assert ("seed", "0") in props
    failure = case.find("failure")
    assert failure is not None and failure.get("type") == "fails"
    text = failure.text or ""
    assert "alpha=0.125" in text
    # the transition taken and the timers of every tick, as SARIF's code flow has them
    steps = next(p for p in data["properties"] if p["name"] == "low_confidence_stops")[
        "counterexample"]["steps"]
    for step in steps:
        if step["transition"]:
            assert f"[{step['transition']}]" in text
    assert "timers: " in text
    assert cases["speed_within_confidence"][1].find("failure") is None
    # measured durations to the millisecond: the suite's time is its testcases' sum
    seconds = data["timings"]["check"]["results"]
    assert float(case.get("time", "-1")) == pytest.approx(seconds["low_confidence_stops"],
                                                          abs=5e-4)
    assert any(float(c.get("time", "0")) > 0 for _, c in cases.values())
    for s in checks:
        times = [c.get("time", "") for c in s.findall("testcase")]
        assert all(len(t.partition(".")[2]) == 3 for t in [*times, s.get("time", "")])
        assert float(s.get("time", "-1")) == pytest.approx(sum(map(float, times)), abs=1e-9)
    # the open anomalies are visible in CI without failing it
    anomalies = suites[f"{data['identification']['spec']['name']}.anomalies"]
    skipped = {c.get("name") for c in anomalies.findall("testcase")
               if c.find("skipped") is not None}
    assert "traceability: H10" in skipped and "missing evidence: mutation" in skipped


def test_two_runs_differ_only_in_the_date(
    buggy_run: tuple[Path, Path, dict[str, Any], dict[Path, bytes]],
) -> None:
    spec, out, first, before = buggy_run
    with frozen_git():  # the same commit, as the same command on the same checkout would see
        # the same command again, into the same folder (the command names it)
        second = build(spec, out, date="2099-01-01T00:00:00Z")
    after = tree(out)
    assert set(before) == set(after)
    assert first["date"] != second["date"]
    assert {k: v for k, v in first.items() if k not in ("date", "timings")} == {
        k: v for k, v in second.items() if k not in ("date", "timings")
    }
    main = ("report.json", "index.html", "junit.xml", "results.sarif")
    for name, raw in before.items():
        if str(name) not in main:
            assert after[name] == raw, name  # artifacts (traces, GIFs, timelines): byte for byte
    old = first["date"].encode()
    for name in main:
        a = _untimed(before[Path(name)]).replace(old, b"DATE").replace(old[:-1], b"DATE")
        b = _untimed(after[Path(name)]).replace(b"2099-01-01T00:00:00Z", b"DATE").replace(
            b"2099-01-01T00:00:00", b"DATE"
        )
        assert a == b, name
        assert b.count(b"DATE") >= 1


def _untimed(raw: bytes) -> bytes:
    """The file without its measured durations (report.json's timings, JUnit's time)."""
    if raw.startswith(b"{") and b'"timings"' in raw:
        data = json.loads(raw)
        data.pop("timings", None)
        return json.dumps(data, indent=2).encode()
    return re.sub(rb'time="[0-9.]+"', b'time="T"', raw)


TINY = Path(__file__).with_name("tiny.yaml")


def test_not_run_sections_say_why(tmp_path: Path) -> None:
    from automaton import load
    from verify.report import build_report, write_report

    out = tmp_path / "r"
    data = build_report(load(TINY), out, fuzz_budget=0, mutants=False)
    write_report(data, out)
    reasons = {x["section"]: x["reason"] for x in data["not_run"]}
    assert reasons["fuzzing"] == "--fuzz-budget 0"
    assert reasons["monitor"] == f"no nominal trace at {TINY.parent / 'traces' / 'nominal.jsonl'}"
    assert reasons["perception"] == "no --perception MODEL was given"
    html = (out / "index.html").read_text()
    assert "Not run: --fuzz-budget 0" in html
    # the witness of can_stop is offered to the proxy, which says why it cannot replay it
    (run,) = data["replay"]["runs"]
    assert run["name"] == "can_stop" and run["status"] == "not run"
    assert "Not replayed: " in html


@pytest.mark.parametrize("missing", ["verify.fuzz.campaign", "verify.proxy.replay"])
def test_missing_evidence_module_is_reported_not_faked(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, missing: str
) -> None:
    import importlib

    from automaton import load
    from verify.report import build_report

    real = importlib.import_module

    def fake(name: str, *a: Any) -> Any:
        if name == missing:
            raise ImportError(f"No module named {missing!r}")
        return real(name, *a)

    monkeypatch.setattr(importlib, "import_module", fake)
    data = build_report(load(TINY), tmp_path / "r", fuzz_budget=20, mutants=False)
    section = data["fuzzing"] if missing == "verify.fuzz.campaign" else data["replay"]
    assert section["status"] == "not run" and missing in section["reason"]
    assert validate(data) == []


def test_a_fuzz_violation_of_a_proved_property_is_a_disagreement_and_is_replayed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import importlib
    import types

    from automaton import load
    from tests.paths import ROOT
    from verify.report import build_report

    trace = tmp_path / "v.jsonl"
    trace.write_text((ROOT / "specs" / "traces" / "nominal.jsonl").read_text())

    class Campaign:
        def to_json(self) -> dict[str, Any]:
            return {
                "traces": 10, "seed": 0, "budget": 10, "seconds": 1.5,
                "coverage": {"states": {}, "transitions": {}, "unexercised_transitions": [],
                             "regions": {"covered": 1, "total": 1}},
                "violations": [{"property": "speed_within_confidence", "trace": str(trace),
                                "seed": 0, "command": "taskvet run", "tick": 3,
                                "transition": None}],
                "disagreements": [],
                "violation_bound": {"confidence": 0.95, "probability": 0.26},
            }

    fake = types.SimpleNamespace(fuzz=lambda spec, **kw: Campaign())
    real = importlib.import_module
    monkeypatch.setattr(
        importlib, "import_module",
        lambda name, *a: fake if name == "verify.fuzz.campaign" else real(name, *a),
    )
    from tests.paths import SPEC

    data = build_report(load(SPEC), tmp_path / "r", fuzz_budget=10, mutants=False, nominal=None)
    assert validate(data) == []
    assert "seconds" not in data["fuzzing"]  # timings never enter the report
    prop = next(p for p in data["properties"] if p["name"] == "speed_within_confidence")
    assert prop["status"] == "holds" and prop["verdict"] == "fails"
    assert prop["evidence"]["fuzzing"]["status"] == "violated"
    assert {"kind": "disagreement", "name": "speed_within_confidence",
            "message": "proved to hold, but a fuzz trace or the nominal trace violates it"
            } in data["anomalies"]
    run = next(r for r in data["replay"]["runs"] if r["name"] == "fuzz-speed_within_confidence")
    assert run["status"] == "run" and run["samples"] == len(trace.read_text().splitlines())
    assert prop["evidence"]["replay"] is not None


def test_graphviz_missing_is_missing_evidence_in_the_banner(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import shutil as _shutil

    from automaton import load
    from verify.report import build_report, write_report

    real = _shutil.which
    monkeypatch.setattr(_shutil, "which", lambda name, *a, **k: None if name == "dot"
                        else real(name, *a, **k))
    out = tmp_path / "r"
    data = build_report(load(TINY), out, fuzz_budget=0, mutants=False)
    write_report(data, out)
    assert {"section": "diagram",
            "reason": "Graphviz 'dot' is not installed (apt-get install graphviz)"} in data[
        "not_run"]
    html = (out / "index.html").read_text()
    banner = html[html.index('<div class="verdict'):html.index("</div>")]
    # amber, not the green "all clear", and not worded as one: one colour class only (a
    # green one beside it would win in the stylesheet)
    assert banner.startswith('<div class="verdict verdict-open">')
    assert "No finding" not in banner and "open items to review" in banner
    assert "evidence not gathered: mutation, fuzzing, monitor, perception, diagram" in banner
    assert "traceability H2" in banner  # each open anomaly by name, linked
    assert "Diagram not drawn" in html


def test_banner_names_each_failing_property_with_a_link(
    buggy: tuple[Path, Path, dict[str, Any]]
) -> None:
    _, out, data = buggy
    html = (out / "index.html").read_text()
    banner = html[html.index('<div class="verdict'):html.index("</div>")]
    for p in data["properties"]:
        if p["verdict"] != "holds":
            assert f'<a href="#p-{p["name"]}">{p["name"]}</a> ({p["verdict"]})' in banner
    # a failing property's replay is not shown as a green "safe"
    prop = next(p for p in data["properties"] if p["name"] == "low_confidence_stops")
    assert prop["evidence"]["replay"]["status"] in ("realisable, proxy safe", "not realisable",
                                                    "unsafe")
    assert "no bound on the probability of a violation is claimed" in html


def test_the_witness_sentence_finds_the_asking_state_from_the_guards(tmp_path: Path) -> None:
    """Whatever the state that asks the surgeon is called, the report finds it from the
    guards that read the operator's answer, marks it in report.json and names it."""
    from automaton import load
    from tests.paths import ASKING
    from verify.report import build_report, write_report

    out = tmp_path / "r"
    data = build_report(load(ASKING), out, fuzz_budget=0, mutants=False)
    write_report(data, out)
    asks = {s["name"]: s["asks_operator"] for s in data["automaton"]["states"]}
    assert asks == {"Wait": False, "AskSurgeon": True, "Go": False}
    html = " ".join((out / "index.html").read_text().split())
    assert "it passes through AskSurgeon, where the surgeon commands the arm" in html
