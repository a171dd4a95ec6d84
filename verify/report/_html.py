"""``index.html``: the report as one self-contained page, rendered from ``report.json``'s data.

Plots are inline SVG; the automaton diagram is Graphviz's SVG of the report's DOT text; replay
animations (GIF) and replay timelines are inlined as ``data:`` URIs from the artifacts the
report names (their sha256 is checked). Nothing is fetched: the page reads offline.
"""

from __future__ import annotations

import base64
import hashlib
import math
import re
import shutil
import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from . import _svg

_MIME = {".gif": "image/gif", ".svg": "image/svg+xml", ".png": "image/png"}


def diagram_svg(dot: str) -> tuple[str | None, str]:
    """Graphviz's SVG of ``dot`` for inlining (no XML prolog), or None and why not."""
    exe = shutil.which("dot")
    if exe is None:
        return None, "Graphviz 'dot' is not installed (apt-get install graphviz)"
    try:
        res = subprocess.run(
            [exe, "-Tsvg"], input=dot, capture_output=True, text=True, timeout=60, check=False
        )
    except (OSError, subprocess.SubprocessError) as exc:
        return None, f"dot failed: {exc}"
    if res.returncode != 0:
        return None, f"dot failed: {res.stderr.strip()}"
    svg = res.stdout
    start = svg.find("<svg")
    svg = svg[start:] if start >= 0 else svg
    svg = re.sub(r"<!--.*?-->", "", svg, flags=re.S)
    return svg, ""


def data_uri(out_dir: Path, ref: Mapping[str, Any] | None) -> tuple[str | None, str]:
    """A ``data:`` URI of an artifact ``{path, sha256}``, or None and why not."""
    if not ref:
        return None, "no file"
    path = out_dir / str(ref["path"])
    if not path.exists():
        return None, f"{ref['path']} is missing"
    raw = path.read_bytes()
    if hashlib.sha256(raw).hexdigest() != ref.get("sha256"):
        return None, f"{ref['path']} does not match the sha256 in report.json"
    mime = _MIME.get(path.suffix, "application/octet-stream")
    return f"data:{mime};base64,{base64.b64encode(raw).decode('ascii')}", ""


def _fmt(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.4g}"
    return str(value)


def _timeline(report: Mapping[str, Any], name: str, cex: Mapping[str, Any]) -> str:
    auto = report["automaton"]
    real_in = {
        i["name"]: (i["min"] if i["min"] is not None else -math.inf,
                    i["max"] if i["max"] is not None else math.inf)
        for i in auto["inputs"] if i["type"] == "real"
    }
    real_out = {
        o["name"]: (o["min"] if o["min"] is not None else -math.inf,
                    o["max"] if o["max"] is not None else math.inf)
        for o in auto["outputs"] if o["type"] == "real"
    }
    thresholds = {k: [(p, float(v)) for p, v in ts] for k, ts in auto["thresholds"].items()}
    return _svg.timeline(
        cex["steps"],
        states=[s["name"] for s in auto["states"]],
        real_inputs=real_in,
        real_outputs=real_out,
        thresholds=thresholds,
        loop_start=cex.get("loop_start"),
        title=f"{name}: {'witness' if cex.get('witness') else 'counterexample'}",
    )


def _upper_bound(text: str) -> float | None:
    """The number of an upper bound ``"<= 0.05"``, else None."""
    op, _, number = text.partition(" ")
    try:
        return float(number) if op in ("<=", "<") else None
    except ValueError:
        return None


def render_html(report: Mapping[str, Any], out_dir: Path) -> str:
    """The page's HTML text."""
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("verify.report", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["fmt"] = _fmt
    diagram, diagram_note = diagram_svg(report["automaton"]["dot"])
    timelines = {}
    for p in report["properties"] + report["builtin"]:
        if p.get("counterexample"):
            timelines[p["name"]] = _timeline(report, p["name"], p["counterexample"])
    images: dict[str, dict[str, Any]] = {}
    replay = report["replay"]
    if replay.get("status") == "run":
        for run in replay["runs"]:
            entry: dict[str, Any] = {}
            for kind in ("animation", "timeline"):
                uri, why = data_uri(out_dir, run.get(kind))
                entry[kind] = uri
                entry[f"{kind}_note"] = why or run.get(f"{kind}_error", "")
            images[run["name"]] = entry
    perception = report["perception"]
    plots = {}
    if perception.get("status") == "run":
        rel = perception["reliability"]
        plots["reliability"] = _svg.reliability(rel["confidence"], rel["accuracy"], rel["count"])
        plots["confusion"] = _svg.confusion(perception["confusion"], perception["classes"])
    trade = (report.get("thresholds") or {}).get("tradeoff")
    roles = trade["objectives"] if trade else {}
    if trade and "misread" in roles and "time" in roles:
        bound = _upper_bound(trade["bounds"].get(roles["misread"], ""))
        plots["front"] = _svg.front(
            trade["settings"], x_key=roles["time"], y_key=roles["misread"],
            scale_x=trade["period"], front_points=trade["front"],
            recommended=trade["recommended"], spec_setting=trade["spec_setting"], bound=bound)
    states = [s["name"] for s in report["automaton"]["states"]]
    colours = {s: _svg.state_colour(states, s) for s in states}
    template = env.get_template("report.html.j2")
    css = (Path(__file__).with_name("templates") / "report.css").read_text(encoding="utf-8")
    view = dict(report)  # a report.json of before these sections renders as well
    for key in ("risks", "thresholds"):
        view.setdefault(key, {"status": "not run", "reason": "not in this report.json"})
    return template.render(
        r=view,
        css=css,
        diagram=diagram,
        diagram_note=diagram_note,
        timelines=timelines,
        images=images,
        plots=plots,
        colours=colours,
        runs={run["name"]: run for run in replay.get("runs", [])},
    )
