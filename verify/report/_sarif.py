"""``results.sarif``: SARIF 2.1.0 for code-scanning systems, rendered from the report's data.

Valid against the OASIS schema, with every field GitHub code scanning requires: rules with
``help.text``; results with ``partialFingerprints`` and a full region (start and end); the spec
located relative to a base (``%SRCROOT%``: the root of the git repository the spec lives in,
else the working directory of the run), the base in ``originalUriBaseIds``, the working
directory in ``invocations[0]``; ``automationDetails`` naming the spec.

One result per property that does not hold (``error``; a vacuous one is a ``warning``) and per
failing built-in check, at the property's ``name:`` in the YAML, and per risk whose bound is
exceeded (``error``, rule ``risk/<name>``) at the risk's ``name:``; the counterexample is a code
flow whose steps point at the transition taken on each tick. Open anomalies are results of their
own rules (``taskvet/<kind>``): a fuzz violation is an ``error``, a surviving mutant, a
traceability gap, an unsafe nominal replay or a hazard whose risk is not acceptable a
``warning``, evidence not gathered a ``note``.
Messages say what was found; they do not repeat the rule id.
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import PurePosixPath
from typing import Any

SARIF_SCHEMA = "https://json.schemastore.org/sarif-2.1.0.json"
BASE = "%SRCROOT%"

#: anomaly kind -> (level, short description, help text)
_ANOMALY_RULES: dict[str, tuple[str, str, str]] = {
    "fuzzing": ("error", "A fuzz trace violates a property",
                "Replay the named fuzz trace with `taskvet run` and `taskvet monitor`; a property "
                "proved to hold that a trace violates means the proof and the run disagree."),
    "mutant": ("warning", "A mutant of the spec survives the property suite",
               "No property tells the mutated spec from the original: a hole in the property "
               "suite. Add a property that the mutant breaks, or explain why it is harmless."),
    "traceability": ("warning", "A hazard or requirement has no evidence",
                     "Every hazard needs a requirement and every requirement a property that "
                     "verifies it (ISO 14971 risk control verification)."),
    "replay": ("warning", "The proxy replay is not safe or did not run",
               "Open the replay animation of the run in the report and see where the proxy "
               "left the safe envelope or why it stopped."),
    "validation": ("warning", "The closed loop contradicts the error model's prediction",
                   "The rate measured in the recorded closed-loop experiment lies outside what "
                   "the error model predicts: the risk numbers rest on an error or task model "
                   "the loop does not confirm. Refit the error model or review its assumptions."),
    "risk level": ("warning", "A hazard's risk is not acceptable",
                   "The hazard's severity and estimated probability give a risk level the "
                   "spec's risk matrix does not accept (ISO 14971): add or strengthen a risk "
                   "control, or record why the residual risk is accepted."),
    "missing evidence": ("note", "Evidence was not gathered",
                         "A section of the report was not run; its reason says what to install "
                         "or which option to give."),
}
#: anomaly kinds that are results of the property and built-in rules already
_OWN_RULE = ("property", "builtin", "disagreement", "risk")


def _region(line: int, column: int = 1, width: int = 1) -> dict[str, int]:
    start_line, start_col = max(1, int(line)), max(1, int(column))
    return {"startLine": start_line, "startColumn": start_col, "endLine": start_line,
            "endColumn": start_col + max(1, width)}


def _fingerprint(*parts: object) -> dict[str, str]:
    digest = hashlib.sha256("\0".join(map(str, parts)).encode()).hexdigest()[:16]
    return {"primaryLocationLineHash": f"{digest}:1"}


def _base(report: Mapping[str, Any]) -> tuple[str, str]:
    """(the spec's URI relative to the base, the base's file URI ending in '/')."""
    spec = report["identification"]["spec"]
    repo = spec.get("repository")
    if repo:
        return repo["path"], PurePosixPath(repo["root"]).as_uri() + "/"
    cwd = PurePosixPath(report["reproducibility"]["working_directory"])
    path = PurePosixPath(spec["file"])
    if path.is_absolute():
        try:
            return path.relative_to(cwd).as_posix(), cwd.as_uri() + "/"
        except ValueError:
            return path.name, path.parent.as_uri() + "/"
    return path.as_posix(), cwd.as_uri() + "/"


class _Log:
    """Rules and results being collected, each result located in the spec."""

    def __init__(self, report: Mapping[str, Any]) -> None:
        self.report = report
        self.uri, self.base_uri = _base(report)
        self.rules: list[dict[str, Any]] = []
        self.results: list[dict[str, Any]] = []
        self.hazards_of = {q["id"]: q["hazards"] for q in report["requirements"]}

    def location(self, line: int, column: int = 1, width: int = 1) -> dict[str, Any]:
        return {"physicalLocation": {
            "artifactLocation": {"uri": self.uri, "uriBaseId": BASE, "index": 0},
            "region": _region(line, column, width),
        }}

    def rule(self, rule: dict[str, Any]) -> int:
        self.rules.append(rule)
        return len(self.rules) - 1

    def check_rule(self, item: Mapping[str, Any], group: str) -> None:
        req = item.get("requirement")
        hazards = self.hazards_of.get(req, []) if req else []
        full = " ".join(
            f"{k}: {v}" if k else v for k, v in item.get("text", {}).items()
        ) or f"built-in check {item['name']}"
        traced = f" It verifies requirement {req} (hazards {', '.join(hazards)})." if req else ""
        index = self.rule({
            "id": item["name"],
            "name": item["name"],
            "shortDescription": {"text": item.get("description") or item["name"]},
            "fullDescription": {"text": full},
            "help": {"text": f"{full}.{traced} Reproduce with `taskvet check` on the spec; "
                             "a counterexample replays with `taskvet run`."},
            "defaultConfiguration": {"level": "error"},
            "properties": {"kind": item["kind"], "group": group, "requirement": req,
                           "hazards": hazards, "tags": ["safety", group]},
        })
        verdict = item["verdict"] if group == "property" else item["status"]
        if verdict == "holds":
            return
        result: dict[str, Any] = {
            "ruleId": item["name"],
            "ruleIndex": index,
            "level": "warning" if verdict == "vacuous" else "error",
            "kind": "fail",
            "message": {"text": f"The property {verdict}: {item.get('message', '')}".strip()
                        if group == "property"
                        else f"The built-in check {verdict}: {item.get('message', '')}".strip()},
            "locations": [self.location(item.get("line") or 1, item.get("column", 1),
                                        len(item["name"]))],
            "partialFingerprints": _fingerprint(item["name"], self.uri),
            "properties": {
                "verdict": verdict,
                "requirement": req,
                "hazards": hazards,
                "spec_sha256": self.report["identification"]["spec"]["sha256"],
                "seed": self.report["reproducibility"]["seed"],
            },
        }
        cex = item.get("counterexample")
        if cex:
            result["codeFlows"] = [self.flow(cex)]
            result["properties"]["trace"] = cex.get("trace")
        self.results.append(result)

    def risk_rule(self, risk: Mapping[str, Any], error_model: Mapping[str, Any]) -> None:
        rule_id = f"risk/{risk['name']}"
        hazards = risk["hazards"]
        traced = (f" It speaks to requirement {risk['requirement']} (hazards "
                  f"{', '.join(hazards)})." if risk["requirement"] else "")
        index = self.rule({
            "id": rule_id,
            "name": risk["name"],
            "shortDescription": {"text": risk["description"] or risk["name"]},
            "fullDescription": {"text": f"{risk['kind']} {risk['text']}, bound {risk['bound']}"},
            "help": {"text": f"{risk['kind']} {risk['text']} must be {risk['bound']}.{traced} "
                             "Reproduce with `taskvet risk SPEC --error-model F`; "
                             "`--trace-dir DIR` writes the most likely run to its event."},
            "defaultConfiguration": {"level": "error"},
            "properties": {"kind": risk["kind"], "group": "risk",
                           "requirement": risk["requirement"], "hazards": hazards,
                           "tags": ["safety", "risk"]},
        })
        if risk["holds"]:
            return
        self.results.append({
            "ruleId": rule_id,
            "ruleIndex": index,
            "level": "error",
            "kind": "fail",
            "message": {"text": f"The risk exceeds its bound: {risk['value']} (bound "
                        f"{risk['bound']}), with the error model {error_model['path']}"},
            "locations": [self.location(risk["line"], risk["column"], len(risk["name"]))],
            "partialFingerprints": _fingerprint(rule_id, self.uri),
            "properties": {"value": risk["value"], "bound": risk["bound"],
                           "requirement": risk["requirement"], "hazards": hazards,
                           "error_model_sha256": error_model["sha256"],
                           "trace": (risk.get("trace") or {}).get("path"),
                           "spec_sha256": self.report["identification"]["spec"]["sha256"]},
        })

    def flow(self, cex: Mapping[str, Any]) -> dict[str, Any]:
        lines = {t["name"]: t["line"] for t in self.report["automaton"]["transitions"]}
        locations = []
        for k, s in enumerate(cex["steps"]):
            inputs = ", ".join(f"{n}={v}" for n, v in s["inputs"].items())
            taken = s.get("transition")
            text = f"tick {s['tick']}: {inputs or 'invalid sample'} -> {s['state']}"
            text += f" (transition {taken})" if taken else " (no transition)"
            if s.get("invalid"):
                text += f"; invalid sample: {s['invalid']}"
            if cex.get("loop_start") == s["tick"]:
                text += "; the loop starts here"
            state = {"state": {"text": str(s["state"])}}
            for n, v in {**s["inputs"], **s["outputs"], **s["timers"]}.items():
                state[n] = {"text": str(v)}
            location = self.location(lines.get(str(taken), 1) if taken else 1)
            location["message"] = {"text": text}
            locations.append({"location": location, "state": state, "executionOrder": k,
                              "nestingLevel": 0})
        return {
            "message": {"text": f"counterexample of {len(cex['steps'])} ticks; replay "
                        f"{cex.get('trace', '')} with taskvet run"},
            "threadFlows": [{"locations": locations}],
        }

    def anomalies(self) -> None:
        items = [a for a in self.report["anomalies"] if a["kind"] not in _OWN_RULE]
        items += [{"kind": "missing evidence", "name": n["section"],
                   "message": f"{n['section']} not run: {n['reason']}"}
                  for n in self.report["not_run"]]
        index: dict[str, int] = {}
        for a in items:
            level, short, help_text = _ANOMALY_RULES.get(
                a["kind"], ("warning", f"Open anomaly: {a['kind']}", "Review it in the report.")
            )
            rule_id = f"taskvet/{a['kind'].replace(' ', '-')}"
            if rule_id not in index:
                index[rule_id] = self.rule({
                    "id": rule_id,
                    "name": a["kind"].title().replace(" ", ""),
                    "shortDescription": {"text": short},
                    "fullDescription": {"text": short},
                    "help": {"text": help_text},
                    "defaultConfiguration": {"level": level},
                    "properties": {"group": "anomaly", "tags": ["safety", "anomaly"]},
                })
            self.results.append({
                "ruleId": rule_id,
                "ruleIndex": index[rule_id],
                "level": level,
                "kind": "fail" if level == "error" else "review",
                "message": {"text": f"{a['name']}: {a['message']}"},
                "locations": [self.location(1)],
                "partialFingerprints": _fingerprint(rule_id, a["name"], a["message"]),
                "properties": {"anomaly": a["kind"], "name": a["name"]},
            })


def render_sarif(report: Mapping[str, Any]) -> dict[str, Any]:
    """The SARIF log as JSON data."""
    log = _Log(report)
    for p in report["properties"]:
        log.check_rule(p, "property")
    for b in report["builtin"]:
        log.check_rule(b, "builtin")
    risks = report.get("risks") or {}
    if risks.get("status") == "run":
        for r in risks["results"]:
            log.risk_rule(r, risks["error_model"])
    log.anomalies()
    rep = report["reproducibility"]
    spec = report["identification"]["spec"]
    return {
        "$schema": SARIF_SCHEMA,
        "version": "2.1.0",
        "runs": [{
            "tool": {"driver": {
                "name": "taskvet",
                "version": rep["taskvet"]["version"],
                "semanticVersion": rep["taskvet"]["version"],
                "rules": log.rules,
            }},
            "automationDetails": {"id": f"taskvet/report/{spec['name']}/"},
            "originalUriBaseIds": {BASE: {"uri": log.base_uri}},
            "invocations": [{
                "executionSuccessful": True,
                "commandLine": rep["command_line"],
                "workingDirectory": {
                    "uri": PurePosixPath(rep["working_directory"]).as_uri() + "/"
                },
            }],
            "artifacts": [{
                "location": {"uri": log.uri, "uriBaseId": BASE},
                "hashes": {"sha-256": spec["sha256"]},
            }],
            "results": log.results,
            "properties": {"schema_version": report["schema_version"], "date": report["date"]},
        }],
    }
