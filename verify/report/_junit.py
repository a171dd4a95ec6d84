"""``junit.xml``: one testcase per property (and per built-in check), for CI systems.

Each testcase carries its requirement, the hazards it traces to, the spec's sha256 and the seed
as ``<properties>``; a property that fails or is vacuous is a ``<failure>`` whose text is the
counterexample. Rendered from the report's data only.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping
from typing import Any


def _steps_text(cex: Mapping[str, Any] | None) -> str:
    if not cex:
        return ""
    lines = []
    for s in cex["steps"]:
        inputs = " ".join(f"{k}={v}" for k, v in s["inputs"].items())
        outputs = " ".join(f"{k}={v}" for k, v in s["outputs"].items())
        mark = " (loop)" if cex.get("loop_start") == s["tick"] else ""
        lines.append(f"tick {s['tick']}{mark}: {inputs} -> {s['state']} {outputs}")
    lines.append(f"trace: {cex.get('trace', '')}")
    return "\n".join(lines)


def render_junit(report: Mapping[str, Any]) -> str:
    """The JUnit XML text."""
    spec = report["identification"]["spec"]
    seed = str(report["reproducibility"]["seed"])
    hazards_of = {q["id"]: q["hazards"] for q in report["requirements"]}
    cases = []
    for p in report["properties"]:
        cases.append(("properties", p, p["verdict"]))
    for b in report["builtin"]:
        cases.append(("builtin", b, b["status"]))
    failures = sum(1 for _, _, v in cases if v != "holds")
    root = ET.Element("testsuites", {
        "name": "taskvet report", "tests": str(len(cases)), "failures": str(failures),
        "errors": "0", "skipped": "0",
    })
    suite = ET.SubElement(root, "testsuite", {
        "name": spec["name"], "tests": str(len(cases)), "failures": str(failures),
        "errors": "0", "skipped": "0", "timestamp": report["date"].removesuffix("Z"),
        "file": spec["file"],
    })
    props = ET.SubElement(suite, "properties")
    for name, value in (("spec_sha256", spec["sha256"]), ("seed", seed),
                        ("schema_version", report["schema_version"])):
        ET.SubElement(props, "property", {"name": name, "value": value})
    for group, item, verdict in cases:
        attrs = {"classname": f"{spec['name']}.{group}", "name": item["name"],
                 "file": spec["file"]}
        if item.get("line"):
            attrs["line"] = str(item["line"])
        case = ET.SubElement(suite, "testcase", attrs)
        cprops = ET.SubElement(case, "properties")
        req = item.get("requirement")
        entries = [("kind", item["kind"])]
        if req:
            entries.append(("requirement", req))
            entries += [("hazard", h) for h in hazards_of.get(req, [])]
        entries += [("spec_sha256", spec["sha256"]), ("seed", seed)]
        for name, value in entries:
            ET.SubElement(cprops, "property", {"name": name, "value": value})
        if verdict != "holds":
            fail = ET.SubElement(case, "failure", {
                "message": f"{verdict}: {item.get('message', '')}".strip(), "type": verdict,
            })
            fail.text = _steps_text(item.get("counterexample"))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
