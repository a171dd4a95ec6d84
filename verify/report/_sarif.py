"""``results.sarif``: SARIF 2.1.0 for code-scanning systems, rendered from the report's data.

One result per violated property (level ``error``; a vacuous property is a ``warning``; a failing
built-in check an ``error`` at the spec's first line), located at the property's ``name:`` in the
YAML; the counterexample is a code flow whose steps point at the transition taken on each tick.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import PurePosixPath
from typing import Any

SARIF_SCHEMA = "https://json.schemastore.org/sarif-2.1.0.json"


def _uri(file: str) -> str:
    """A relative path stays relative (to the repository root); an absolute one is a file URI."""
    path = PurePosixPath(file)
    return path.as_uri() if path.is_absolute() else path.as_posix()


def _region(line: int, column: int = 1) -> dict[str, int]:
    return {"startLine": max(1, int(line)), "startColumn": max(1, int(column))}


def _flow(report: Mapping[str, Any], cex: Mapping[str, Any], uri: str) -> dict[str, Any]:
    lines = {t["name"]: t["line"] for t in report["automaton"]["transitions"]}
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
        locations.append({
            "location": {
                "physicalLocation": {
                    "artifactLocation": {"uri": uri},
                    "region": _region(lines.get(str(taken), 1) if taken else 1),
                },
                "message": {"text": text},
            },
            "state": state,
            "executionOrder": k,
            "nestingLevel": 0,
        })
    return {
        "message": {"text": f"counterexample of {len(cex['steps'])} ticks; replay "
                    f"{cex.get('trace', '')} with taskvet run"},
        "threadFlows": [{"locations": locations}],
    }


def render_sarif(report: Mapping[str, Any]) -> dict[str, Any]:
    """The SARIF log as JSON data."""
    spec = report["identification"]["spec"]
    uri = _uri(spec["file"])
    hazards_of = {q["id"]: q["hazards"] for q in report["requirements"]}
    rules, results = [], []
    items = [(p, "property") for p in report["properties"]] + [
        (b, "builtin") for b in report["builtin"]
    ]
    for index, (item, group) in enumerate(items):
        req = item.get("requirement")
        rules.append({
            "id": item["name"],
            "name": item["name"],
            "shortDescription": {"text": item.get("description") or item["name"]},
            "fullDescription": {"text": " ".join(
                f"{k}: {v}" if k else v for k, v in item.get("text", {}).items()
            ) or f"built-in check {item['name']}"},
            "defaultConfiguration": {"level": "error"},
            "properties": {"kind": item["kind"], "group": group, "requirement": req,
                           "hazards": hazards_of.get(req, []) if req else []},
        })
        verdict = item["verdict"] if group == "property" else item["status"]
        if verdict == "holds":
            continue
        result: dict[str, Any] = {
            "ruleId": item["name"],
            "ruleIndex": index,
            "level": "warning" if verdict == "vacuous" else "error",
            "kind": "fail",
            "message": {"text": f"{item['name']} {verdict}: {item.get('message', '')}".strip()},
            "locations": [{
                "physicalLocation": {
                    "artifactLocation": {"uri": uri, "index": 0},
                    "region": _region(item.get("line") or 1, item.get("column", 1)),
                },
            }],
            "properties": {
                "verdict": verdict,
                "requirement": req,
                "hazards": hazards_of.get(req, []) if req else [],
                "spec_sha256": spec["sha256"],
                "seed": report["reproducibility"]["seed"],
            },
        }
        cex = item.get("counterexample")
        if cex:
            result["codeFlows"] = [_flow(report, cex, uri)]
            result["properties"]["trace"] = cex.get("trace")
        results.append(result)
    rep = report["reproducibility"]
    return {
        "$schema": SARIF_SCHEMA,
        "version": "2.1.0",
        "runs": [{
            "tool": {"driver": {
                "name": "taskvet",
                "version": rep["taskvet"]["version"],
                "semanticVersion": rep["taskvet"]["version"],
                "rules": rules,
            }},
            "invocations": [{
                "executionSuccessful": True,
                "commandLine": rep["command_line"],
            }],
            "artifacts": [{
                "location": {"uri": uri},
                "hashes": {"sha-256": spec["sha256"]},
            }],
            "results": results,
            "properties": {"schema_version": report["schema_version"], "date": report["date"]},
        }],
    }
