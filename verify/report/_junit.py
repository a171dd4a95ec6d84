"""``junit.xml`` for CI systems, valid against both common JUnit schemas.

The file satisfies the Ant-style ``JUnit.xsd`` (the stricter: ``testsuites`` without attributes;
each ``testsuite`` with name, timestamp, hostname, tests, failures, errors, time, id and package,
its children ``properties``, the testcases, ``system-out`` and ``system-err`` in that order; each
testcase with name, classname and a decimal time, at most one of ``failure``/``skipped``) and the
Jenkins xunit plugin's ``junit-10.xsd``.

One testsuite per requirement, holding its properties as testcases (the property is the test
name) and the requirement, its hazards, the spec's sha256 and the seed as suite properties; the
properties no requirement claims, the built-in checks and the spec's probabilistic risks have a
suite each (a risk whose bound is exceeded is a ``<failure>``). A property that
fails or is vacuous is a ``<failure>`` whose text is the counterexample, tick by tick (inputs,
the transition taken, state, outputs, timers). Open anomalies that are not failing testcases
(surviving mutants, traceability gaps, missing evidence, ...) are testcases of an ``anomalies``
suite: a ``<failure>`` when they make the verdict, else ``<skipped>`` with the anomaly as its
message, so CI shows them without turning red. Times are the measured seconds, to the
millisecond (a suite's is its testcases' sum). Rendered from the report's data only.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from typing import Any

from ._build import FINDING_KINDS

#: Anomaly kinds that already appear as a failing testcase of their own.
_AS_TESTCASE = ("property", "builtin", "disagreement", "risk")


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def steps_text(cex: Mapping[str, Any] | None) -> str:
    """A counterexample tick by tick: inputs, the transition taken, state, outputs, timers."""
    if not cex:
        return ""
    lines = []
    for s in cex["steps"]:
        inputs = " ".join(f"{k}={_value(v)}" for k, v in s["inputs"].items())
        outputs = " ".join(f"{k}={_value(v)}" for k, v in s["outputs"].items())
        timers = " ".join(f"{k}={_value(v)}" for k, v in s.get("timers", {}).items())
        mark = " (loop)" if cex.get("loop_start") == s["tick"] else ""
        taken = s.get("transition")
        via = f"[{taken}]" if taken else "[no transition]"
        if s.get("invalid"):
            via += f" invalid: {s['invalid']}"
        text = f"tick {s['tick']}{mark}: {inputs or '-'} {via} -> {s['state']} {outputs}"
        lines.append(f"{text}  timers: {timers}" if timers else text)
    lines.append(f"trace: {cex.get('trace', '')}")
    return "\n".join(lines)


def _ms(x: float) -> float:
    """Seconds to the millisecond: the Jenkins xunit schema's time takes at most three
    decimals (as Surefire writes them)."""
    return round(max(0.0, float(x)), 3)


def _seconds(x: float) -> str:
    return f"{_ms(x):.3f}"


class _Suites:
    """Builds the ``testsuites`` tree one suite at a time."""

    def __init__(self, report: Mapping[str, Any]) -> None:
        self.report = report
        self.spec = report["identification"]["spec"]
        self.timestamp = str(report["date"]).removesuffix("Z")
        self.root = ET.Element("testsuites")
        self.timings = report["timings"]

    def suite(
        self,
        name: str,
        entries: Sequence[tuple[str, str]],
        cases: Sequence[tuple[str, float, ET.Element | None]],
    ) -> None:
        """One testsuite: ``cases`` are (test name, seconds, failure or skipped element)."""
        failures = sum(1 for _, _, o in cases if o is not None and o.tag == "failure")
        skipped = sum(1 for _, _, o in cases if o is not None and o.tag == "skipped")
        number = len(self.root)
        suite = ET.SubElement(self.root, "testsuite", {
            "name": f"{self.spec['name']}.{name}",
            "timestamp": self.timestamp,
            "hostname": "localhost",
            "tests": str(len(cases)),
            "failures": str(failures),
            "errors": "0",
            "skipped": str(skipped),
            "time": _seconds(sum(_ms(t) for _, t, _ in cases)),  # the sum CI shows
            "id": str(number),
            "package": self.spec["name"],
        })
        props = ET.SubElement(suite, "properties")
        common = [("spec_sha256", self.spec["sha256"]),
                  ("seed", str(self.report["reproducibility"]["seed"])),
                  ("schema_version", str(self.report["schema_version"]))]
        for key, value in [*entries, *common]:
            ET.SubElement(props, "property", {"name": key, "value": value})
        for test, seconds, outcome in cases:
            case = ET.SubElement(suite, "testcase", {
                "name": test, "classname": f"{self.spec['name']}.{name}",
                "time": _seconds(seconds),
            })
            if outcome is not None:
                case.append(outcome)
        ET.SubElement(suite, "system-out").text = ""
        ET.SubElement(suite, "system-err").text = ""


def _failure(verdict: str, item: Mapping[str, Any]) -> ET.Element | None:
    if verdict == "holds":
        return None
    fail = ET.Element("failure", {
        "message": f"{verdict}: {item.get('message', '')}".strip(), "type": verdict,
    })
    fail.text = steps_text(item.get("counterexample"))
    return fail


def _risk_failure(risk: Mapping[str, Any]) -> ET.Element | None:
    if risk["holds"]:
        return None
    fail = ET.Element("failure", {"message": f"bound exceeded: {risk['value']} (bound "
                                             f"{risk['bound']})", "type": "risk"})
    traced = ", ".join(risk["hazards"])
    fail.text = (f"{risk['name']}: {risk['text']}\nrequirement: {risk['requirement']}"
                 f"{'; hazards: ' + traced if traced else ''}")
    if risk.get("trace"):
        fail.text += (f"\nthe most likely run to its event ({risk['trace']['ticks']} ticks): "
                      f"{risk['trace']['path']}")
    return fail


def render_junit(report: Mapping[str, Any]) -> str:
    """The JUnit XML text."""
    b = _Suites(report)
    seconds = b.timings["check"]["results"]
    hazards_of = {q["id"]: q["hazards"] for q in report["requirements"]}
    by_req: dict[str | None, list[Mapping[str, Any]]] = {}
    for p in report["properties"]:
        by_req.setdefault(p["requirement"], []).append(p)
    for req in [q["id"] for q in report["requirements"]]:
        items = by_req.get(req, [])
        if not items:
            continue
        entries = [("requirement", req)] + [("hazard", h) for h in hazards_of.get(req, [])]
        b.suite(req, entries, [(p["name"], seconds.get(p["name"], 0.0),
                                _failure(p["verdict"], p)) for p in items])
    untraced = [p for p in report["properties"] if p["requirement"] not in hazards_of]
    if untraced:
        b.suite("untraced", [("requirement", "none")],
                [(p["name"], seconds.get(p["name"], 0.0), _failure(p["verdict"], p))
                 for p in untraced])
    b.suite("builtin", [], [(r["name"], seconds.get(r["name"], 0.0), _failure(r["status"], r))
                            for r in report["builtin"]])
    risks = report.get("risks") or {}
    if risks.get("status") == "run":
        em = risks["error_model"]
        b.suite("risks", [("error_model", em["path"]), ("error_model_sha256", em["sha256"])],
                [(x["name"], report["timings"].get("risks", {}).get(x["name"], 0.0),
                  _risk_failure(x)) for x in risks["results"]])
    open_items = [a for a in report["anomalies"] if a["kind"] not in _AS_TESTCASE]
    open_items += [{"kind": "missing evidence", "name": n["section"], "message": n["reason"]}
                   for n in report["not_run"]]
    if open_items:
        cases = []
        for a in open_items:
            tag = "failure" if a["kind"] in FINDING_KINDS else "skipped"
            el = ET.Element(tag, {"message": f"{a['kind']}: {a['message']}"})
            if tag == "failure":
                el.set("type", a["kind"])
            cases.append((f"{a['kind']}: {a['name']}", 0.0, el))
        b.suite("anomalies", [], cases)
    ET.indent(b.root)
    text = ET.tostring(b.root, encoding="unicode")
    return f'<?xml version="1.0" encoding="UTF-8"?>\n{text}\n'
