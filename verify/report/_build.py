"""Assemble ``report.json``: every section of the safety report as plain, versioned data."""

from __future__ import annotations

import datetime as _dt
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from automaton import Spec, read_trace

from ._collect import (
    CONTEXT_OF_USE,
    LIMITATIONS,
    PROXY_IS,
    PROXY_IS_NOT,
    Collector,
    Progress,
    automaton_section,
    read_nominal,
)
from ._env import environment

SCHEMA_VERSION = "1.0"
DEFAULT_FUZZ_BUDGET = 20_000
_ORDER = {"fails": 0, "vacuous": 1, "holds": 2}


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def _fuzz_evidence(fuzz: dict[str, Any], name: str) -> dict[str, Any]:
    if fuzz.get("status") != "run":
        return {"status": "not run", "detail": fuzz.get("reason", "")}
    hits = [v for v in fuzz.get("violations", []) if v.get("property") == name]
    traces = fuzz.get("traces", fuzz.get("budget"))
    if hits:
        first = hits[0]
        return {
            "status": "violated",
            "detail": f"{len(hits)} violation(s) in {traces} traces; first at tick "
            f"{first.get('tick')} ({first.get('trace')})",
            "violations": len(hits),
        }
    return {"status": "no violation", "detail": f"{traces} traces", "violations": 0}


def _monitor_evidence(monitor: dict[str, Any], name: str) -> dict[str, Any]:
    if monitor.get("status") != "run":
        return {"status": "not run", "detail": monitor.get("reason", "")}
    if name not in monitor.get("monitored", []):
        return {"status": "not monitorable", "detail": "no verdict on a finite trace"}
    hit = next((v for v in monitor["violations"] if v["property"] == name), None)
    if hit is not None:
        return {
            "status": "violated",
            "detail": f"violated on the {monitor['trace']} trace at tick {hit['tick']} "
            f"(line {hit['line']})",
        }
    return {"status": "holds", "detail": f"holds on the {monitor['trace']} trace "
            f"({monitor['ticks']} ticks)"}


def _g(x: Any) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _replay_evidence(replay: dict[str, Any], name: str) -> dict[str, Any] | None:
    if replay.get("status") != "run":
        return None
    run = next((r for r in replay["runs"] if r["name"] == name), None)
    if run is None:
        run = next((r for r in replay["runs"] if r["name"] == f"fuzz-{name}"), None)
    if run is None:
        return None
    if run["status"] != "run":
        return {"status": run["status"], "detail": run.get("reason", "")}
    o = run["outcome"]
    detail = (
        f"ring delivered: {o.get('ring_delivered')}; "
        f"min clearance {_g(o.get('min_clearance'))} m (d_s {_g(o.get('d_s'))} m); "
        f"realisable: {o.get('realisable')}"
    )
    return {"status": "safe" if o.get("safe") else "unsafe", "detail": detail}


def _traceability(spec: Spec, properties: list[dict[str, Any]]) -> dict[str, Any]:
    """Rows hazard -> requirement -> property -> methods -> verdict -> evidence, and the gaps."""
    by_requirement: dict[str, list[str]] = {k: [] for k in spec.requirements}
    untraced = []
    for item in properties:
        req = item["requirement"]
        if req is None:
            untraced.append(item["name"])
        else:
            by_requirement.setdefault(req, []).append(item["name"])
    verdict_of = {item["name"]: item for item in properties}
    rows: list[dict[str, Any]] = []
    for hid, h in spec.hazards.items():
        reqs = [rid for rid, r in spec.requirements.items() if hid in r.hazards]
        if not reqs:
            rows.append({"hazard": hid, "severity": h.severity, "requirement": None,
                         "property": None, "methods": [], "verdict": "untraced",
                         "evidence": "no requirement mitigates this hazard"})
        for rid in reqs:
            names = by_requirement.get(rid, [])
            if not names:
                rows.append({"hazard": hid, "severity": h.severity, "requirement": rid,
                             "property": None, "methods": [], "verdict": "untraced",
                             "evidence": "no property verifies this requirement"})
            for pname in names:
                item = verdict_of[pname]
                methods = [
                    {"method": m, **ev}
                    for m, ev in item["evidence"].items()
                    if ev is not None and ev["status"] not in ("not run", "not monitorable")
                ]
                evidence = (
                    f"counterexample: {item['counterexample']['trace']}"
                    if item["counterexample"] is not None and item["status"] != "holds"
                    else item["evidence"]["proof"]["detail"]
                )
                rows.append({"hazard": hid, "severity": h.severity, "requirement": rid,
                             "property": pname, "methods": methods,
                             "verdict": item["verdict"], "evidence": evidence})
    hazards_without = [h for h in spec.hazards
                       if not any(h in r.hazards for r in spec.requirements.values())]
    requirements_without = [rid for rid in spec.requirements if not by_requirement.get(rid)]

    return {
        "rows": rows,
        "hazards_without_requirement": hazards_without,
        "requirements_without_property": requirements_without,
        "properties_without_requirement": untraced,
        "by_requirement": by_requirement,
    }


def build_report(
    spec: Spec,
    out_dir: str | Path,
    *,
    command: Sequence[str] = (),
    seed: int = 0,
    fuzz_budget: int = DEFAULT_FUZZ_BUDGET,
    perception: str | Path | None = None,
    mutants: bool = True,
    nominal: str | Path | bool | None = True,
    sets: Sequence[str] = (),
    progress: Progress | None = None,
    date: str | None = None,
) -> dict[str, Any]:
    """Run every kind of evidence on ``spec`` and return the report as JSON data.

    Parameters
    ----------
    spec : Spec
        The loaded spec (after ``--set``).
    out_dir : path
        Where the report goes; artifacts (counterexample traces, fuzz traces, replay
        animations) are written under ``out_dir/artifacts`` now.
    command : sequence of str
        The command line that made the report, for its header (by default the
        ``taskvet report`` command that makes the same report).
    seed : int
        Seed of the fuzz campaign, the replays and the perception benchmark.
    fuzz_budget : int
        Traces of the fuzz campaign (0: no campaign).
    perception : path, optional
        A perception model (``models/tifc.pt``) for section 7.
    mutants : bool
        Run the mutation analysis (the slow part).
    nominal : path, True or None
        The nominal trace to replay and monitor; True means ``traces/nominal.jsonl`` next to
        the spec; None means none.
    sets : sequence of str
        The ``--set NAME=VALUE`` overrides the spec was loaded with.
    progress : callable, optional
        ``progress(phase, done, total)``.
    date : str, optional
        The report's date (ISO 8601, UTC); now by default. It is the only field that differs
        between two runs of the same command.

    Returns
    -------
    dict
        Data valid against ``report.schema.json``.
    """
    from verify.logic.properties import parse_assumptions, parse_properties

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    col = Collector(spec, out, seed=seed, fuzz_budget=fuzz_budget, progress=progress)
    props = {p.name: p for p in parse_properties(spec)}
    assumptions = parse_assumptions(spec)

    report, check_data = col.check()
    mutation = col.mutants(report, mutants)
    fuzz = col.fuzz()

    if nominal is True:
        nominal_path: Path | None = Path(spec.file).parent / "traces" / "nominal.jsonl"
    elif nominal is None or nominal is False:
        nominal_path = None
    else:
        nominal_path = Path(nominal)
    nominal_samples, nominal_source = read_nominal(nominal_path)
    monitor = (
        col.monitor("nominal", nominal_samples)
        if nominal_samples is not None
        else {"status": "not run", "reason": nominal_source}
    )

    jobs: list[tuple[str, str, list[Any]]] = []
    if nominal_samples is not None:
        jobs.append(("nominal", nominal_source, nominal_samples))
    for r in report.results:
        if r.counterexample is not None:
            kind = "witness" if r.status == "holds" else "counterexample"
            jobs.append((r.name, f"{kind} of {r.name}", list(r.counterexample.samples)))
    # a fuzz violation of a property without a counterexample of its own: its first trace
    seen = {r.name for r in report.results if r.counterexample is not None}
    for v in fuzz.get("violations", []):
        name, trace = str(v.get("property")), out / str(v.get("trace"))
        if name in seen or name not in props or not trace.is_file():
            continue
        seen.add(name)
        jobs.append((f"fuzz-{name}", f"fuzz trace {v['trace']} violating {name}",
                     list(read_trace(str(trace)))))
    replay = col.replays(jobs)
    perception_data = col.perception(Path(perception) if perception is not None else None)

    # ---------------------------------------------------------------- properties, evidence
    results = {r["name"]: r for r in check_data["results"]}
    properties = []
    for name, p in props.items():
        r = results[name]
        node = spec.source.node(p.path)
        item = {
            "name": name,
            "kind": p.kind,
            "requirement": p.requirement,
            "description": p.description,
            "text": dict(p.texts),
            "line": p.line,
            "column": node.column if node is not None else 1,
            "path": p.path,
            "status": r["status"],
            "message": r["message"],
            "assumptions": r["assumptions"],
            "counterexample": r["counterexample"],
            "evidence": {
                "proof": {
                    "status": r["status"],
                    "detail": r["message"]
                    or f"exhaustive over {check_data['configurations']} configurations",
                },
                "fuzzing": _fuzz_evidence(fuzz, name),
                "monitor": _monitor_evidence(monitor, name),
                "replay": _replay_evidence(replay, name),
            },
        }
        verdict = r["status"]
        if verdict == "holds" and any(
            item["evidence"][m] is not None and item["evidence"][m]["status"] == "violated"
            for m in ("fuzzing", "monitor")
        ):
            verdict = "fails"  # the proof and the run disagree: an anomaly either way
            col.anomalies.append({
                "kind": "disagreement",
                "name": name,
                "message": "proved to hold, but a fuzz trace or the nominal trace violates it",
            })
        item["verdict"] = verdict
        properties.append(item)
    builtin = [r for r in check_data["results"] if r["kind"] == "builtin"]

    # ---------------------------------------------------------------- traceability matrix
    traceability = _traceability(spec, properties)
    hazards_without = traceability["hazards_without_requirement"]
    requirements_without = traceability["requirements_without_property"]
    by_requirement = traceability.pop("by_requirement")

    # ---------------------------------------------------------------------- anomalies
    anomalies = list(col.anomalies)
    for item in properties:
        if item["status"] != "holds":
            anomalies.append({"kind": "property", "name": item["name"],
                              "message": f"{item['status']}: {item['message']}"})
    for r in builtin:
        if r["status"] != "holds":
            anomalies.append({"kind": "builtin", "name": r["name"], "message": r["message"]})
    for hname in hazards_without:
        anomalies.append({"kind": "traceability", "name": hname,
                          "message": "hazard without a requirement"})
    for rid in requirements_without:
        anomalies.append({"kind": "traceability", "name": rid,
                          "message": "requirement without a property"})
    for m in mutation.get("survivors", []):
        anomalies.append({"kind": "mutant", "name": m["name"],
                          "message": f"survives the property suite: {m['description']}"})
    for v in fuzz.get("violations", []):
        anomalies.append({"kind": "fuzzing", "name": str(v.get("property")),
                          "message": f"violated on fuzz trace {v.get('trace')} at tick "
                          f"{v.get('tick')}"})
    for d in fuzz.get("disagreements", []):
        anomalies.append({"kind": "fuzzing", "name": "disagreement", "message": str(d)})
    if replay.get("status") == "run":
        for run in replay["runs"]:
            o = run.get("outcome")
            if run["name"] == "nominal" and o is not None and not o.get("safe"):
                anomalies.append({"kind": "replay", "name": "nominal",
                                  "message": "the nominal run is not safe in the proxy"})
    not_run = [
        {"section": name, "reason": data["reason"]}
        for name, data in (("mutation", mutation), ("fuzzing", fuzz), ("replay", replay),
                           ("monitor", monitor), ("perception", perception_data))
        if data.get("status") == "not run"
    ]

    findings = [a for a in anomalies if a["kind"] in
                ("property", "builtin", "fuzzing", "disagreement")]
    counts = {s: sum(1 for i in properties if i["verdict"] == s)
              for s in ("holds", "fails", "vacuous")}
    cmd = list(command)
    if not cmd:
        cmd = ["taskvet", "report", spec.file, "--out", str(out_dir), "--fuzz-budget",
               str(fuzz_budget), "--seed", str(seed)]
        if perception is not None:
            cmd += ["--perception", str(perception)]
        for pair in sets:
            cmd += ["--set", pair]
    env = environment(cmd)
    return {
        "schema_version": SCHEMA_VERSION,
        "date": date or _now(),
        "summary": {
            "verdict": "findings" if findings else "pass",
            "properties": counts,
            "builtin_failing": sum(1 for r in builtin if r["status"] != "holds"),
            "anomalies": len(anomalies),
        },
        "identification": {
            "title": f"Safety report: {spec.name}",
            "spec": {"name": spec.name, "file": spec.file, "sha256": spec.sha256,
                     "description": spec.description.strip()},
            "context_of_use": CONTEXT_OF_USE.format(name=spec.name, file=spec.file),
            "proxy": {"is": PROXY_IS, "is_not": PROXY_IS_NOT},
        },
        "reproducibility": {
            **env,
            "spec_sha256": spec.sha256,
            "seed": seed,
            "seeds": {"fuzz": seed, "replay": seed, "perception_benchmark": seed},
            "fuzz_budget": fuzz_budget,
            "sets": list(sets),
            "mutants": mutants,
        },
        "automaton": automaton_section(spec),
        "hazards": [{"id": k, "description": h.description, "harm": h.harm,
                     "severity": h.severity,
                     "requirements": [rid for rid, r in spec.requirements.items()
                                      if k in r.hazards]}
                    for k, h in spec.hazards.items()],
        "requirements": [{"id": k, "text": r.text, "hazards": list(r.hazards),
                          "properties": by_requirement.get(k, [])}
                         for k, r in spec.requirements.items()],
        "traceability": traceability,
        "properties": properties,
        "builtin": builtin,
        "model": {"configurations": check_data["configurations"], "edges": check_data["edges"]},
        "mutation": mutation,
        "fuzzing": fuzz,
        "monitor": monitor,
        "replay": replay,
        "perception": perception_data,
        "assumptions": [{"name": a.name, "ltl": a.text} for a in assumptions],
        "limitations": LIMITATIONS,
        "anomalies": anomalies,
        "not_run": not_run,
    }
