"""Safety reports for review: ``taskvet report SPEC --out DIR``.

:func:`build_report` runs every kind of evidence on a spec (the proofs of ``taskvet check`` with
mutation adequacy, a fuzz campaign, runtime monitors on the nominal trace, the 2D proxy replay of
the nominal run and of every counterexample, and, given a model, the perception figures) and
returns ``report.json``'s data; :func:`write_report` renders it:

* ``DIR/report.json``: the single source of truth, valid against :data:`SCHEMA_PATH`
  (``schema_version`` says which);
* ``DIR/index.html``: one self-contained page (SVG plots and GIF replays inline);
* ``DIR/junit.xml``: one testcase per property, its hazards, requirement, the spec's hash and
  the seed as properties;
* ``DIR/results.sarif``: SARIF 2.1.0, one result per violated property at its line in the YAML,
  the counterexample as a code flow;
* ``DIR/report.pdf`` with ``pdf=True`` (WeasyPrint: ``pip install 'taskvet[report-pdf]'``).

Two runs of the same command give the same files but for the report's ``date``.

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

from ._build import DEFAULT_FUZZ_BUDGET, SCHEMA_VERSION, build_report

__all__ = [
    "DEFAULT_FUZZ_BUDGET",
    "SCHEMA_PATH",
    "SCHEMA_VERSION",
    "ReportError",
    "build_report",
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
    """Every way ``report`` breaks the schema, as ``$.path: message`` lines (empty: valid)."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(load_schema())
    out = []
    for err in sorted(validator.iter_errors(report), key=lambda e: list(map(str, e.path))):
        path = "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in err.path)
        out.append(f"{path}: {err.message}")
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
            f"report it): {problems[0]}"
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
