"""Assemble ``report.json``: every section of the safety report as plain, versioned data."""

from __future__ import annotations

import dataclasses
import datetime as _dt
import shutil
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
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
from ._env import environment, spec_version
from ._probrisk import DEFAULT_SMC_RUNS, error_model_next_to, risk_anomalies, risk_section
from ._risk import assess_hazards, risk_summary, sign_off_blocks
from ._thresholds import thresholds_section

SCHEMA_VERSION = "1.0"
DEFAULT_FUZZ_BUDGET = 20_000
_ORDER = {"fails": 0, "vacuous": 1, "holds": 2}
#: Anomaly kinds that make the verdict "findings" (the others are open items to review).
FINDING_KINDS = ("property", "builtin", "fuzzing", "disagreement", "risk")
__all__ = ["DEFAULT_FUZZ_BUDGET", "DEFAULT_SMC_RUNS", "FINDING_KINDS", "SCHEMA_VERSION",
           "ReportOptions", "build_report"]


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def _fuzz_evidence(fuzz: dict[str, Any], name: str) -> dict[str, Any]:
    if fuzz.get("status") != "run":
        return {"status": "not run", "detail": fuzz.get("reason", "")}
    hits = [v for v in fuzz.get("violations", []) if v.get("property") == name]
    if not hits and "monitored" in fuzz and name not in fuzz["monitored"]:
        return {"status": "not checkable",
                "detail": "a finite fuzz trace can only show a violation of a safety "
                "property; this liveness property is neither confirmed nor refuted by it"}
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
    return {"status": "no violation", "detail": f"not violated on the {monitor['trace']} "
            f"trace ({monitor['ticks']} ticks)"}


def _g(x: Any) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def _replay_evidence(
    replay: dict[str, Any], name: str, verdict: str
) -> dict[str, Any] | None:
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
    if verdict == "holds" or not o.get("safe"):
        status = "safe" if o.get("safe") else "unsafe"
        if o.get("realisable") is False:
            # a witness whose inputs run ahead of the plant: the outcome is that of the
            # replay waiting for the arm, not of the inputs as written
            status += ", not realisable as written"
            detail = (f"the inputs are not physically realisable as written (diverged at "
                      f"{o.get('divergence')}); from there the replay held each sample that "
                      f"claims at_goal until the arm got there; {detail}")
        return {"status": status, "detail": detail}
    # a counterexample that the proxy survives is not a pass: say what the replay shows
    shows = ("the counterexample is physically realisable and the proxy stayed safe in this run"
             if o.get("realisable") else
             "the counterexample is not physically realisable in the proxy")
    return {"status": "realisable, proxy safe" if o.get("realisable") else "not realisable",
            "detail": f"{shows}; {detail}"}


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


@dataclass(frozen=True)
class ReportOptions:
    """How a report is made; every field has the default of ``taskvet report``.

    Attributes
    ----------
    command : sequence of str
        The command line that made the report, for its header (by default the
        ``taskvet report`` command that makes the same report).
    seed : int
        Seed of the fuzz campaign, the replays and the perception benchmark.
    fuzz_budget : int
        Traces of the fuzz campaign (0: no campaign).
    perception : path, optional
        A perception model (``models/tifc.pt``) for the perception section.
    perception_data : path, optional
        Recorded held-out trials (JSON Lines, as ``taskvet episodes`` writes them) to measure
        the model on, e.g. ``models/tifc_eval/heldout_episodes.jsonl`` for ``models/tifc.pt``;
        without it, the held-out synthetic benchmark.
    mutants : bool
        Run the mutation analysis (the slow part).
    workers : int
        Processes that judge the mutants (the same report for any number).
    nominal : path, True or None
        The nominal trace to replay and monitor; True means ``traces/nominal.jsonl`` next to
        the spec; None means none.
    sets : sequence of str
        The ``--set NAME=VALUE`` overrides the spec was loaded with.
    date : str, optional
        The report's date (ISO 8601, UTC); now by default.
    probabilities : mapping
        Hazard id -> probability level of the spec's ``risk:`` matrix, from an error model
        (``taskvet risk``); a hazard not named is "not estimated".
    probability_source : str
        Where the probabilities come from (the error model and the command), for the record.
    document_id, revision : str
        The report's document id (default ``SR-<spec name>``) and revision (IEC 62304).
    sign_off : mapping
        ``{prepared_by|reviewed_by|approved_by: {name, role, date}}`` (``--sign-off FILE``);
        a block not given prints as blank lines to sign.
    error_model : path, optional
        The perception error model of the Risk section (``taskvet risk fit``); by default the
        one shipped next to ``perception`` (``NAME_error_model.json``), if there is one.
    experiment : path, optional
        A recorded closed-loop experiment (``taskvet experiment --json``) that validates the
        error model; without one the Risk section says "not validated".
    risk_smc : int
        Simulated tasks per risk for the interval beside each exact value (0: none).
    tune : path, optional
        A recorded ``taskvet tune --json`` file for the Thresholds section.
    tune_box : sequence of str
        ``NAME=LO:HI`` items: compute the Thresholds section over this box instead.
    """

    command: Sequence[str] = ()
    seed: int = 0
    fuzz_budget: int = DEFAULT_FUZZ_BUDGET
    perception: str | Path | None = None
    perception_data: str | Path | None = None
    mutants: bool = True
    workers: int = 1
    nominal: str | Path | bool | None = True
    sets: Sequence[str] = ()
    date: str | None = None
    probabilities: Mapping[str, str] = dataclasses.field(default_factory=dict)
    probability_source: str = ""
    document_id: str | None = None
    revision: str = "draft"
    sign_off: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    error_model: str | Path | None = None
    experiment: str | Path | None = None
    risk_smc: int = DEFAULT_SMC_RUNS
    tune: str | Path | None = None
    tune_box: Sequence[str] = ()

    def error_model_path(self) -> tuple[Path | None, str]:
        """The Risk section's error model and where it comes from (or None and why not)."""
        if self.error_model is not None:
            return Path(self.error_model), f"given: {self.error_model}"
        if self.perception is None:
            return None, "no --perception MODEL or --error-model FILE was given"
        shipped = error_model_next_to(self.perception)
        if shipped.is_file():
            return shipped, f"shipped next to the perception model {self.perception}"
        return None, (f"no error model next to {self.perception} (looked for {shipped}); fit "
                      f"one with taskvet risk fit {self.perception} --spec SPEC --out "
                      f"{shipped}, or give --error-model FILE")

    def nominal_path(self, spec: Spec) -> Path | None:
        if self.nominal is True:
            return Path(spec.file).parent / "traces" / "nominal.jsonl"
        if self.nominal is None or self.nominal is False:
            return None
        return Path(self.nominal)

    def command_line(self, spec: Spec, out_dir: str | Path) -> list[str]:
        cmd = list(self.command)
        if cmd:
            return cmd
        cmd = ["taskvet", "report", spec.file, "--out", str(out_dir), "--fuzz-budget",
               str(self.fuzz_budget), "--seed", str(self.seed)]
        if self.perception is not None:
            cmd += ["--perception", str(self.perception)]
        if self.perception_data is not None:
            cmd += ["--perception-data", str(self.perception_data)]
        if self.error_model is not None:
            cmd += ["--error-model", str(self.error_model)]
        if self.experiment is not None:
            cmd += ["--experiment", str(self.experiment)]
        if self.risk_smc != DEFAULT_SMC_RUNS:
            cmd += ["--risk-smc", str(self.risk_smc)]
        if self.tune is not None:
            cmd += ["--tune", str(self.tune)]
        for item in self.tune_box:
            cmd += ["--tune-param", item]
        for pair in self.sets:
            cmd += ["--set", pair]
        return cmd


def build_report(
    spec: Spec,
    out_dir: str | Path,
    options: ReportOptions | None = None,
    *,
    progress: Progress | None = None,
    **fields: Any,
) -> dict[str, Any]:
    """Run every kind of evidence on ``spec`` and return the report as JSON data.

    ``options`` says how (a :class:`ReportOptions`); its fields may also be given as keywords
    (``build_report(spec, out, seed=0, fuzz_budget=20_000)``), which replace those of
    ``options``. Artifacts (counterexample traces, fuzz traces, replay animations) are written
    under ``out_dir/artifacts`` now. ``progress(phase, done, total)`` is called as each phase
    advances. The result is valid against ``report.schema.json``; two runs of the same options
    differ only in ``date`` and ``timings``.
    """
    opts = dataclasses.replace(options or ReportOptions(), **fields)
    return _Report(spec=spec, out=Path(out_dir), opts=opts, progress=progress,
                   out_arg=out_dir).build()


class _Report:
    """One report being built: each evidence phase timed, then one method per section."""

    def __init__(
        self, spec: Spec, out: Path, opts: ReportOptions, progress: Progress | None,
        out_arg: str | Path,
    ) -> None:
        from verify.logic.properties import parse_assumptions, parse_properties

        out.mkdir(parents=True, exist_ok=True)
        self.spec, self.out, self.opts, self.out_arg = spec, out, opts, out_arg
        self.col = Collector(spec, out, seed=opts.seed, fuzz_budget=opts.fuzz_budget,
                             progress=progress)
        self.props = {p.name: p for p in parse_properties(spec)}
        self.assumptions = parse_assumptions(spec)
        self.timings: dict[str, Any] = {}

    def _timed(self, phase: str, fn: Any, *args: Any) -> Any:
        t0 = time.perf_counter()
        value = fn(*args)
        self.timings[phase] = round(time.perf_counter() - t0, 6)
        return value

    def _announced(self, phase: str, shown: bool, fn: Any) -> Any:
        """``fn()`` timed, with a progress bar when the phase has work to do."""
        if shown:
            self.col.progress(phase, 0, 1)
        value = self._timed(phase, fn)
        if shown:
            self.col.progress(phase, 1, 1)
        return value

    # ------------------------------------------------------------------------- evidence

    def gather(self) -> None:
        # the sections that read recorded files first: a bad file fails before the long run
        col = self.col
        self.risks = self._announced(
            "risk", bool(self.spec.risks) and self.opts.error_model_path()[0] is not None,
            self._risks)
        self.thresholds = self._announced(
            "thresholds", self.opts.tune is not None or bool(self.opts.tune_box),
            lambda: thresholds_section(self.spec, recorded=self.opts.tune,
                                       box_items=self.opts.tune_box,
                                       error_model=self.opts.error_model_path()[0]))
        self.check_report, self.check_data, results_seconds = self._timed("check", col.check)
        self.timings["check"] = {"total": self.timings["check"], "results": results_seconds}
        self.mutation = self._timed("mutation", col.mutants, self.check_report,
                                    self.opts.mutants, self.opts.workers)
        self.fuzz = self._timed("fuzz", col.fuzz)
        samples, source = read_nominal(self.opts.nominal_path(self.spec))
        self.monitor = self._timed(
            "monitor",
            lambda: col.monitor("nominal", samples) if samples is not None
            else {"status": "not run", "reason": source},
        )
        self.replay = self._timed("replay", col.replays, self._replay_jobs(samples, source))
        model = self.opts.perception
        data = self.opts.perception_data
        self.perception = self._timed("perception", col.perception,
                                      Path(model) if model is not None else None,
                                      Path(data) if data is not None else None)

    def _risks(self) -> dict[str, Any]:
        from automaton.errors import UnsupportedSpecError

        path, origin = self.opts.error_model_path()
        seconds: dict[str, float] = {}
        try:
            section = risk_section(self.spec, error_model=path, origin=origin,
                                   experiment=self.opts.experiment, smc_runs=self.opts.risk_smc,
                                   seed=self.opts.seed, out_dir=self.out, seconds=seconds)
            if seconds:
                self.timings["risks"] = seconds
            return section
        except UnsupportedSpecError as exc:
            if self.opts.error_model is not None:
                raise  # a model the user named must fit the spec
            return {"status": "not run", "reason": f"the error model {origin}: {exc}"}

    def _replay_jobs(
        self, samples: list[Any] | None, source: str
    ) -> list[tuple[str, str, list[Any]]]:
        jobs: list[tuple[str, str, list[Any]]] = []
        if samples is not None:
            jobs.append(("nominal", source, samples))
        for r in self.check_report.results:
            if r.counterexample is not None:
                kind = "witness" if r.status == "holds" else "counterexample"
                jobs.append((r.name, f"{kind} of {r.name}", list(r.counterexample.samples)))
        # a fuzz violation of a property without a counterexample of its own: its first trace
        seen = {r.name for r in self.check_report.results if r.counterexample is not None}
        for v in self.fuzz.get("violations", []):
            name, trace = str(v.get("property")), self.out / str(v.get("trace"))
            if name in seen or name not in self.props or not trace.is_file():
                continue
            seen.add(name)
            jobs.append((f"fuzz-{name}", f"fuzz trace {v['trace']} violating {name}",
                         list(read_trace(str(trace)))))
        return jobs

    # ------------------------------------------------------------------------- sections

    def properties(self) -> list[dict[str, Any]]:
        """Each property with its evidence per method and its verdict."""
        results = {r["name"]: r for r in self.check_data["results"]}
        out = []
        for name, p in self.props.items():
            r = results[name]
            node = self.spec.source.node(p.path)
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
                        or f"exhaustive over {self.check_data['configurations']} configurations",
                    },
                    "fuzzing": _fuzz_evidence(self.fuzz, name),
                    "monitor": _monitor_evidence(self.monitor, name),
                    "replay": _replay_evidence(self.replay, name, r["status"]),
                },
            }
            verdict = r["status"]
            if verdict == "holds" and any(
                item["evidence"][m] is not None and item["evidence"][m]["status"] == "violated"
                for m in ("fuzzing", "monitor")
            ):
                verdict = "fails"  # the proof and the run disagree: an anomaly either way
                self.col.anomalies.append({
                    "kind": "disagreement",
                    "name": name,
                    "message": "proved to hold, but a fuzz trace or the nominal trace violates it",
                })
            item["verdict"] = verdict
            out.append(item)
        return out

    def anomalies(
        self,
        properties: list[dict[str, Any]],
        builtin: list[dict[str, Any]],
        traceability: dict[str, Any],
        hazards: list[dict[str, Any]],
    ) -> list[dict[str, str]]:
        """Everything a reviewer must look at, in a fixed order."""
        anomalies = list(self.col.anomalies)
        for item in properties:
            if item["status"] != "holds":
                anomalies.append({"kind": "property", "name": item["name"],
                                  "message": f"{item['status']}: {item['message']}"})
        for r in builtin:
            if r["status"] != "holds":
                anomalies.append({"kind": "builtin", "name": r["name"], "message": r["message"]})
        for hname in traceability["hazards_without_requirement"]:
            anomalies.append({"kind": "traceability", "name": hname,
                              "message": "hazard without a requirement"})
        for rid in traceability["requirements_without_property"]:
            anomalies.append({"kind": "traceability", "name": rid,
                              "message": "requirement without a property"})
        for h in hazards:  # ISO 14971: a risk not acceptable needs further risk control
            if h["acceptable"] is False:
                anomalies.append({"kind": "risk level", "name": h["id"], "message": (
                    f"risk {h['risk_level']} is not acceptable ({h['severity']}, "
                    f"{h['probability']}: {h['probability_source']})")})
        for m in self.mutation.get("survivors", []):
            anomalies.append({"kind": "mutant", "name": m["name"],
                              "message": f"survives the property suite: {m['description']}"})
        for v in self.fuzz.get("violations", []):
            anomalies.append({"kind": "fuzzing", "name": str(v.get("property")),
                              "message": f"violated on fuzz trace {v.get('trace')} at tick "
                              f"{v.get('tick')}"})
        anomalies += risk_anomalies(self.risks)
        for d in self.fuzz.get("disagreements", []):
            anomalies.append({"kind": "fuzzing", "name": "disagreement", "message": str(d)})
        if self.replay.get("status") == "run":
            for run in self.replay["runs"]:
                o = run.get("outcome")
                if run["name"] == "nominal" and o is not None and not o.get("safe"):
                    anomalies.append({"kind": "replay", "name": "nominal",
                                      "message": "the nominal run is not safe in the proxy"})
                elif run["name"] == "nominal" and o is not None and not o.get("realisable"):
                    anomalies.append({"kind": "replay", "name": "nominal",
                                      "message": "the nominal run is not realisable in the "
                                      f"proxy (diverged at tick {o.get('diverged_at')})"})
        return anomalies

    def not_run(self) -> list[dict[str, str]]:
        sections = (("mutation", self.mutation), ("fuzzing", self.fuzz),
                    ("replay", self.replay), ("monitor", self.monitor),
                    ("perception", self.perception))
        out = [{"section": name, "reason": data["reason"]}
               for name, data in sections if data.get("status") == "not run"]
        if self.spec.risks and self.risks.get("status") == "not run":
            out.append({"section": "risk", "reason": self.risks["reason"]})
        if shutil.which("dot") is None:
            out.append({"section": "diagram",
                        "reason": "Graphviz 'dot' is not installed (apt-get install graphviz)"})
        return out

    def identification(self) -> dict[str, Any]:
        spec = self.spec
        return {
            "title": f"Safety report: {spec.name}",
            "spec": {"name": spec.name, "file": spec.file, "sha256": spec.sha256,
                     "description": spec.description.strip(),
                     "repository": spec_version(spec.file)},
            "context_of_use": CONTEXT_OF_USE.format(name=spec.name, file=spec.file),
            "proxy": {"is": PROXY_IS, "is_not": PROXY_IS_NOT},
        }

    def reproducibility(self) -> dict[str, Any]:
        o = self.opts
        return {
            **environment(o.command_line(self.spec, self.out_arg)),
            "spec_sha256": self.spec.sha256,
            "seed": o.seed,
            "seeds": {"fuzz": o.seed, "replay": o.seed, "perception_benchmark": o.seed},
            "fuzz_budget": o.fuzz_budget,
            "sets": list(o.sets),
            "mutants": o.mutants,
        }

    def hazards_and_requirements(
        self, by_requirement: dict[str, list[str]]
    ) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        spec = self.spec
        hazards = [{"id": k, "description": h.description, "harm": h.harm,
                    "severity": h.severity,
                    "requirements": [rid for rid, r in spec.requirements.items()
                                     if k in r.hazards]}
                   for k, h in spec.hazards.items()]
        requirements = [{"id": k, "text": r.text, "hazards": list(r.hazards),
                         "properties": by_requirement.get(k, []), "control": r.control}
                        for k, r in spec.requirements.items()]
        return hazards, requirements

    def risk(self, hazards: list[dict[str, Any]], properties: list[dict[str, Any]]) -> None:
        """ISO 14971 per hazard: probability, risk level, acceptability, controls, residual."""
        assess_hazards(self.spec, hazards, properties, probabilities=self.opts.probabilities,
                       source=self.opts.probability_source, risks=self.risks)

    def document(self) -> dict[str, Any]:
        """IEC 62304 record: document id and revision, the spec's version, the sign-off."""
        return {
            "id": self.opts.document_id or f"SR-{self.spec.name}",
            "revision": self.opts.revision,
            "sign_off": sign_off_blocks(self.opts.sign_off),
        }

    def build(self) -> dict[str, Any]:
        self.gather()
        properties = self.properties()
        builtin = [r for r in self.check_data["results"] if r["kind"] == "builtin"]
        traceability = _traceability(self.spec, properties)
        by_requirement = traceability.pop("by_requirement")
        hazards, requirements = self.hazards_and_requirements(by_requirement)
        self.risk(hazards, properties)
        anomalies = self.anomalies(properties, builtin, traceability, hazards)
        findings = [a for a in anomalies if a["kind"] in FINDING_KINDS]
        counts = {s: sum(1 for i in properties if i["verdict"] == s)
                  for s in ("holds", "fails", "vacuous")}
        return {
            "schema_version": SCHEMA_VERSION,
            "date": self.opts.date or _now(),
            "document": self.document(),
            "summary": {
                "verdict": "findings" if findings else "pass",
                "properties": counts,
                "builtin_failing": sum(1 for r in builtin if r["status"] != "holds"),
                "anomalies": len(anomalies),
            },
            "identification": self.identification(),
            "reproducibility": self.reproducibility(),
            "automaton": automaton_section(self.spec),
            "hazards": hazards,
            "requirements": requirements,
            "risk_management": risk_summary(self.spec, hazards),
            "traceability": traceability,
            "properties": properties,
            "builtin": builtin,
            "model": {"configurations": self.check_data["configurations"],
                      "edges": self.check_data["edges"]},
            "mutation": self.mutation,
            "fuzzing": self.fuzz,
            "monitor": self.monitor,
            "replay": self.replay,
            "perception": self.perception,
            "risks": self.risks,
            "thresholds": self.thresholds,
            "assumptions": [{"name": a.name, "ltl": a.text} for a in self.assumptions],
            "limitations": LIMITATIONS,
            "anomalies": anomalies,
            "not_run": self.not_run(),
            "timings": self.timings,
        }
