"""Safety reports for review: ``taskvet report SPEC --out DIR``.

:func:`build_report` runs every kind of evidence on a spec (the proofs of ``taskvet check`` with
mutation adequacy, a fuzz campaign, runtime monitors on the nominal trace, the 2D proxy replay of
the nominal run and of every counterexample, and, given a model, the perception figures; given
an error model, the spec's probabilistic risks, validated against a recorded closed-loop
experiment; given a tuning, where the parameter values sit in their verdict regions) and
returns ``report.json``'s data; :func:`write_report` renders it:

* ``DIR/report.json``: the single source of truth, valid against :data:`SCHEMA_PATH`
  (``schema_version`` says which) and :func:`consistency` (checked before anything is written);
* ``DIR/index.html``: one self-contained page (SVG plots and GIF replays inline);
* ``DIR/junit.xml``: valid against the Ant-style JUnit.xsd and Jenkins' junit-10.xsd; a suite
  per requirement with its hazards as properties, one testcase per property, open anomalies as
  skipped testcases;
* ``DIR/results.sarif``: SARIF 2.1.0 with GitHub code scanning's required fields, one result
  per violated property at its line in the YAML (the counterexample as a code flow) and per
  open anomaly;
* ``DIR/report.pdf`` with ``pdf=True`` (WeasyPrint: ``pip install 'taskvet[report-pdf]'``).

Two runs of the same command give the same files but for the report's ``date`` and the
measured durations (``timings``, JUnit's ``time``).

    >>> import json
    >>> schema = json.loads(SCHEMA_PATH.read_text())
    >>> schema["properties"]["schema_version"]["const"] == SCHEMA_VERSION
    True
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from automaton.errors import TaskvetError

from ._build import (
    DEFAULT_FUZZ_BUDGET,
    DEFAULT_SMC_RUNS,
    FINDING_KINDS,
    SCHEMA_VERSION,
    ReportOptions,
    build_report,
)

__all__ = [
    "DEFAULT_FUZZ_BUDGET",
    "DEFAULT_SMC_RUNS",
    "FINDING_KINDS",
    "SCHEMA_PATH",
    "SCHEMA_VERSION",
    "ReportError",
    "ReportOptions",
    "build_report",
    "consistency",
    "load_schema",
    "require_pdf",
    "validate",
    "write_report",
]

SCHEMA_PATH = Path(__file__).with_name("report.schema.json")
"""The JSON Schema (draft 2020-12) of ``report.json``, shipped with the package."""


class ReportError(TaskvetError):
    """A report cannot be written (e.g. the PDF extra is missing); the message says why."""


def require_pdf() -> None:
    """Raise an error that says what to install unless the PDF extra and its libraries load."""
    from ._pdf import require_weasyprint

    require_weasyprint()


def load_schema() -> dict[str, Any]:
    """The JSON Schema of ``report.json``."""
    data: dict[str, Any] = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    return data


def validate(report: Mapping[str, Any]) -> list[str]:
    """Every way ``report`` breaks the schema, as ``$.path: message`` lines (empty: valid);
    when the schema holds, every way the summary does not follow from the results."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(load_schema())
    out = []
    for err in sorted(validator.iter_errors(report), key=lambda e: list(map(str, e.path))):
        path = "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in err.path)
        out.append(f"{path}: {err.message}")
    return out or consistency(report)


def consistency(report: Mapping[str, Any]) -> list[str]:
    """The cross-field rule: the summary follows from the results (a schema cannot say it).

    The verdict is ``findings`` exactly when an anomaly of a kind in :data:`FINDING_KINDS`
    is open, and every property that does not hold, every failing built-in check, every fuzz
    violation and every risk that exceeds its bound is such an anomaly; a hazard whose risk is
    not acceptable is an open anomaly; the counts are those of the lists.
    """
    out = []
    s = report["summary"]
    anomalies = report["anomalies"]
    blocking = {(a["kind"], a["name"]) for a in anomalies if a["kind"] in FINDING_KINDS}
    verdict = "findings" if blocking else "pass"
    if s["verdict"] != verdict:
        out.append(f"$.summary.verdict: is {s['verdict']!r} but the anomalies make it {verdict!r}")
    for p in report["properties"]:
        if p["verdict"] != "holds" and s["verdict"] == "pass":
            out.append(f"$.summary.verdict: 'pass' next to property {p['name']!r} that "
                       f"{p['verdict']}")
        if p["status"] != "holds" and ("property", p["name"]) not in blocking:
            out.append(f"$.anomalies: property {p['name']!r} {p['status']} is not an anomaly")
    for b in report["builtin"]:
        if b["status"] != "holds" and ("builtin", b["name"]) not in blocking:
            out.append(f"$.anomalies: built-in check {b['name']!r} fails but is not an anomaly")
    for r in (report.get("risks") or {}).get("results", []):
        if not r["holds"] and ("risk", r["name"]) not in blocking:
            out.append(f"$.anomalies: risk {r['name']!r} exceeds its bound but is not an "
                       "anomaly")
    listed = {(a["kind"], a["name"]) for a in anomalies}
    for h in report["hazards"]:
        if h.get("acceptable") is False and ("risk level", h["id"]) not in listed:
            out.append(f"$.anomalies: hazard {h['id']!r} carries a risk that is not acceptable "
                       "but is not an anomaly")
    counts = {v: sum(1 for p in report["properties"] if p["verdict"] == v)
              for v in ("holds", "fails", "vacuous")}
    if dict(s["properties"]) != counts:
        out.append(f"$.summary.properties: {dict(s['properties'])} but the properties "
                   f"count {counts}")
    failing = sum(1 for b in report["builtin"] if b["status"] != "holds")
    if s["builtin_failing"] != failing:
        out.append(f"$.summary.builtin_failing: {s['builtin_failing']} but {failing} fail")
    if s["anomalies"] != len(anomalies):
        out.append(f"$.summary.anomalies: {s['anomalies']} but {len(anomalies)} are listed")
    return out


def write_report(
    report: Mapping[str, Any], out_dir: str | Path, *, pdf: bool = False
) -> list[Path]:
    """Write ``report.json``, ``index.html``, ``junit.xml``, ``results.sarif`` (and
    ``report.pdf`` with ``pdf``) into ``out_dir``; return the paths written.

    Every file is rendered from ``report`` (and the artifacts it names under ``out_dir``).
    """
    from ._html import render_html
    from ._junit import render_junit
    from ._sarif import render_sarif

    problems = validate(report)
    if problems:
        raise ReportError(
            "taskvet: error: the report does not match its schema (a bug in taskvet; please "
            f"report it; nothing was written): {problems[0]}"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    target = out / "report.json"
    target.write_text(json.dumps(report, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    paths.append(target)
    html = render_html(report, out)
    target = out / "index.html"
    target.write_text(html, encoding="utf-8")
    paths.append(target)
    target = out / "junit.xml"
    target.write_text(render_junit(report), encoding="utf-8")
    paths.append(target)
    target = out / "results.sarif"
    target.write_text(json.dumps(render_sarif(report), indent=2) + "\n", encoding="utf-8")
    paths.append(target)
    if pdf:
        from ._pdf import write_pdf

        target = out / "report.pdf"
        write_pdf(html, out, target)
        paths.append(target)
    return paths
