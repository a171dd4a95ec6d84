"""The report's files as their consumers read them: JUnit against both common schemas, SARIF
against the OASIS schema, GitHub code scanning's required fields and sarif-tools, report.json
against its strict schema and the cross-field rule."""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from verify.report import validate

xmlschema = pytest.importorskip("xmlschema")

SCHEMAS = Path(__file__).with_name("schemas")


def _xsd_errors(xsd: str, xml: Path | str) -> list[str]:
    schema = xmlschema.XMLSchema(str(SCHEMAS / xsd))
    return [str(e).splitlines()[0] for e in schema.iter_errors(str(xml))]


@pytest.mark.parametrize("xsd", ["junit-ant.xsd", "junit-10.xsd"])
def test_junit_validates_against_both_schemas(
    xsd: str, buggy: tuple[Path, Path, dict[str, Any]], bundled: tuple[Path, dict[str, Any]]
) -> None:
    for out in (buggy[1], bundled[0]):
        assert _xsd_errors(xsd, out / "junit.xml") == []


@pytest.mark.parametrize("xsd", ["junit-ant.xsd", "junit-10.xsd"])
def test_the_schemas_reject_what_ci_tools_reject(xsd: str, tmp_path: Path) -> None:
    """The schema files have teeth: a testcase with file/line attributes and <properties>,
    as the tools reject, does not validate."""
    bad = tmp_path / "bad.xml"
    bad.write_text(
        '<testsuites><testsuite name="s" tests="1" failures="0" errors="0" '
        'timestamp="2026-01-01T00:00:00" hostname="h" time="0" id="0" package="p">'
        '<properties/><testcase name="t" classname="c" time="0" file="x.yaml" line="3">'
        '<properties><property name="k" value="v"/></properties></testcase>'
        "<system-out/><system-err/></testsuite></testsuites>"
    )
    assert _xsd_errors(xsd, bad)


def test_the_jenkins_schema_takes_a_time_to_the_millisecond(tmp_path: Path) -> None:
    """A suite's time with more than three decimals fails the xunit plugin's junit-10.xsd."""
    suite = ('<testsuites><testsuite name="s" tests="1" failures="0" errors="0" '
             'timestamp="2026-01-01T00:00:00" hostname="h" time="{}" id="0" package="p">'
             '<properties/><testcase name="t" classname="c" time="0.5"/>'
             "<system-out/><system-err/></testsuite></testsuites>")
    for time, valid in (("0.633191", False), ("0.633", True)):
        xml = tmp_path / f"{time}.xml"
        xml.write_text(suite.format(time))
        assert (_xsd_errors("junit-10.xsd", xml) == []) is valid, time


def test_junit_ant_schema_wants_every_suite_attribute(tmp_path: Path) -> None:
    bad = tmp_path / "bad.xml"
    bad.write_text(
        '<testsuites name="x"><testsuite name="s" tests="1" failures="0" errors="0">'
        '<properties/><testcase name="t" classname="c" time="0"/>'
        "<system-out/><system-err/></testsuite></testsuites>"
    )
    errors = _xsd_errors("junit-ant.xsd", bad)
    assert errors and _xsd_errors("junit-10.xsd", bad) == []


# ---------------------------------------------------------------------------------- SARIF


def _sarif(out: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((out / "results.sarif").read_text())
    return data


def test_sarif_validates_against_the_oasis_schema(
    buggy: tuple[Path, Path, dict[str, Any]], bundled: tuple[Path, dict[str, Any]]
) -> None:
    schema = json.loads((SCHEMAS / "sarif-schema-2.1.0.json").read_text())
    validator = jsonschema.Draft4Validator(schema)
    for out in (buggy[1], bundled[0]):
        errors = [e.message for e in validator.iter_errors(_sarif(out))]
        assert errors == []
    broken = _sarif(buggy[1])
    broken["runs"][0]["results"][0]["level"] = "fatal"
    assert list(validator.iter_errors(broken))


def github_problems(log: dict[str, Any]) -> list[str]:
    """What GitHub code scanning's "SARIF support" page marks required, and is missing."""
    out = []
    if log.get("version") != "2.1.0" or not log.get("$schema"):
        out.append("$schema and version 2.1.0")
    for run in log["runs"]:
        driver = run["tool"]["driver"]
        if not driver.get("name") or "rules" not in driver:
            out.append("tool.driver.name and rules")
        for rule in driver["rules"]:
            for key in ("shortDescription", "fullDescription", "help"):
                if not rule.get(key, {}).get("text"):
                    out.append(f"rule {rule['id']}: {key}.text")
        base = run.get("originalUriBaseIds", {})
        for res in run["results"]:
            rid = res.get("ruleId", "?")
            if not res.get("message", {}).get("text"):
                out.append(f"{rid}: message.text")
            if res["message"]["text"].startswith(rid):
                out.append(f"{rid}: message repeats the rule id")
            if not res.get("partialFingerprints"):
                out.append(f"{rid}: partialFingerprints")
            if not res.get("locations"):
                out.append(f"{rid}: locations")
            for loc in res.get("locations", []):
                phys = loc["physicalLocation"]
                uri = phys["artifactLocation"]["uri"]
                if uri.startswith("file:") or uri.startswith("/"):
                    out.append(f"{rid}: absolute uri {uri}")
                if phys["artifactLocation"].get("uriBaseId") not in base:
                    out.append(f"{rid}: uriBaseId not in originalUriBaseIds")
                for key in ("startLine", "startColumn", "endLine", "endColumn"):
                    if not isinstance(phys["region"].get(key), int):
                        out.append(f"{rid}: region.{key}")
        if not run.get("automationDetails", {}).get("id"):
            out.append("automationDetails.id")
        if not run["invocations"][0].get("workingDirectory", {}).get("uri"):
            out.append("invocations[0].workingDirectory.uri")
    return out


def test_sarif_has_what_github_code_scanning_requires(
    buggy: tuple[Path, Path, dict[str, Any]], bundled: tuple[Path, dict[str, Any]]
) -> None:
    for out in (buggy[1], bundled[0]):
        assert github_problems(_sarif(out)) == []


def test_sarif_of_a_spec_given_by_absolute_path_maps_to_a_repository_file(
    buggy: tuple[Path, Path, dict[str, Any]]
) -> None:
    spec, out, data = buggy
    assert Path(data["identification"]["spec"]["file"]).is_absolute()
    run = _sarif(out)["runs"][0]
    base = run["originalUriBaseIds"]["%SRCROOT%"]["uri"]
    (artifact,) = run["artifacts"]
    assert base.startswith("file:///") and base.endswith("/")
    assert (base + artifact["location"]["uri"]) == spec.resolve().as_uri()


def test_open_anomalies_are_sarif_results_of_their_own_rules(
    bundled: tuple[Path, dict[str, Any]]
) -> None:
    out, data = bundled
    assert data["summary"]["verdict"] == "pass" and data["anomalies"]
    run = _sarif(out)["runs"][0]
    rules = {r["id"]: r for r in run["tool"]["driver"]["rules"]}
    by_rule: dict[str, list[dict[str, Any]]] = {}
    for res in run["results"]:
        by_rule.setdefault(res["ruleId"], []).append(res)
        assert rules[res["ruleId"]] is run["tool"]["driver"]["rules"][res["ruleIndex"]]
    gaps = [r["message"]["text"] for r in by_rule["taskvet/traceability"]]
    assert "H10: hazard without a requirement" in gaps
    assert all(r["level"] == "warning" for r in by_rule["taskvet/traceability"])
    missing = by_rule["taskvet/missing-evidence"]
    assert [r["level"] for r in missing] == ["note"] * len(missing)
    assert any("mutation not run" in r["message"]["text"] for r in missing)
    assert not [r for r in run["results"] if r["level"] == "error"]  # nothing fails: no error


def test_sarif_tools_reads_the_log(
    buggy: tuple[Path, Path, dict[str, Any]], tmp_path: Path
) -> None:
    pytest.importorskip("sarif")
    _, out, data = buggy
    exe = shutil.which("sarif", path=str(Path(sys.executable).parent))
    assert exe is not None, "sarif-tools is a dev dependency: pip install -e '.[dev]'"
    run = subprocess.run([exe, "summary", str(out / "results.sarif")], capture_output=True,
                         text=True, timeout=120, check=True)
    errors = sum(1 for p in data["properties"] if p["verdict"] == "fails")
    errors += sum(1 for a in data["anomalies"] if a["kind"] == "fuzzing")
    assert f"error: {errors}" in run.stdout
    trace = data["traceability"]
    gaps = len(trace["hazards_without_requirement"]) + len(trace["requirements_without_property"])
    assert f"taskvet/traceability ...: {gaps}" in run.stdout
    assert "low_confidence_stops The property fails" in run.stdout
    # every failing property is listed by rule, its message not repeating the rule id
    for p in data["properties"]:
        if p["verdict"] == "fails":
            assert f"- {p['name']} The property fails" in run.stdout
    check = subprocess.run([exe, "--check", "error", "summary", str(out / "results.sarif"),
                            "--output", str(tmp_path / "s.txt")],
                           capture_output=True, text=True, timeout=120, check=False)
    assert check.returncode != 0  # sarif-tools fails CI on the errors, as it should


# ---------------------------------------------------------------------------- report.json


PROBES: list[tuple[str, Any]] = [
    ("identification.spec.name", 42),
    ("fuzzing.traces", "many"),
    ("replay.runs.0.outcome.safe", "yes"),
    ("monitor.violations", "none"),
    ("reproducibility.extra", "key"),
    ("timings.check.total", "slow"),
    ("summary.verdict", "maybe"),
]


def _set(data: dict[str, Any], dotted: str, value: Any) -> None:
    *head, last = dotted.split(".")
    node: Any = data
    for k in head:
        node = node[int(k)] if k.isdigit() else node[k]
    node[int(last) if last.isdigit() else last] = value


@pytest.mark.parametrize(("where", "value"), PROBES)
def test_strict_schema_rejects_the_probes(
    bundled: tuple[Path, dict[str, Any]], where: str, value: Any
) -> None:
    data = copy.deepcopy(bundled[1])
    assert validate(data) == []
    _set(data, where, value)
    assert validate(data), where


def test_every_field_is_typed_and_every_object_closed() -> None:
    from verify.report import load_schema

    open_objects, untyped = [], []

    def walk(node: Any, path: str) -> None:
        """Every schema node (not the conditions of if/then, which only test a value)."""
        if not isinstance(node, dict):
            return
        props = node.get("properties")
        if isinstance(props, dict):
            if node.get("additionalProperties", True) is True and not path.endswith(
                "$defs.section"
            ) and not path.endswith(("/then", "/else")):
                open_objects.append(path)
            for name, sub in props.items():
                if sub is True:
                    continue  # declared here, typed in the branch or mixin that holds it
                if not any(k in sub for k in ("type", "const", "enum", "$ref", "oneOf",
                                              "anyOf", "allOf")):
                    untyped.append(f"{path}.{name}")
                walk(sub, f"{path}.{name}")
        for key in ("items", "additionalProperties", "then", "else"):
            if isinstance(node.get(key), dict):
                walk(node[key], f"{path}/{key}")
        for key in ("allOf", "oneOf", "anyOf"):
            for k, sub in enumerate(node.get(key, [])):
                walk(sub, f"{path}/{key}[{k}]")
        for name, sub in node.get("$defs", {}).items():
            walk(sub, f"$defs.{name}")

    walk(load_schema(), "")
    assert open_objects == [] and untyped == []


def test_the_verdict_follows_from_the_results(buggy: tuple[Path, Path, dict[str, Any]],
                                              tmp_path: Path) -> None:
    from verify.report import ReportError, write_report

    data = copy.deepcopy(buggy[2])
    data["summary"]["verdict"] = "pass"  # next to a failing property
    problems = validate(data)
    assert any("'pass' next to property 'low_confidence_stops'" in p for p in problems)
    with pytest.raises(ReportError, match="nothing was written"):
        write_report(data, tmp_path / "r")
    assert not (tmp_path / "r").exists()
    data = copy.deepcopy(buggy[2])
    data["summary"]["anomalies"] += 1
    assert any("$.summary.anomalies" in p for p in validate(data))
    data = copy.deepcopy(buggy[2])
    data["anomalies"] = [a for a in data["anomalies"] if a["kind"] != "property"]
    data["summary"]["anomalies"] = len(data["anomalies"])
    assert any("is not an anomaly" in p for p in validate(data))
