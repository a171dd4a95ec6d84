"""The report's probabilistic risk section: how often the network's errors make the supervisor
do harm (``taskvet risk``), and whether the closed loop agrees.

Every risk of the spec's ``risks:`` is computed exactly on the product of the supervisor with
the perception model's error model (by default the one shipped next to the model:
``models/tifc_error_model.json`` for ``models/tifc.pt``), with a simulated 95 % interval, its
bound and verdict, the requirement and hazards it speaks to, and the error model's assumptions
with their provenance. Given a recorded closed-loop experiment (``taskvet experiment --json``),
each risk whose quantity the loop measures is shown beside the loop's rate and its interval;
a prediction outside the measured interval is an open anomaly. Without one the section says
that the model is not validated.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from automaton import Spec
from automaton.errors import TaskvetError
from verify.report._collect import ARTIFACTS

#: Simulated tasks per risk by default (the interval beside each exact value).
DEFAULT_SMC_RUNS = 10_000
NOT_VALIDATED = "not validated: no recorded closed-loop experiment was given (--experiment FILE)"


class EvidenceFileError(TaskvetError, ValueError):
    """A recorded result the report was given (an experiment, a tuning) is missing, not JSON,
    or lacks a field; the message names the file and the field."""


def error_model_next_to(model: str | Path) -> Path:
    """The error model shipped next to a perception model: ``NAME_error_model.json``."""
    path = Path(model)
    return path.with_name(f"{path.stem}_error_model.json")


def read_json(path: str | Path, option: str) -> dict[str, Any]:
    """A recorded JSON object; an :class:`EvidenceFileError` naming the file otherwise."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise EvidenceFileError(f"taskvet: error: {option} {path}: cannot read it "
                                f"({exc.strerror or exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise EvidenceFileError(f"taskvet: error: {path}:{exc.lineno}:{exc.colno}: not JSON "
                                f"({exc.msg})") from None
    if not isinstance(data, dict):
        raise EvidenceFileError(f"taskvet: error: {path}: $: expected a JSON object, got "
                                f"{type(data).__name__}")
    return data


def field(data: Mapping[str, Any], path: str, file: str | Path, kind: type | tuple[type, ...],
          what: str) -> Any:
    """``data`` at the dotted ``path`` ("summary.runs"), of type ``kind``; else an error that
    names the file, the field and what to write."""
    node: Any = data
    shown = "$"
    for key in path.split("."):
        if isinstance(node, list) and key.isdigit():
            shown += f"[{key}]"
            if int(key) >= len(node):
                raise EvidenceFileError(f"taskvet: error: {file}: {shown}: missing")
            node = node[int(key)]
            continue
        shown += f".{key}"
        if not isinstance(node, Mapping) or key not in node:
            raise EvidenceFileError(f"taskvet: error: {file}: {shown}: missing (expected "
                                    f"{what})")
        node = node[key]
    ok = isinstance(node, bool) if kind is bool else (isinstance(node, kind)
                                                       and not isinstance(node, bool))
    if not ok or (isinstance(node, float) and not math.isfinite(node)):
        raise EvidenceFileError(f"taskvet: error: {file}: {shown}: expected {what}, got "
                                f"{json.dumps(node)[:60]}")
    return node


def _interval(data: Mapping[str, Any], path: str, file: str | Path) -> list[float]:
    value = field(data, path, file, list, "[lo, hi], two numbers")
    if len(value) != 2 or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                  and math.isfinite(v) for v in value) or value[0] > value[1]:
        raise EvidenceFileError(f"taskvet: error: {file}: $.{path}: expected [lo, hi], two "
                                f"numbers with lo <= hi, got {json.dumps(value)[:60]}")
    return [float(value[0]), float(value[1])]


def read_experiment(path: str | Path, spec: Spec, model_sha256: str | None) -> dict[str, Any]:
    """The recorded experiment's measurements that the section compares with, checked: the
    same spec file (sha256) and, when known, the same network (sha256)."""
    data = read_json(path, "--experiment")
    number = (int, float)
    runs = field(data, "summary.runs", path, int, "the number of runs, an integer")
    if runs < 1:
        raise EvidenceFileError(f"taskvet: error: {path}: $.summary.runs: expected at least 1 "
                                f"run, got {runs}")
    out: dict[str, Any] = {
        "file": str(path),
        "sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
        "spec_sha256": field(data, "sha256", path, str, "the spec's sha256, a string"),
        "model": field(data, "model", path, str, "the network's path, a string"),
        "model_sha256": field(data, "model_sha256", path, str, "the network's sha256"),
        "seed": field(data, "seed", path, int, "the first run's seed, an integer"),
        "runs": runs,
        "misread_per_run": float(field(data, "summary.misread_transitions_per_run", path,
                                       number, "a number")),
        "misread_interval": _interval(data, "summary.misread_interval", path),
        "ui_per_run": float(field(data, "summary.ui_per_run", path, number, "a number")),
        "ui_interval": _interval(data, "summary.ui_interval", path),
        "task_time": float(field(data, "summary.task_time.mean", path, number,
                                 "the mean task time in seconds")),
        "task_time_interval": _interval(data, "summary.task_time.mean_interval", path),
    }
    records = field(data, "runs", path, list, "the list of runs")
    if len(records) != runs:
        raise EvidenceFileError(f"taskvet: error: {path}: $.runs: {len(records)} runs listed "
                                f"but $.summary.runs says {runs}")
    misread = [_count(run, k, path, "misread_transitions") for k, run in enumerate(records)]
    ui = [_count(run, k, path, "ui_entries") for k, run in enumerate(records)]
    out["runs_with_misread"] = sum(1 for m in misread if m)
    out["misread_total"], out["ui_total"] = sum(misread), sum(ui)
    if out["spec_sha256"] != spec.sha256:
        raise EvidenceFileError(
            f"taskvet: error: {path}: $.sha256: the experiment ran a spec with sha256 "
            f"{out['spec_sha256'][:12]}..., not {spec.file} ({spec.sha256[:12]}...); run "
            f"taskvet experiment {spec.file} --json FILE again")
    if model_sha256 is not None and out["model_sha256"] != model_sha256:
        raise EvidenceFileError(
            f"taskvet: error: {path}: $.model_sha256: the experiment ran another network "
            f"({out['model']}, sha256 {out['model_sha256'][:12]}...) than the error model was "
            "fitted for")
    return out


def _count(run: Any, k: int, path: str | Path, key: str) -> int:
    if not isinstance(run, Mapping):
        raise EvidenceFileError(f"taskvet: error: {path}: $.runs[{k}]: expected a run object, "
                                f"got {json.dumps(run)[:60]}")
    value = run.get(key)
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise EvidenceFileError(f"taskvet: error: {path}: $.runs[{k}].{key}: expected a "
                                f"count (an integer >= 0), got {json.dumps(value)}")
    return value


def poisson_interval(total: int, runs: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Garwood) interval of a mean count per run, from ``total`` counts in
    ``runs`` runs."""
    from scipy.stats import chi2

    tail = (1 - level) / 2
    lo = 0.0 if total == 0 else float(chi2.ppf(tail, 2 * total)) / (2 * runs)
    hi = float(chi2.ppf(1 - tail, 2 * total + 2)) / (2 * runs)
    return lo, hi


def _count_interval(bootstrap: Sequence[float], total: int, runs: int) -> list[float]:
    """The union of the loop's bootstrap interval and the exact Poisson one: the bootstrap of
    a mean collapses to a point when every run counts the same (0 of 0), the Poisson one is
    too narrow when the counts are over-dispersed; a prediction outside both is a finding of
    the data, not of the interval's method."""
    lo, hi = poisson_interval(total, runs)
    return [min(bootstrap[0], lo), max(bootstrap[1], hi)]


def _provenance(path: Path, errors: Any) -> dict[str, Any]:
    source = errors.source
    data = source.get("data", {}) if isinstance(source.get("data"), Mapping) else {}
    users = data.get("users_seen", data.get("users", []))
    return {
        "path": str(path),
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "network": _str(source.get("model")),
        "network_sha256": _str(source.get("model_sha256")),
        "fitted_for": _str(source.get("spec")),
        "fitted_for_sha256": _str(source.get("spec_sha256")),
        "data": {
            "file": _str(data.get("file")),
            "sha256": _str(data.get("sha256")),
            "frames": _int(data.get("frames")),
            "trials": _int(data.get("trials")),
            "users": [int(u) for u in users if isinstance(u, int)]
            if isinstance(users, list) else [],
            "how": _str(data.get("network")),
        },
        "prior": float(errors.prior),
        "alpha_cuts": [float(c) for c in errors.alpha_cuts],
    }


def _str(v: Any) -> str | None:
    return v if isinstance(v, str) else None


def _int(v: Any) -> int | None:
    return v if isinstance(v, int) and not isinstance(v, bool) else None


def _assumptions(spec: Spec, errors: Any, prov: Mapping[str, Any]) -> list[dict[str, str]]:
    task, data = errors.task, prov["data"]
    where = (f"{data['file']} (sha256 {data['sha256']})" if data["file"] else
             "the error model's own record")
    fitted = prov["fitted_for"] or "an unnamed spec"
    same = prov["fitted_for_sha256"] == spec.sha256
    out = [
        {"assumption": "a task starts in the initial state and ends when the supervisor "
         "first enters a final state", "provenance": "taskvet risk's task definition"},
        {"assumption": "the surgeon's script: " + (task.source or "as fitted"),
         "provenance": f"the task model of {prov['path']}, fitted from {where}"},
        {"assumption": errors.perception_assumption(),
         "provenance": f"fitted from {data['frames'] or '?'} held-out frames of "
         f"{data['trials'] or '?'} trials of users {', '.join(map(str, data['users'])) or '?'}"
         f" in {where}; network {prov['network'] or '?'} (sha256 "
         f"{prov['network_sha256'] or '?'}){', ' + data['how'] if data['how'] else ''}"},
        {"assumption": "the alpha classes cut at "
         + ", ".join(repr(c) for c in prov["alpha_cuts"])
         + " resolve every comparison of alpha in the spec (the product is exact for what "
         "the supervisor sees)",
         "provenance": f"fitted for {fitted}"
         + (" (the same file as this report's spec, by sha256)" if same else
            f" (sha256 {prov['fitted_for_sha256'] or '?'}, not this report's spec "
            f"{spec.sha256}: checked by the product, which refuses a cut it misses)")},
    ]
    if not task.source:  # the fitted script's own text states them otherwise
        out.insert(2, {"assumption": f"the surgeon acknowledges ERR with per-tick probability "
                       f"{task.ack:g} and answers UI with the true action with per-tick "
                       f"probability {task.answer:g}",
                       "provenance": f"the task model of {prov['path']} (stated, not measured)"})
    return out


def _hazards_of(spec: Spec, requirement: str | None) -> list[str]:
    if requirement is None or requirement not in spec.requirements:
        return []
    return list(spec.requirements[requirement].hazards)


def _measured(result: Any, exp: Mapping[str, Any]) -> dict[str, Any] | None:
    """What the loop measured of the risk's own quantity, or None when it measures none."""
    from verify.risk.analysis import clopper_pearson

    risk = result.risk
    n = exp["runs"]
    if risk is None:
        return None
    if (risk.kind == "probability" and risk.operator == "F" and risk.within is None
            and risk.atoms.get(risk.right) == "misread"):
        k = exp["runs_with_misread"]
        lo, hi = clopper_pearson(k, n)
        return {"quantity": "runs with at least one autonomous transition on a misread action",
                "measured": k / n, "interval": [lo, hi],
                "interval_method": f"Clopper-Pearson 95 %, {k} of {n} runs", "same": True}
    if risk.kind != "expected":
        return None
    method = (f"95 %: the union of the bootstrap over {n} runs and the exact Poisson "
              "interval of the total count")
    if risk.reward == "misread_transitions":
        return {"quantity": "autonomous transitions on a misread action per run",
                "measured": exp["misread_per_run"], "interval_method": method, "same": True,
                "interval": _count_interval(exp["misread_interval"], exp["misread_total"], n)}
    if risk.reward == "ui_entries":
        return {"quantity": "UI requests per run", "measured": exp["ui_per_run"],
                "interval_method": method, "same": True,
                "interval": _count_interval(exp["ui_interval"], exp["ui_total"], n)}
    return None


def _validation(result: Any, exp: Mapping[str, Any] | None) -> dict[str, Any]:
    if exp is None:
        return {"status": "not validated", "reason": NOT_VALIDATED}
    got = _measured(result, exp)
    if got is None:
        risk = result.risk
        why = ("the closed-loop experiment measures the time to delivery, not the ticks "
               "before the task's end: not the same quantity"
               if risk is not None and risk.reward == "ticks" else
               "the closed-loop experiment does not measure this quantity")
        return {"status": "not validated", "reason": why}
    lo, hi = got.pop("interval")
    got.pop("same")
    value = result.value
    agrees = math.isfinite(value) and lo <= value <= hi
    if not math.isfinite(value):
        return {"status": "disagrees", **got, "interval": [lo, hi],
                "reason": "the model gives no finite value (the task may never end in it)"}
    return {"status": "agrees" if agrees else "disagrees", **got, "interval": [lo, hi],
            "reason": "" if agrees else (
                f"the model's {value:.4g} lies {'above' if value > hi else 'below'} the "
                f"loop's 95 % interval [{lo:.4g}, {hi:.4g}]: the error or task model "
                f"{'over' if value > hi else 'under'}-predicts it")}


def risk_section(
    spec: Spec,
    *,
    error_model: str | Path | None,
    origin: str,
    experiment: str | Path | None,
    smc_runs: int,
    seed: int,
    out_dir: str | Path | None = None,
    seconds: dict[str, float] | None = None,
) -> dict[str, Any]:
    """The section as report data (``status`` "run" or "not run" with the reason); with
    ``out_dir``, the most likely run to each exceeded probability's event is written there as
    ``artifacts/risks/NAME.jsonl``, a trace ``taskvet run`` replays. ``seconds``, if given,
    receives each risk's computing time (for the report's timings: the section itself is the
    same bytes run after run)."""
    from verify.risk import load_error_model, risk_analysis

    if not spec.risks:
        return {"status": "not run", "reason": "the spec declares no risks (add 'risks:')"}
    if error_model is None:
        return {"status": "not run", "reason": origin}
    path = Path(error_model)
    errors = load_error_model(str(path))
    prov = _provenance(path, errors)
    recorded = (None if experiment is None else  # read first: a bad file fails fast
                read_experiment(experiment, spec, prov["network_sha256"]))
    analysis = risk_analysis(spec, errors, smc_runs=smc_runs, seed=seed)
    traces = _traces(analysis, spec, out_dir)
    results = []
    if seconds is not None:
        seconds.update((r.name, round(r.seconds, 6)) for r in analysis.risks)
    for r in analysis.risks:
        risk = r.risk
        node = spec.source.node(risk.path) if risk is not None else None
        item = r.to_json()
        results.append({
            **item,
            "description": risk.description if risk is not None else "",
            "text": risk.text if risk is not None else "",
            "within": risk.within if risk is not None else None,
            "requirement": risk.requirement if risk is not None else None,
            "hazards": _hazards_of(spec, risk.requirement if risk is not None else None),
            "line": risk.line if risk is not None else 1,
            "column": node.column if node is not None else 1,
            "validation": _validation(r, recorded),
            "trace": traces.get(r.name),
        })
    return {
        "status": "run",
        "error_model": prov,
        "error_model_origin": origin,
        "product": {"states": int(analysis.product.n_states),
                    "transitions": int(analysis.product.n_transitions)},
        "smc": {"runs": smc_runs, "seed": seed},
        "assumptions": _assumptions(spec, errors, prov),
        "experiment": None if recorded is None else {
            k: recorded[k] for k in ("file", "sha256", "model", "model_sha256", "seed", "runs")
        },
        "validated": recorded is not None,
        "results": results,
    }


def _traces(analysis: Any, spec: Spec, out_dir: str | Path | None) -> dict[str, Any]:
    from automaton.trace import dump_samples
    from verify.risk.analysis import most_likely_runs

    if out_dir is None:
        return {}
    out = {}
    for name, samples in most_likely_runs(analysis, float(spec.period)).items():
        rel = f"{ARTIFACTS}/risks/{name}.jsonl"
        target = Path(out_dir) / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(dump_samples(samples), encoding="utf-8")
        out[name] = {"path": rel, "sha256": hashlib.sha256(target.read_bytes()).hexdigest(),
                       "ticks": len(samples)}
    return out


def risk_anomalies(section: Mapping[str, Any]) -> list[dict[str, str]]:
    """An exceeded bound is a finding; a prediction the closed loop contradicts is open."""
    out = []
    for r in section.get("results", []):
        if not r["holds"]:
            value = "n/a" if r["value"] is None else f"{r['value']:.6g}"
            out.append({"kind": "risk", "name": r["name"],
                        "message": f"bound exceeded: {value}, bound {r['bound']}"})
    for r in section.get("results", []):
        v = r["validation"]
        if v["status"] == "disagrees":
            out.append({"kind": "validation", "name": r["name"],
                        "message": f"{v['quantity']}: measured {v['measured']:.4g} in "
                        f"{section['experiment']['runs']} closed-loop runs; {v['reason']}"})
    return out


